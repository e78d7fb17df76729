//! The run folder's data files: `fit.npz` and `fit.json` (per fitted frame: time, body
//! parameters, 3D joints, refined cameras), `motion.bvh` and the BVH's own joints
//! (`bvh_joints_m` in the npz) for checking any BVH reader against.

use std::fs::File;
use std::path::Path;

use aircap_body::BodyModel;
use aircap_body::frames::enu_from_body_model;
use aircap_protocol::Timestamp;
use aircap_protocol::frames::Quat;
use ndarray::{Array1, Array2, Array3};
use serde::{Deserialize, Serialize};

use crate::fit::{FrameFit, FrameObservation};

use super::bvh::TimedPose;
use super::error::OfflineError;

/// Refined pose of one camera in one frame (the logged pose at its image time, corrected).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CameraOut {
    pub camera: usize,
    pub mav: u16,
    pub image_stamp_ns: i64,
    pub position_enu_m: [f64; 3],
    /// `enu_from_optical`, w x y z.
    pub orientation_wxyz: [f64; 4],
    pub correction_translation_m: [f64; 3],
    pub correction_rotation_rad: [f64; 3],
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FrameOut {
    pub stamp_ns: i64,
    pub time_s: f64,
    /// Pelvis position, body-model frame (x west, y up, z north), metres.
    pub root_translation_m: [f64; 3],
    /// Local joint rotations (axis-angle, radians), `[0]` = global orientation (body-model frame).
    pub pose_axis_angle: Vec<[f64; 3]>,
    pub shape: Vec<f64>,
    pub joints_enu_m: Vec<[f64; 3]>,
    pub cameras: Vec<CameraOut>,
    pub keypoints: usize,
    pub informative_views: usize,
    pub low_confidence: bool,
    pub cost: f64,
}

pub fn frames_out(
    model: &BodyModel,
    t0: Timestamp,
    frames: &[FrameObservation],
    fits: &[FrameFit],
    mav_of_camera: &[u16],
) -> Vec<FrameOut> {
    let e = enu_from_body_model();
    frames
        .iter()
        .zip(fits)
        .map(|(obs, f)| {
            let s = &f.state;
            let joints = model.joints(&s.pose, &s.shape);
            let cameras = obs
                .views
                .iter()
                .map(|v| {
                    let c = s.cameras.get(v.camera).copied().unwrap_or_default();
                    let p = c.apply(&v.logged_pose);
                    let q = Quat::from_rot(&p.enu_from_optical);
                    CameraOut {
                        camera: v.camera,
                        mav: mav_of_camera.get(v.camera).copied().unwrap_or(0),
                        image_stamp_ns: v.timestamp.as_nanos(),
                        position_enu_m: p.position_enu_m.into(),
                        orientation_wxyz: [q.w, q.x, q.y, q.z],
                        correction_translation_m: c.translation_m.into(),
                        correction_rotation_rad: c.rotation_rad.into(),
                    }
                })
                .collect();
            FrameOut {
                stamp_ns: obs.timestamp.as_nanos(),
                time_s: obs.timestamp.seconds_since(t0),
                root_translation_m: s.pose.root_translation_m.into(),
                pose_axis_angle: s.pose.joint_axis_angle.iter().map(|w| [w.x, w.y, w.z]).collect(),
                shape: s.shape.0.clone(),
                joints_enu_m: joints.iter().map(|p| (e * p).into()).collect(),
                cameras,
                keypoints: f.keypoints,
                informative_views: f.informative_views,
                low_confidence: f.low_confidence,
                cost: f.cost,
            }
        })
        .collect()
}

