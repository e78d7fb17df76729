//! Initial root position by least-squares ray intersection of the pelvis-like keypoints.

use aircap_body::joints::{L_HIP, PELVIS, R_HIP};
use aircap_body::keypoints::KeypointSource;
use nalgebra::{Matrix3, Vector3};

use super::observation::FrameObservation;

/// World (ENU) point closest to the rays through each view's hip keypoints; `None` with fewer
/// than two views or near-parallel rays.
pub fn triangulate_pelvis_enu(obs: &FrameObservation, min_confidence: f64) -> Option<Vector3<f64>> {
    let mut a = Matrix3::zeros();
    let mut b = Vector3::zeros();
    let mut rays = 0;
    for view in &obs.views {
        let mut sum = nalgebra::Vector2::zeros();
        let mut n = 0.0;
        for det in &view.detections {
            for (kp, src) in det.keypoints.iter().zip(det.layout.sources()) {
                let is_hip = matches!(src, KeypointSource::Joint(j) if j == PELVIS || j == L_HIP || j == R_HIP);
                if let (true, Some(kp)) = (is_hip, kp)
                    && kp.confidence > min_confidence
                    && kp.pixel_px.iter().all(|v| v.is_finite())
                {
                    sum += kp.pixel_px;
                    n += 1.0;
                }
            }
        }
        if n == 0.0 {
            continue;
        }
        let ray_opt = view.intrinsics.unproject(&(sum / n));
        let d = view.logged_pose.enu_from_optical * ray_opt;
        let p = Matrix3::identity() - d * d.transpose();
        a += p;
        b += p * view.logged_pose.position_enu_m;
        rays += 1;
    }
    if rays < 2 {
        return None;
    }
    let x = a.try_inverse()? * b;
    x.iter().all(|v| v.is_finite()).then_some(x)
}
