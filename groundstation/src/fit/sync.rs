//! Unsynchronised cameras: one fitted frame per reference-camera image; every other camera
//! contributes its nearest-in-time image, with its logged pose interpolated to that image's own
//! timestamp (not the reference time), so camera motion between shutters is not an error.

use aircap_protocol::Timestamp;
use aircap_protocol::camera::Intrinsics;
use aircap_protocol::frames::CameraPose;

use super::observation::{Detection, FrameObservation, View};

/// A camera's logged pose over time (self-pose ∘ mount), sorted by time.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseTrack {
    samples: Vec<(Timestamp, CameraPose)>,
}

impl PoseTrack {
    /// Sorts the samples by time.
    pub fn new(mut samples: Vec<(Timestamp, CameraPose)>) -> Self {
        samples.sort_by_key(|s| s.0);
        PoseTrack { samples }
    }

    /// Pose at `t`: linear in position, slerp in rotation; `None` outside the track by more
    /// than `max_extrapolation_s` (the nearest end is held within it).
    pub fn at(&self, t: Timestamp, max_extrapolation_s: f64) -> Option<CameraPose> {
        let first = self.samples.first()?;
        let last = self.samples.last()?;
        if t <= first.0 {
            return (first.0.seconds_since(t) <= max_extrapolation_s).then_some(first.1);
        }
        if t >= last.0 {
            return (t.seconds_since(last.0) <= max_extrapolation_s).then_some(last.1);
        }
        let i = self.samples.partition_point(|s| s.0 <= t);
        let (ta, a) = self.samples[i - 1];
        let (tb, b) = self.samples[i];
        let span = tb.seconds_since(ta);
        let k = if span > 0.0 { t.seconds_since(ta) / span } else { 0.0 };
        Some(CameraPose {
            position_enu_m: a.position_enu_m.lerp(&b.position_enu_m, k),
            enu_from_optical: a.enu_from_optical.slerp(&b.enu_from_optical, k),
        })
    }
}

/// One camera's detections in one image.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraImage {
    pub timestamp: Timestamp,
    pub detections: Vec<Detection>,
}

/// Everything recorded by one camera.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraStream {
    pub camera: usize,
    pub intrinsics: Intrinsics,
    pub poses: PoseTrack,
    /// Sorted by timestamp.
    pub images: Vec<CameraImage>,
}

/// Builds frames on the reference stream's images. Other cameras join with their nearest image
/// within `max_offset_s`; images without a logged pose (outside the track) are left out.
pub fn assemble_frames(streams: &[CameraStream], reference: usize, max_offset_s: f64) -> Vec<FrameObservation> {
    let Some(reference_stream) = streams.iter().find(|s| s.camera == reference) else {
        return Vec::new();
    };
    let max_pose_gap_s = 0.1;
    reference_stream
        .images
        .iter()
        .map(|img| {
            let t = img.timestamp;
            let views = streams
                .iter()
                .filter_map(|s| {
                    let i = s.images.partition_point(|x| x.timestamp < t);
                    let nearest = [i.checked_sub(1), Some(i)]
                        .into_iter()
                        .flatten()
                        .filter_map(|k| s.images.get(k))
                        .min_by(|a, b| {
                            a.timestamp
                                .seconds_since(t)
                                .abs()
                                .total_cmp(&b.timestamp.seconds_since(t).abs())
                        })?;
                    if nearest.timestamp.seconds_since(t).abs() > max_offset_s {
                        return None;
                    }
                    let logged_pose = s.poses.at(nearest.timestamp, max_pose_gap_s)?;
                    Some(View {
                        camera: s.camera,
                        timestamp: nearest.timestamp,
                        intrinsics: s.intrinsics,
                        logged_pose,
                        detections: nearest.detections.clone(),
                        accuracy: None,
                    })
                })
                .collect();
            FrameObservation { timestamp: t, views }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use aircap_protocol::frames::Rot;
    use nalgebra::Vector3;

    fn pose(x: f64, yaw: f64) -> CameraPose {
        CameraPose {
            position_enu_m: Vector3::new(x, 0.0, 8.0),
            enu_from_optical: Rot::from_axis_angle(&Vector3::z_axis(), yaw),
        }
    }

    #[test]
    fn track_interpolates_and_refuses_far_extrapolation() {
        let track = PoseTrack::new(vec![
            (Timestamp::from_secs_f64(1.0), pose(2.0, 0.2)),
            (Timestamp::from_secs_f64(0.0), pose(0.0, 0.0)),
        ]);
        let mid = track.at(Timestamp::from_secs_f64(0.25), 0.1).unwrap();
        assert!((mid.position_enu_m.x - 0.5).abs() < 1e-9);
        assert!((mid.enu_from_optical.angle() - 0.05).abs() < 1e-9);
        assert!(track.at(Timestamp::from_secs_f64(1.05), 0.1).is_some());
        assert!(track.at(Timestamp::from_secs_f64(1.5), 0.1).is_none());
    }

    #[test]
    fn frames_take_the_nearest_image_and_its_own_pose() {
        let intr = Intrinsics::from_hfov(640, 480, 1.2);
        let track = PoseTrack::new(vec![
            (Timestamp::from_secs_f64(0.0), pose(0.0, 0.0)),
            (Timestamp::from_secs_f64(1.0), pose(10.0, 0.0)),
        ]);
        let img = |t: f64| CameraImage {
            timestamp: Timestamp::from_secs_f64(t),
            detections: vec![],
        };
        let streams = vec![
            CameraStream {
                camera: 0,
                intrinsics: intr,
                poses: track.clone(),
                images: vec![img(0.1), img(0.2)],
            },
            CameraStream {
                camera: 1,
                intrinsics: intr,
                poses: track,
                images: vec![img(0.09), img(0.13), img(0.5)],
            },
        ];
        let frames = assemble_frames(&streams, 0, 0.02);
        assert_eq!(frames.len(), 2);
        assert_eq!(frames[0].views.len(), 2);
        let v1 = &frames[0].views[1];
        assert_eq!(v1.timestamp, Timestamp::from_secs_f64(0.09));
        assert!((v1.logged_pose.position_enu_m.x - 0.9).abs() < 1e-9);
        // No camera-1 image within 20 ms of t = 0.2.
        assert_eq!(frames[1].views.len(), 1);
    }
}