/// `fit.npz`: arrays over T fitted frames (J joints, S shape coefficients, C cameras; a camera
/// absent from a frame is NaN), plus the BVH's resampled frames and joints.
pub fn write_npz(
    path: &Path,
    frames: &[FrameOut],
    num_cameras: usize,
    model: &BodyModel,
    bvh: &[TimedPose],
    bvh_shape: &aircap_body::Shape,
) -> Result<(), OfflineError> {
    let err = |e: &dyn std::fmt::Display| OfflineError::output(path, e);
    let t = frames.len();
    let nj = model.num_joints();
    let ns = model.num_shape();
    let mut stamp = Array1::<i64>::zeros(t);
    let mut time = Array1::<f64>::zeros(t);
    let mut root = Array2::<f64>::zeros((t, 3));
    let mut pose = Array3::<f64>::zeros((t, nj, 3));
    let mut shape = Array2::<f64>::zeros((t, ns));
    let mut joints = Array3::<f64>::zeros((t, nj, 3));
    let mut cam_pos = Array3::<f64>::from_elem((t, num_cameras, 3), f64::NAN);
    let mut cam_q = Array3::<f64>::from_elem((t, num_cameras, 4), f64::NAN);
    let mut low = Array1::<u8>::zeros(t);
    let mut kps = Array1::<i64>::zeros(t);
    for (i, f) in frames.iter().enumerate() {
        stamp[i] = f.stamp_ns;
        time[i] = f.time_s;
        for k in 0..3 {
            root[[i, k]] = f.root_translation_m[k];
        }
        for (j, w) in f.pose_axis_angle.iter().enumerate().take(nj) {
            for k in 0..3 {
                pose[[i, j, k]] = w[k];
            }
        }
        for (j, b) in f.shape.iter().enumerate().take(ns) {
            shape[[i, j]] = *b;
        }
        for (j, p) in f.joints_enu_m.iter().enumerate().take(nj) {
            for k in 0..3 {
                joints[[i, j, k]] = p[k];
            }
        }
        for c in f.cameras.iter().filter(|c| c.camera < num_cameras) {
            for k in 0..3 {
                cam_pos[[i, c.camera, k]] = c.position_enu_m[k];
            }
            for k in 0..4 {
                cam_q[[i, c.camera, k]] = c.orientation_wxyz[k];
            }
        }
        low[i] = f.low_confidence as u8;
        kps[i] = f.keypoints as i64;
    }
    let mut bvh_time = Array1::<f64>::zeros(bvh.len());
    let mut bvh_joints = Array3::<f64>::zeros((bvh.len(), nj, 3));
    for (i, p) in bvh.iter().enumerate() {
        bvh_time[i] = p.time_s;
        for (j, q) in model.joints(&p.pose, bvh_shape).iter().enumerate() {
            for k in 0..3 {
                bvh_joints[[i, j, k]] = q[k];
            }
        }
    }
    let file = File::create(path).map_err(|e| err(&e))?;
    let mut w = ndarray_npy::NpzWriter::new(file);
    let r: Result<(), ndarray_npy::WriteNpzError> = (|| {
        w.add_array("stamp_ns", &stamp)?;
        w.add_array("time_s", &time)?;
        w.add_array("root_translation_m", &root)?;
        w.add_array("pose_axis_angle", &pose)?;
        w.add_array("shape", &shape)?;
        w.add_array("joints_enu_m", &joints)?;
        w.add_array("camera_position_enu_m", &cam_pos)?;
        w.add_array("camera_orientation_wxyz", &cam_q)?;
        w.add_array("low_confidence", &low)?;
        w.add_array("keypoints", &kps)?;
        w.add_array("bvh_time_s", &bvh_time)?;
        w.add_array("bvh_joints_m", &bvh_joints)?;
        Ok(())
    })();
    r.map_err(|e| err(&e))?;
    w.finish().map_err(|e| err(&e))?;
    Ok(())
}

pub fn write_json<T: Serialize>(path: &Path, v: &T) -> Result<(), OfflineError> {
    let bytes = serde_json::to_vec_pretty(v).map_err(|e| OfflineError::output(path, e))?;
    std::fs::write(path, bytes).map_err(|e| OfflineError::output(path, e))
}
