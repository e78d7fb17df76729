//! Error measures.
//!
//! - root error: distance of the fitted pelvis from the true one (world, metres), and its
//!   vertical (ENU up) part on its own (the ground-contact term's target);
//! - MPJPE: mean joint error after aligning the pelvises; PA-MPJPE: after a similarity
//!   (Procrustes) alignment;
//! - e_jp (paper): per joint, with global position *and* rotation zeroed (both skeletons posed
//!   with identity root orientation at the origin);
//! - e_ja (paper): per joint, the relative local rotation `R_trueᵀ R_est` as XYZ Euler angles,
//!   absolute values averaged over the 3 axes, degrees.

use aircap_body::frames::enu_from_body_model;
use aircap_body::{BodyModel, BodyPose, Shape};
use nalgebra::{Matrix3, Rotation3, Vector3};

use crate::fit::params::FrameState;

#[derive(Debug, Clone, PartialEq)]
pub struct FrameErrors {
    pub root_error_m: f64,
    /// |ENU up component| of the root error.
    pub root_error_vertical_m: f64,
    pub mpjpe_m: f64,
    pub pa_mpjpe_m: f64,
    pub e_jp_m: Vec<f64>,
    pub e_ja_deg: Vec<f64>,
    /// Usable keypoints in the frame (for plots against the error).
    pub keypoints: usize,
    pub low_confidence: bool,
}

fn zeroed(p: &BodyPose) -> BodyPose {
    let mut z = p.clone();
    z.root_translation_m = Vector3::zeros();
    if let Some(r) = z.joint_axis_angle.first_mut() {
        *r = Vector3::zeros();
    }
    z
}

/// Mean distance after the best similarity transform of `a` onto `b` (Umeyama).
pub fn procrustes_error(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> f64 {
    let n = a.len().min(b.len());
    if n == 0 {
        return 0.0;
    }
    let ca = a.iter().take(n).sum::<Vector3<f64>>() / n as f64;
    let cb = b.iter().take(n).sum::<Vector3<f64>>() / n as f64;
    let mut cov = Matrix3::zeros();
    let mut var_a = 0.0;
    for i in 0..n {
        let (da, db) = (a[i] - ca, b[i] - cb);
        cov += db * da.transpose();
        var_a += da.norm_squared();
    }
    let svd = cov.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
        return f64::NAN;
    };
    let mut d = Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = u * d * vt;
    let scale = if var_a > 0.0 {
        (svd.singular_values.component_mul(&d.diagonal())).sum() / var_a
    } else {
        1.0
    };
    (0..n)
        .map(|i| (cb + scale * r * (a[i] - ca) - b[i]).norm())
        .sum::<f64>()
        / n as f64
}

fn rot(w: &Vector3<f64>) -> Rotation3<f64> {
    Rotation3::from_scaled_axis(*w)
}

/// Errors of one fitted frame against the true pose and shape (both in the fit's body-model frame).
pub fn frame_errors(
    model: &BodyModel,
    est: &FrameState,
    truth: &BodyPose,
    truth_shape: &Shape,
    keypoints: usize,
    low_confidence: bool,
) -> FrameErrors {
    let e = enu_from_body_model();
    let je: Vec<Vector3<f64>> = model.joints(&est.pose, &est.shape).iter().map(|p| e * p).collect();
    let jt: Vec<Vector3<f64>> = model.joints(truth, truth_shape).iter().map(|p| e * p).collect();
    let n = je.len().min(jt.len());
    let root_error_m = (je[0] - jt[0]).norm();
    let root_error_vertical_m = (je[0].z - jt[0].z).abs();
    let mpjpe_m = (0..n).map(|i| ((je[i] - je[0]) - (jt[i] - jt[0])).norm()).sum::<f64>() / n as f64;
    let pa_mpjpe_m = procrustes_error(&je, &jt);
    let ze = model.joints(&zeroed(&est.pose), &est.shape);
    let zt = model.joints(&zeroed(truth), truth_shape);
    let e_jp_m = (0..n).map(|i| (ze[i] - zt[i]).norm()).collect();
    let e_ja_deg = (0..n)
        .map(|j| {
            let re = rot(&est.pose.joint_axis_angle.get(j).copied().unwrap_or_default());
            let rt = rot(&truth.joint_axis_angle.get(j).copied().unwrap_or_default());
            let (a, b, c) = (rt.inverse() * re).euler_angles();
            (a.abs() + b.abs() + c.abs()).to_degrees() / 3.0
        })
        .collect();
    FrameErrors {
        root_error_m,
        root_error_vertical_m,
        mpjpe_m,
        pa_mpjpe_m,
        e_jp_m,
        e_ja_deg,
        keypoints,
        low_confidence,
    }
}

