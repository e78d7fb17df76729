//! A MAV's believed self-pose at any time (lerp / slerp between the recorded states) and the
//! camera pose through its mount.

use aircap_protocol::Timestamp;
use aircap_protocol::frames::{CameraMount, CameraPose};
use nalgebra::{Matrix3, Vector3};

use super::session::StateSample;

/// States farther than this from an image (a gap in the recording) give no pose.
pub const MAX_POSE_GAP_S: f64 = 0.1;

/// The believed state at `t`, or `None` outside the states by more than [`MAX_POSE_GAP_S`].
pub fn state_at(states: &[StateSample], t: Timestamp) -> Option<StateSample> {
    let i = states.partition_point(|s| s.stamp <= t);
    let a = i.checked_sub(1).map(|k| states[k]);
    let b = states.get(i).copied();
    match (a, b) {
        (Some(a), Some(b)) => {
            let span = b.stamp.seconds_since(a.stamp);
            if span > 2.0 * MAX_POSE_GAP_S {
                return None;
            }
            let k = if span > 0.0 {
                t.seconds_since(a.stamp) / span
            } else {
                0.0
            };
            Some(StateSample {
                stamp: t,
                position_enu_m: a.position_enu_m.lerp(&b.position_enu_m, k),
                enu_from_frd: a.enu_from_frd.slerp(&b.enu_from_frd, k),
                position_cov_m2: a.position_cov_m2,
                speed_mps: a.speed_mps,
            })
        }
        (Some(a), None) if t.seconds_since(a.stamp) <= MAX_POSE_GAP_S => Some(a),
        (None, Some(b)) if b.stamp.seconds_since(t) <= MAX_POSE_GAP_S => Some(b),
        _ => None,
    }
}

/// The believed camera pose at `t`.
pub fn camera_pose_at(states: &[StateSample], mount: &CameraMount, t: Timestamp) -> Option<(CameraPose, Matrix3<f64>)> {
    let s = state_at(states, t)?;
    Some((mount.camera_pose(&s.position_enu_m, &s.enu_from_frd), s.position_cov_m2))
}

/// A camera pose with its position corrected by a self-localisation offset (believed − true).
pub fn corrected(pose: &CameraPose, offset_enu_m: &Vector3<f64>) -> CameraPose {
    CameraPose {
        position_enu_m: pose.position_enu_m - offset_enu_m,
        enu_from_optical: pose.enu_from_optical,
    }
}
