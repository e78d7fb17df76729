//! A fitted session as the after-the-flight tab shows it: the fitted skeleton and the refined
//! cameras per frame (from the offline job's `fit.json`), the per-frame evaluation
//! (`evaluation.json`) and the timeline position. Pure: the loader (`gui/results_loader.rs`)
//! reads the files, this holds and indexes them.

use aircap_protocol::camera::Intrinsics;
use aircap_protocol::frames::{CameraPose, Quat};
use nalgebra::{Vector2, Vector3};

use crate::offline::evaluation_out::Evaluation;
use crate::offline::outputs::{CameraOut, FrameOut};
use crate::offline::overlay::skeleton_segments;

#[derive(Debug, Clone)]
pub struct FitResult {
    /// The run folder it was read from (for display).
    pub run: String,
    pub joint_names: Vec<String>,
    /// Parent of each joint (bones); empty when unknown (points only).
    pub parents: Vec<Option<usize>>,
    /// MAV id of each camera index.
    pub mavs: Vec<u16>,
    /// Intrinsics of each camera index, when the run recorded them.
    pub intrinsics: Vec<Option<Intrinsics>>,
    pub frames: Vec<FrameOut>,
    pub evaluation: Option<Evaluation>,
}

impl FitResult {
    /// The frame nearest to `time_s` (frames are in time order).
    pub fn nearest_frame(&self, time_s: f64) -> Option<usize> {
        if self.frames.is_empty() || !time_s.is_finite() {
            return None;
        }
        let i = self.frames.partition_point(|f| f.time_s < time_s);
        [i.checked_sub(1), (i < self.frames.len()).then_some(i)]
            .into_iter()
            .flatten()
            .min_by(|a, b| {
                (self.frames[*a].time_s - time_s)
                    .abs()
                    .total_cmp(&(self.frames[*b].time_s - time_s).abs())
            })
    }

    pub fn joints(&self, frame: usize) -> Vec<Vector3<f64>> {
        self.frames
            .get(frame)
            .map(|f| f.joints_enu_m.iter().map(|j| Vector3::from(*j)).collect())
            .unwrap_or_default()
    }

    /// Bones of a frame as (parent, child) joint positions.
    pub fn bones(&self, frame: usize) -> Vec<(Vector3<f64>, Vector3<f64>)> {
        let j = self.joints(frame);
        self.parents
            .iter()
            .enumerate()
            .filter_map(|(c, p)| Some((*j.get((*p)?)?, *j.get(c)?)))
            .collect()
    }

    /// The camera of `mav` in `frame`, if it saw that frame.
    pub fn view(&self, frame: usize, mav: u16) -> Option<&CameraOut> {
        self.frames.get(frame)?.cameras.iter().find(|c| c.mav == mav)
    }

    /// Every camera position of every frame (the camera trails), per camera index.
    pub fn camera_trails(&self) -> Vec<Vec<Vector3<f64>>> {
        let mut out = vec![Vec::new(); self.mavs.len()];
        for f in &self.frames {
            for c in &f.cameras {
                if let Some(t) = out.get_mut(c.camera) {
                    t.push(Vector3::from(c.position_enu_m));
                }
            }
        }
        out
    }

    /// What the 3D view frames: the person's path (all roots) and one frame's cameras.
    pub fn scene_points(&self, frame: usize) -> Vec<Vector3<f64>> {
        let mut v: Vec<Vector3<f64>> = self
            .frames
            .iter()
            .filter_map(|f| f.joints_enu_m.first().map(|j| Vector3::from(*j)))
            .collect();
        if let Some(f) = self.frames.get(frame) {
            v.extend(f.cameras.iter().map(|c| Vector3::from(c.position_enu_m)));
        }
        v
    }

    /// Where the timeline starts: the first frame seen by the most cameras.
    pub fn best_observed_frame(&self) -> usize {
        let most = self.frames.iter().map(|f| f.cameras.len()).max().unwrap_or(0);
        self.frames.iter().position(|f| f.cameras.len() == most).unwrap_or(0)
    }

    /// The fitted skeleton's bones in pixels of the image `mav` took for `frame` (through the
    /// refined pose; the offline job's overlay projection). `None` without that view or its
    /// intrinsics.
    pub fn overlay_segments(&self, frame: usize, mav: u16) -> Option<Vec<(Vector2<f64>, Vector2<f64>)>> {
        let view = self.view(frame, mav)?;
        let intrinsics = self.intrinsics.get(view.camera).copied().flatten()?;
        let pose = camera_pose(view)?;
        Some(skeleton_segments(
            &self.parents,
            &self.joints(frame),
            &intrinsics,
            &pose,
        ))
    }
}

/// A camera's refined pose as written in `fit.json`.
pub fn camera_pose(c: &CameraOut) -> Option<CameraPose> {
    let [w, x, y, z] = c.orientation_wxyz;
    Some(CameraPose {
        position_enu_m: Vector3::from(c.position_enu_m),
        enu_from_optical: Quat { w, x, y, z }.to_rot()?,
    })
}