/// Means over a sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceSummary {
    pub frames: usize,
    pub root_error_mean_m: f64,
    pub root_error_median_m: f64,
    pub root_error_max_m: f64,
    pub root_error_vertical_mean_m: f64,
    pub mpjpe_mean_m: f64,
    pub pa_mpjpe_mean_m: f64,
    pub e_jp_mean_m: Vec<f64>,
    pub e_ja_mean_deg: Vec<f64>,
}

pub fn summarize(errors: &[FrameErrors]) -> SequenceSummary {
    let n = errors.len().max(1) as f64;
    let nj = errors.first().map(|e| e.e_jp_m.len()).unwrap_or(0);
    let mut roots: Vec<f64> = errors.iter().map(|e| e.root_error_m).collect();
    roots.sort_by(f64::total_cmp);
    let median = if roots.is_empty() { 0.0 } else { roots[roots.len() / 2] };
    SequenceSummary {
        frames: errors.len(),
        root_error_mean_m: roots.iter().sum::<f64>() / n,
        root_error_median_m: median,
        root_error_max_m: roots.last().copied().unwrap_or(0.0),
        root_error_vertical_mean_m: errors.iter().map(|e| e.root_error_vertical_m).sum::<f64>() / n,
        mpjpe_mean_m: errors.iter().map(|e| e.mpjpe_m).sum::<f64>() / n,
        pa_mpjpe_mean_m: errors.iter().map(|e| e.pa_mpjpe_m).sum::<f64>() / n,
        e_jp_mean_m: (0..nj)
            .map(|j| errors.iter().map(|e| e.e_jp_m[j]).sum::<f64>() / n)
            .collect(),
        e_ja_mean_deg: (0..nj)
            .map(|j| errors.iter().map(|e| e.e_ja_deg[j]).sum::<f64>() / n)
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    #[test]
    fn procrustes_removes_similarity_transforms() {
        let a: Vec<Vector3<f64>> = (0..10)
            .map(|i| Vector3::new(i as f64, (i * i) as f64 * 0.1, (i as f64).sin()))
            .collect();
        let r = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.0);
        let b: Vec<Vector3<f64>> = a.iter().map(|p| 2.0 * (r * p) + Vector3::new(1.0, 2.0, 3.0)).collect();
        assert!(procrustes_error(&a, &b) < 1e-9);
        let mut c = b.clone();
        c[3] += Vector3::new(0.5, 0.0, 0.0);
        assert!(procrustes_error(&a, &c) > 0.01);
    }

    #[test]
    fn identical_frames_have_zero_error_and_a_bent_elbow_does_not() {
        let m = BodyModel::embedded_default();
        let mut truth = BodyPose::rest(24);
        truth.root_translation_m = Vector3::new(1.0, 0.9, 2.0);
        let shape = Shape::zeros(10);
        let est = FrameState {
            pose: truth.clone(),
            shape: shape.clone(),
            cameras: vec![],
            latent: vec![],
        };
        let e = frame_errors(&m, &est, &truth, &shape, 10, false);
        assert!(e.root_error_m < 1e-12 && e.mpjpe_m < 1e-12 && e.e_jp_m.iter().all(|x| *x < 1e-12));
        let mut bent = est.clone();
        bent.pose.joint_axis_angle[18] = Vector3::new(0.0, -0.5, 0.0);
        let e = frame_errors(&m, &bent, &truth, &shape, 10, false);
        assert!(e.e_jp_m[20] > 0.05 && e.e_jp_m[0] < 1e-12);
        assert!((e.e_ja_deg[18] - 0.5f64.to_degrees() / 3.0).abs() < 1e-6);
    }
}
