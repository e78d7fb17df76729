//! Map geometry: a camera's footprint on the ground and a covariance's ellipse (ENU metres).

use aircap_protocol::camera::Intrinsics;
use aircap_protocol::frames::WirePose;
use nalgebra::{Matrix2, Vector2};

/// Where rays that miss the ground (at or above the horizon) are cut off.
pub const FOOTPRINT_MAX_RANGE_M: f64 = 80.0;

/// The four image corners' rays intersected with the horizontal plane `up = ground_up_m`,
/// as east/north points (corner order: top-left, top-right, bottom-right, bottom-left).
/// Rays that do not descend are cut at [`FOOTPRINT_MAX_RANGE_M`] horizontally.
pub fn camera_footprint_en_m(pose: &WirePose, intrinsics: &Intrinsics, ground_up_m: f64) -> Option<[[f64; 2]; 4]> {
    let cam = pose.to_camera_pose()?;
    let (w, h) = (intrinsics.width_px as f64, intrinsics.height_px as f64);
    let corners = [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]];
    let origin = cam.position_enu_m;
    let mut out = [[0.0; 2]; 4];
    for (o, c) in out.iter_mut().zip(corners) {
        let ray = cam.enu_from_optical * intrinsics.unproject(&Vector2::new(c[0], c[1]));
        let drop_m = origin.z - ground_up_m;
        let horizontal = (ray.x * ray.x + ray.y * ray.y).sqrt();
        let p = if ray.z < -1e-6 && drop_m > 0.0 {
            let t = drop_m / -ray.z;
            let t = if horizontal * t > FOOTPRINT_MAX_RANGE_M {
                FOOTPRINT_MAX_RANGE_M / horizontal
            } else {
                t
            };
            origin + ray * t
        } else if horizontal > 1e-9 {
            origin + ray * (FOOTPRINT_MAX_RANGE_M / horizontal)
        } else {
            origin
        };
        *o = [p.x, p.y];
    }
    Some(out)
}

/// Semi-axes (metres) and the angle of the major axis from east (radians, counter-clockwise)
/// of the `k_sigma` ellipse of a 2×2 east/north covariance; `None` when it is not a covariance.
pub fn covariance_ellipse(cov_en_m2: [[f64; 2]; 2], k_sigma: f64) -> Option<(f64, f64, f64)> {
    let m = Matrix2::new(cov_en_m2[0][0], cov_en_m2[0][1], cov_en_m2[1][0], cov_en_m2[1][1]);
    if !m.iter().all(|v| v.is_finite()) {
        return None;
    }
    let sym = (m + m.transpose()) * 0.5;
    let eig = sym.symmetric_eigen();
    let (i_major, i_minor) = if eig.eigenvalues[0] >= eig.eigenvalues[1] {
        (0, 1)
    } else {
        (1, 0)
    };
    let (l_major, l_minor) = (eig.eigenvalues[i_major], eig.eigenvalues[i_minor]);
    if l_minor < -1e-9 {
        return None;
    }
    let v = eig.eigenvectors.column(i_major);
    Some((
        k_sigma * l_major.max(0.0).sqrt(),
        k_sigma * l_minor.max(0.0).sqrt(),
        v[1].atan2(v[0]),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use aircap_protocol::frames::{CameraMount, enu_from_frd_euler};
    use nalgebra::Vector3;

    #[test]
    fn a_nadir_camera_sees_a_rectangle_below_it() {
        // Straight down from 10 m: 90° pitch, 90° horizontal field of view → ±10 m east-west.
        let intr = Intrinsics::from_hfov(640, 480, std::f64::consts::FRAC_PI_2);
        let mount = CameraMount::pitched(std::f64::consts::FRAC_PI_2, 0.0, [0.0; 3]);
        let pose = mount
            .camera_pose(&Vector3::new(5.0, 0.0, 10.0), &enu_from_frd_euler(0.0, 0.0, 0.0))
            .to_wire();
        let fp = camera_footprint_en_m(&pose, &intr, 0.0).unwrap();
        let xs: Vec<f64> = fp.iter().map(|p| p[0] - 5.0).collect();
        let ys: Vec<f64> = fp.iter().map(|p| p[1]).collect();
        let span = |v: &[f64]| v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min);
        // The long image side spans 20 m, the short one 15 m (480/640 of it).
        let (a, b) = (span(&xs), span(&ys));
        let (long, short) = if a > b { (a, b) } else { (b, a) };
        assert!((long - 20.0).abs() < 1e-6, "{fp:?}");
        assert!((short - 15.0).abs() < 1e-6, "{fp:?}");
    }

    #[test]
    fn a_level_camera_is_cut_at_the_maximum_range() {
        let intr = Intrinsics::from_hfov(640, 480, 1.0);
        let mount = CameraMount::pitched(0.0, 0.0, [0.0; 3]);
        let pose = mount
            .camera_pose(&Vector3::new(0.0, 0.0, 10.0), &enu_from_frd_euler(0.0, 0.0, 0.0))
            .to_wire();
        let fp = camera_footprint_en_m(&pose, &intr, 0.0).unwrap();
        for p in fp {
            assert!(
                (p[0] * p[0] + p[1] * p[1]).sqrt() <= FOOTPRINT_MAX_RANGE_M + 1e-6,
                "{p:?}"
            );
        }
    }

    #[test]
    fn ellipse_axes_follow_the_eigenvalues() {
        let (a, b, ang) = covariance_ellipse([[4.0, 0.0], [0.0, 1.0]], 2.0).unwrap();
        assert!((a - 4.0).abs() < 1e-9 && (b - 2.0).abs() < 1e-9);
        assert!(ang.sin().abs() < 1e-9, "major axis along east");
        let (_, _, ang) = covariance_ellipse([[1.0, 0.0], [0.0, 9.0]], 1.0).unwrap();
        assert!((ang.abs() - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        assert!(covariance_ellipse([[1.0, 0.0], [0.0, -3.0]], 1.0).is_none());
        assert!(covariance_ellipse([[f64::NAN, 0.0], [0.0, 1.0]], 1.0).is_none());
    }
}