/// The frame index the timeline shows: a position that the scrubber and the step buttons move.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Timeline {
    pub frame: usize,
}

impl Timeline {
    pub fn step(&mut self, delta: i64, frames: usize) {
        if frames == 0 {
            self.frame = 0;
            return;
        }
        self.frame = (self.frame as i64 + delta).clamp(0, frames as i64 - 1) as usize;
    }
}

#[cfg(test)]
pub mod tests {
    use super::*;
    use crate::offline::outputs::CameraOut;

    /// A camera at (0, -10, 2) looking north (optical z = north, x = east, y = down).
    pub fn camera(camera: usize, mav: u16, stamp_ns: i64) -> CameraOut {
        // enu_from_optical columns: x → east, y → down, z → north; as a quaternion (w x y z).
        let r = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
            1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0,
        ));
        let q = nalgebra::UnitQuaternion::from_rotation_matrix(&r);
        CameraOut {
            camera,
            mav,
            image_stamp_ns: stamp_ns,
            position_enu_m: [0.0, -10.0, 2.0],
            orientation_wxyz: [q.w, q.i, q.j, q.k],
            correction_translation_m: [0.0; 3],
            correction_rotation_rad: [0.0; 3],
        }
    }

    pub fn frame(time_s: f64, cameras: Vec<CameraOut>) -> FrameOut {
        FrameOut {
            stamp_ns: (time_s * 1e9) as i64,
            time_s,
            root_translation_m: [0.0; 3],
            pose_axis_angle: vec![],
            shape: vec![],
            // A root at 2 m up and a child 1 m east of it, moving north with time.
            joints_enu_m: vec![[0.0, time_s, 2.0], [1.0, time_s, 2.0]],
            cameras,
            keypoints: 10,
            informative_views: 2,
            low_confidence: false,
            cost: 1.0,
        }
    }

    fn result() -> FitResult {
        let i = Intrinsics {
            width_px: 640,
            height_px: 480,
            fx_px: 500.0,
            fy_px: 500.0,
            cx_px: 320.0,
            cy_px: 240.0,
            distortion: [0.0; 5],
        };
        FitResult {
            run: "fit".into(),
            joint_names: vec!["pelvis".into(), "hand".into()],
            parents: vec![None, Some(0)],
            mavs: vec![1, 2],
            intrinsics: vec![Some(i), None],
            frames: vec![
                frame(0.0, vec![camera(0, 1, 1), camera(1, 2, 2)]),
                frame(0.5, vec![camera(1, 2, 3)]),
                frame(1.0, vec![camera(0, 1, 4)]),
            ],
            evaluation: None,
        }
    }

    #[test]
    fn the_nearest_frame_is_found_on_both_sides() {
        let r = result();
        assert_eq!(r.nearest_frame(-3.0), Some(0));
        assert_eq!(r.nearest_frame(0.2), Some(0));
        assert_eq!(r.nearest_frame(0.3), Some(1));
        assert_eq!(r.nearest_frame(0.9), Some(2));
        assert_eq!(r.nearest_frame(9.0), Some(2));
        assert_eq!(r.nearest_frame(f64::NAN), None);
    }

    #[test]
    fn bones_views_and_trails_follow_the_frames() {
        let r = result();
        assert_eq!(
            r.bones(1),
            vec![(Vector3::new(0.0, 0.5, 2.0), Vector3::new(1.0, 0.5, 2.0))]
        );
        assert!(r.view(1, 1).is_none(), "mav1 did not see frame 1");
        assert_eq!(r.view(1, 2).map(|c| c.image_stamp_ns), Some(3));
        let trails = r.camera_trails();
        assert_eq!((trails[0].len(), trails[1].len()), (2, 2));
        assert_eq!(r.scene_points(0).len(), 3 + 2);
        assert_eq!(r.scene_points(1).len(), 3 + 1);
        assert_eq!(r.best_observed_frame(), 0);
    }

    #[test]
    fn the_overlay_projects_the_skeleton_into_the_chosen_camera() {
        let r = result();
        // Frame 0: root 10 m north of the camera at its height → the principal point; the
        // child 1 m east → 50 px right.
        let seg = r.overlay_segments(0, 1).unwrap();
        assert_eq!(seg.len(), 1);
        assert!((seg[0].0 - Vector2::new(320.0, 240.0)).norm() < 1e-6, "{seg:?}");
        assert!((seg[0].1 - Vector2::new(370.0, 240.0)).norm() < 1e-6, "{seg:?}");
        assert!(r.overlay_segments(0, 2).is_none(), "no intrinsics for camera 1");
        assert!(r.overlay_segments(1, 1).is_none(), "mav1 not in frame 1");
    }

    #[test]
    fn the_timeline_stays_on_the_frames() {
        let mut t = Timeline::default();
        t.step(-1, 3);
        assert_eq!(t.frame, 0);
        t.step(5, 3);
        assert_eq!(t.frame, 2);
        t.step(-1, 3);
        assert_eq!(t.frame, 1);
        t.step(1, 0);
        assert_eq!(t.frame, 0);
    }
}
