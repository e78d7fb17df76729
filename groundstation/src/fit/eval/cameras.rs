//! Errors of a camera rig against the truth, split into what the images can see and what they
//! cannot (the rig's shared shift, rotation and scale):
//!
//! - shared shift: the mean of the position errors (a common translation of rig and person);
//! - relative position error: RMS of the position errors after removing that mean;
//! - relative rotation error: mean over camera pairs of the angle of `(R̂ᵢᵀR̂ⱼ)(RᵢᵀRⱼ)ᵀ`
//!   (`R = enu_from_optical`), blind to a common rotation of the rig;
//! - rig scale: mean distance of the cameras from their centroid over the true rig's;
//! - scale-free relative position error: as the relative one after scaling the estimated rig
//!   about its centroid to the true spread (what images can see without a known body size).

use aircap_protocol::frames::CameraPose;
use nalgebra::Vector3;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigErrors {
    pub shared_shift_m: f64,
    pub relative_position_rms_m: f64,
    pub relative_rotation_mean_rad: f64,
    /// `S(estimate) / S(truth)`; 1 = right scale.
    pub scale_ratio: f64,
    pub relative_position_scale_free_rms_m: f64,
}

fn mean_spread(p: &[Vector3<f64>]) -> f64 {
    let c = p.iter().sum::<Vector3<f64>>() / p.len() as f64;
    p.iter().map(|x| (x - c).norm()).sum::<f64>() / p.len() as f64
}

/// Errors of `estimate` against `truth` (same cameras, same order, at least two).
pub fn rig_errors(estimate: &[CameraPose], truth: &[CameraPose]) -> RigErrors {
    let n = estimate.len().min(truth.len());
    let err: Vec<Vector3<f64>> = (0..n)
        .map(|i| estimate[i].position_enu_m - truth[i].position_enu_m)
        .collect();
    let mean = err.iter().sum::<Vector3<f64>>() / n.max(1) as f64;
    let relative_position_rms_m = (err.iter().map(|e| (e - mean).norm_squared()).sum::<f64>() / n.max(1) as f64).sqrt();
    let mut angles = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            let est = estimate[i].enu_from_optical.inverse() * estimate[j].enu_from_optical;
            let tru = truth[i].enu_from_optical.inverse() * truth[j].enu_from_optical;
            angles.push((est * tru.inverse()).angle());
        }
    }
    let pe: Vec<Vector3<f64>> = estimate.iter().take(n).map(|p| p.position_enu_m).collect();
    let pt: Vec<Vector3<f64>> = truth.iter().take(n).map(|p| p.position_enu_m).collect();
    let scale_ratio = mean_spread(&pe) / mean_spread(&pt);
    let ce = pe.iter().sum::<Vector3<f64>>() / n.max(1) as f64;
    let ct = pt.iter().sum::<Vector3<f64>>() / n.max(1) as f64;
    let relative_position_scale_free_rms_m = (pe
        .iter()
        .zip(&pt)
        .map(|(e, t)| ((e - ce) / scale_ratio - (t - ct)).norm_squared())
        .sum::<f64>()
        / n.max(1) as f64)
        .sqrt();
    RigErrors {
        shared_shift_m: mean.norm(),
        relative_position_scale_free_rms_m,
        relative_position_rms_m,
        relative_rotation_mean_rad: angles.iter().sum::<f64>() / angles.len().max(1) as f64,
        scale_ratio,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aircap_protocol::frames::Rot;

    #[test]
    fn a_rigid_motion_of_the_rig_is_only_a_shift_and_a_scale_change_is_seen() {
        let truth: Vec<CameraPose> = (0..3)
            .map(|i| CameraPose {
                position_enu_m: Vector3::new(8.0 * (i as f64 * 2.1).cos(), 8.0 * (i as f64 * 2.1).sin(), 8.0),
                enu_from_optical: Rot::from_euler_angles(0.1 * i as f64, 0.2, -0.3 * i as f64),
            })
            .collect();
        let g = Rot::from_euler_angles(0.0, 0.0, 0.05);
        let shift = Vector3::new(0.3, -0.2, 0.1);
        let moved: Vec<CameraPose> = truth
            .iter()
            .map(|p| CameraPose {
                position_enu_m: p.position_enu_m + shift,
                enu_from_optical: g * p.enu_from_optical,
            })
            .collect();
        let e = rig_errors(&moved, &truth);
        assert!((e.shared_shift_m - shift.norm()).abs() < 1e-12);
        assert!(e.relative_position_rms_m < 1e-12 && e.relative_rotation_mean_rad < 1e-12);
        assert!((e.scale_ratio - 1.0).abs() < 1e-12);
        let scaled: Vec<CameraPose> = truth
            .iter()
            .map(|p| CameraPose {
                position_enu_m: p.position_enu_m * 1.1,
                ..*p
            })
            .collect();
        let e = rig_errors(&scaled, &truth);
        assert!((e.scale_ratio - 1.1).abs() < 1e-9 && e.relative_position_rms_m > 0.1);
        assert!(e.relative_position_scale_free_rms_m < 1e-9);
    }
}
