//! Pixel errors of a fitted frame against detections (the fitted body's keypoints projected
//! through the corrected cameras): what the held-out check and the run report measure.

use aircap_body::BodyModel;
use aircap_body::frames::enu_from_body_model;

use super::observation::FrameObservation;
use super::params::FrameState;

/// Distances (pixels) of every usable keypoint of `obs` from the fitted body's projection.
pub fn pixel_errors(model: &BodyModel, state: &FrameState, obs: &FrameObservation, min_confidence: f64) -> Vec<f64> {
    let sk = model.skeleton(&state.pose, &state.shape);
    let e = enu_from_body_model();
    let mut out = Vec::new();
    for view in &obs.views {
        let pose = state
            .cameras
            .get(view.camera)
            .map(|c| c.apply(&view.logged_pose))
            .unwrap_or(view.logged_pose);
        for det in &view.detections {
            // The fitted body's own landmarks: mesh-regressed offsets follow its shape.
            for (kp, src) in det
                .keypoints
                .iter()
                .zip(model.keypoint_sources_at(det.layout, &state.shape))
            {
                let Some(kp) = kp else { continue };
                if kp.confidence.is_nan()
                    || kp.confidence <= min_confidence
                    || !kp.pixel_px.iter().all(|v| v.is_finite())
                {
                    continue;
                }
                if let Some(px) = view.intrinsics.project_world(&pose, &(e * src.position(&sk))) {
                    out.push((px - kp.pixel_px).norm());
                }
            }
        }
    }
    out
}

/// Median of `v` (NaN when empty): robust to the outlier detections the fit down-weights.
pub fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}
