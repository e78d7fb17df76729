//! The camera-extrinsic prior of [`super::config::CameraPriorModel::Gaussian`] and the gauge on
//! the rig's scale (issue 12).
//!
//! * Prior: per camera `u·g·Σ_k (δθ_k/σ_R)² + (δc_k/σ_t)²`, σ from the view's reported
//!   accuracy; `u = λ₂D·σ_px²/σ₁²` puts it in the reprojection term's units (a MAP estimate for
//!   detector noise σ_px), `g = max(1, n_c / n_ref)` grows it with the camera's keypoint count
//!   (systematic detector error does not average down with redundant keypoints). Convex, so it
//!   holds the directions the images cannot see (the rig's shared shift and rotation).
//! * Scale gauge: `λ_s (S(c + δc) / S(c) − 1)²`, `S` the mean distance of the frame's cameras
//!   from their centroid. A scale change of rig and body together is invisible in every image;
//!   without the gauge the scale follows the body model's assumptions (landmark offsets in metres).

use nalgebra::Vector3;

use super::normal_equations::NormalEquations;
use super::objective::FrameProblem;
use super::observation::PoseAccuracy;
use super::params::FrameState;

/// Reported accuracy of camera `c` in this frame (its first view that has one), else the default.
fn accuracy(problem: &FrameProblem, c: usize) -> PoseAccuracy {
    problem
        .obs
        .views
        .iter()
        .filter(|v| v.camera == c)
        .find_map(|v| v.accuracy)
        .unwrap_or(problem.config.default_camera_accuracy)
}

/// Usable keypoints camera `c` sees in this frame.
fn keypoints_of(problem: &FrameProblem, c: usize) -> usize {
    let min_c = problem.config.min_confidence;
    problem
        .obs
        .views
        .iter()
        .filter(|v| v.camera == c)
        .flat_map(|v| &v.detections)
        .map(|d| d.usable(min_c))
        .sum()
}

/// Weight multiplying `(δ/σ)²` for camera `c`.
pub fn prior_weight(problem: &FrameProblem, c: usize) -> f64 {
    let cfg = problem.config;
    let unit = cfg.weight_2d * cfg.keypoint_noise_px.powi(2) / cfg.sigma_2d_px.powi(2);
    let growth = if cfg.camera_prior_reference_keypoints > 0.0 {
        (keypoints_of(problem, c) as f64 / cfg.camera_prior_reference_keypoints).max(1.0)
    } else {
        1.0
    };
    unit * growth
}

pub fn add_gaussian_camera_prior(problem: &FrameProblem, s: &FrameState, ne: &mut NormalEquations) {
    let l = &problem.layout;
    for (c, corr) in s.cameras.iter().enumerate().take(l.num_cameras) {
        if problem.fixed[l.camera(c)] {
            continue;
        }
        let acc = accuracy(problem, c);
        let w = prior_weight(problem, c);
        for (offset, v, sigma) in [
            (0, corr.rotation_rad, acc.rotation_sigma_rad),
            (3, corr.translation_m, acc.position_sigma_m),
        ] {
            if !(sigma > 0.0 && sigma.is_finite()) {
                continue;
            }
            for k in 0..3 {
                ne.add_quadratic(&[l.camera(c) + offset + k], &[1.0 / sigma], v[k] / sigma, w);
            }
        }
    }
}

/// Mean distance from the centroid, and the unit vectors centroid → point.
fn spread(points: &[Vector3<f64>]) -> (f64, Vec<Vector3<f64>>) {
    let n = points.len() as f64;
    let centroid = points.iter().sum::<Vector3<f64>>() / n;
    let dirs: Vec<Vector3<f64>> = points
        .iter()
        .map(|p| (p - centroid).try_normalize(1e-9).unwrap_or_else(Vector3::zeros))
        .collect();
    let mean = points.iter().map(|p| (p - centroid).norm()).sum::<f64>() / n;
    (mean, dirs)
}

/// The rig-scale gauge over the cameras seen in this frame (at least two, one of them free).
pub fn add_rig_scale_gauge(problem: &FrameProblem, s: &FrameState, ne: &mut NormalEquations) {
    let l = &problem.layout;
    let mut cams: Vec<usize> = problem
        .obs
        .views
        .iter()
        .map(|v| v.camera)
        .filter(|&c| c < l.num_cameras)
        .collect();
    cams.sort_unstable();
    cams.dedup();
    if cams.len() < 2 || cams.iter().all(|&c| problem.fixed[l.camera(c)]) {
        return;
    }
    let logged: Vec<Vector3<f64>> = cams
        .iter()
        .filter_map(|&c| problem.obs.views.iter().find(|v| v.camera == c))
        .map(|v| v.logged_pose.position_enu_m)
        .collect();
    let corrected: Vec<Vector3<f64>> = cams
        .iter()
        .zip(&logged)
        .map(|(&c, p)| p + s.cameras.get(c).map(|k| k.translation_m).unwrap_or_else(Vector3::zeros))
        .collect();
    let (s0, _) = spread(&logged);
    if s0 < 1e-6 {
        return;
    }
    let (s1, dirs) = spread(&corrected);
    let n = cams.len() as f64;
    let mean_dir = dirs.iter().sum::<Vector3<f64>>() / n;
    let mut cols = Vec::with_capacity(3 * cams.len());
    let mut jac = Vec::with_capacity(3 * cams.len());
    for (&c, d) in cams.iter().zip(&dirs) {
        if problem.fixed[l.camera(c)] {
            continue;
        }
        // ∂S/∂p_j = (u_j − ū)/N.
        let g = (d - mean_dir) / (n * s0);
        for k in 0..3 {
            cols.push(l.camera(c) + 3 + k);
            jac.push(g[k]);
        }
    }
    ne.add_quadratic(&cols, &jac, s1 / s0 - 1.0, problem.config.weight_rig_scale);
}
