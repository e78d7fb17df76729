//! Pinhole camera with radial–tangential (OpenCV "plumb bob") distortion.
//!
//! Pixel convention (OpenCV's): (u, v) with u to the right, v down, the centre of the top-left
//! pixel at (0, 0). Points are in the camera optical frame (x right, y down, z forward), see
//! [`crate::frames`].

use nalgebra::{Matrix2, Matrix2x3, Matrix3, SMatrix, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::frames::CameraPose;

/// Points closer than this along the optical axis do not project.
pub const MIN_DEPTH_M: f64 = 1e-3;

/// Intrinsic calibration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub width_px: u32,
    pub height_px: u32,
    pub fx_px: f64,
    pub fy_px: f64,
    pub cx_px: f64,
    pub cy_px: f64,
    /// OpenCV order: k1, k2, p1, p2, k3.
    pub distortion: [f64; 5],
}

/// Jacobian of a pixel w.r.t. a camera pose perturbation `[δθ (world), δc (world)]` with
/// `enu_from_optical' = exp(δθ) · enu_from_optical` and `position' = position + δc`.
pub type PoseJacobian = SMatrix<f64, 2, 6>;

impl Intrinsics {
    /// An ideal camera with a horizontal field of view, principal point at the centre.
    pub fn from_hfov(width_px: u32, height_px: u32, hfov_rad: f64) -> Self {
        let f = 0.5 * width_px as f64 / (0.5 * hfov_rad).tan();
        Intrinsics {
            width_px,
            height_px,
            fx_px: f,
            fy_px: f,
            cx_px: 0.5 * width_px as f64,
            cy_px: 0.5 * height_px as f64,
            distortion: [0.0; 5],
        }
    }

    /// Same camera at another resolution (the optics are unchanged, pixels scale).
    pub fn scaled_to(&self, width_px: u32, height_px: u32) -> Self {
        let sx = width_px as f64 / self.width_px as f64;
        let sy = height_px as f64 / self.height_px as f64;
        Intrinsics {
            width_px,
            height_px,
            fx_px: self.fx_px * sx,
            fy_px: self.fy_px * sy,
            cx_px: self.cx_px * sx,
            cy_px: self.cy_px * sy,
            distortion: self.distortion,
        }
    }

    /// Normalised image coordinates → distorted normalised coordinates, with its Jacobian.
    fn distort(&self, n: &Vector2<f64>) -> (Vector2<f64>, Matrix2<f64>) {
        let [k1, k2, p1, p2, k3] = self.distortion;
        let (x, y) = (n.x, n.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let dradial_dr2 = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        let j = Matrix2::new(
            radial + 2.0 * x * x * dradial_dr2 + 2.0 * p1 * y + 6.0 * p2 * x,
            2.0 * x * y * dradial_dr2 + 2.0 * p1 * x + 2.0 * p2 * y,
            2.0 * x * y * dradial_dr2 + 2.0 * p1 * x + 2.0 * p2 * y,
            radial + 2.0 * y * y * dradial_dr2 + 6.0 * p1 * y + 2.0 * p2 * x,
        );
        (Vector2::new(xd, yd), j)
    }

    /// Optical-frame point → pixel; `None` behind or too close to the camera.
    pub fn project(&self, p_optical_m: &Vector3<f64>) -> Option<Vector2<f64>> {
        self.project_with_jacobian(p_optical_m).map(|(px, _)| px)
    }

    /// Pixel and its Jacobian w.r.t. the optical-frame point.
    pub fn project_with_jacobian(&self, p: &Vector3<f64>) -> Option<(Vector2<f64>, Matrix2x3<f64>)> {
        // Written so that a NaN depth is rejected too.
        if p.z.is_nan() || p.z <= MIN_DEPTH_M {
            return None;
        }
        let iz = 1.0 / p.z;
        let n = Vector2::new(p.x * iz, p.y * iz);
        let (d, jd) = self.distort(&n);
        let px = Vector2::new(self.fx_px * d.x + self.cx_px, self.fy_px * d.y + self.cy_px);
        let jn = Matrix2x3::new(iz, 0.0, -p.x * iz * iz, 0.0, iz, -p.y * iz * iz);
        let jf = Matrix2::new(self.fx_px, 0.0, 0.0, self.fy_px);
        Some((px, jf * jd * jn))
    }

    /// Pixel → unit ray in the optical frame (undistorted by Gauss–Newton iteration).
    pub fn unproject(&self, px: &Vector2<f64>) -> Vector3<f64> {
        let target = Vector2::new((px.x - self.cx_px) / self.fx_px, (px.y - self.cy_px) / self.fy_px);
        let mut n = target;
        for _ in 0..20 {
            let (d, j) = self.distort(&n);
            let r = d - target;
            if r.norm() < 1e-14 {
                break;
            }
            match j.try_inverse() {
                Some(ji) => n -= ji * r,
                None => break,
            }
        }
        Vector3::new(n.x, n.y, 1.0).normalize()
    }

    /// Whether a pixel lies inside the image.
    pub fn contains(&self, px: &Vector2<f64>) -> bool {
        px.x >= 0.0 && px.y >= 0.0 && px.x < self.width_px as f64 && px.y < self.height_px as f64
    }

    /// World point → pixel through a posed camera.
    pub fn project_world(&self, pose: &CameraPose, p_enu_m: &Vector3<f64>) -> Option<Vector2<f64>> {
        self.project(&pose.world_to_optical(p_enu_m))
    }

    /// World point → pixel, with Jacobians w.r.t. the world point (2×3) and the camera pose
    /// perturbation (2×6, see [`PoseJacobian`]).
    pub fn project_world_with_jacobians(
        &self,
        pose: &CameraPose,
        p_enu_m: &Vector3<f64>,
    ) -> Option<(Vector2<f64>, Matrix2x3<f64>, PoseJacobian)> {
        let rt: Matrix3<f64> = pose.enu_from_optical.inverse().to_rotation_matrix().into_inner();
        let d = p_enu_m - pose.position_enu_m;
        let (px, jp) = self.project_with_jacobian(&(rt * d))?;
        let j_point = jp * rt;
        let mut j_pose = PoseJacobian::zeros();
        // p_opt = Rᵀ exp(−δθ)(X − c − δc) ⇒ ∂p/∂δθ = Rᵀ[d]×, ∂p/∂δc = −Rᵀ.
        j_pose
            .fixed_view_mut::<2, 3>(0, 0)
            .copy_from(&(jp * rt * d.cross_matrix()));
        j_pose.fixed_view_mut::<2, 3>(0, 3).copy_from(&(-j_point));
        Some((px, j_point, j_pose))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::{CameraMount, Rot, enu_from_frd_euler};

    fn cam() -> Intrinsics {
        Intrinsics {
            width_px: 640,
            height_px: 480,
            fx_px: 500.0,
            fy_px: 505.0,
            cx_px: 321.0,
            cy_px: 239.0,
            distortion: [-0.12, 0.03, 0.001, -0.0015, 0.002],
        }
    }

    #[test]
    fn principal_point_and_behind_camera() {
        let c = cam();
        let px = c.project(&Vector3::new(0.0, 0.0, 5.0)).unwrap();
        assert!((px - Vector2::new(321.0, 239.0)).norm() < 1e-12);
        assert!(c.project(&Vector3::new(0.0, 0.0, -5.0)).is_none());
        assert!(c.project(&Vector3::new(1.0, 0.0, f64::NAN)).is_none());
    }

    #[test]
    fn unproject_inverts_project() {
        let c = cam();
        for p in [
            Vector3::new(0.3, -0.2, 1.0),
            Vector3::new(-1.5, 1.0, 4.0),
            Vector3::new(2.0, 1.4, 3.0),
        ] {
            let px = c.project(&p).unwrap();
            let ray = c.unproject(&px);
            assert!((ray - p.normalize()).norm() < 1e-9, "{p:?}");
        }
    }

    #[test]
    fn point_jacobian_matches_finite_differences() {
        let c = cam();
        let p = Vector3::new(0.7, -0.4, 3.0);
        let (_, j) = c.project_with_jacobian(&p).unwrap();
        let h = 1e-6;
        for k in 0..3 {
            let mut dp = Vector3::zeros();
            dp[k] = h;
            let num = (c.project(&(p + dp)).unwrap() - c.project(&(p - dp)).unwrap()) / (2.0 * h);
            assert!(
                (num - j.column(k)).norm() < 1e-5,
                "axis {k}: {num:?} vs {:?}",
                j.column(k)
            );
        }
    }

    #[test]
    fn pose_jacobian_matches_finite_differences() {
        let c = cam();
        let mount = CameraMount::pitched(0.6, 0.1, [0.1, 0.0, 0.1]);
        let pose = mount.camera_pose(&Vector3::new(1.0, -8.0, 8.0), &enu_from_frd_euler(0.05, -0.02, 0.3));
        let x = Vector3::new(0.5, 0.3, 1.0);
        let (_, jx, jpose) = c.project_world_with_jacobians(&pose, &x).unwrap();
        let h = 1e-6;
        for k in 0..3 {
            let mut d = Vector3::zeros();
            d[k] = h;
            let num =
                (c.project_world(&pose, &(x + d)).unwrap() - c.project_world(&pose, &(x - d)).unwrap()) / (2.0 * h);
            assert!((num - jx.column(k)).norm() < 1e-4);
            // rotation perturbation
            let rp = CameraPose {
                enu_from_optical: Rot::from_scaled_axis(d) * pose.enu_from_optical,
                ..pose
            };
            let rm = CameraPose {
                enu_from_optical: Rot::from_scaled_axis(-d) * pose.enu_from_optical,
                ..pose
            };
            let num = (c.project_world(&rp, &x).unwrap() - c.project_world(&rm, &x).unwrap()) / (2.0 * h);
            assert!(
                (num - jpose.column(k)).norm() < 1e-3,
                "rot {k}: {num:?} vs {:?}",
                jpose.column(k)
            );
            // translation perturbation
            let tp = CameraPose {
                position_enu_m: pose.position_enu_m + d,
                ..pose
            };
            let tm = CameraPose {
                position_enu_m: pose.position_enu_m - d,
                ..pose
            };
            let num = (c.project_world(&tp, &x).unwrap() - c.project_world(&tm, &x).unwrap()) / (2.0 * h);
            assert!((num - jpose.column(k + 3)).norm() < 1e-4);
        }
    }

    #[test]
    fn hfov_constructor_and_scaling() {
        let c = Intrinsics::from_hfov(1920, 1080, 90f64.to_radians());
        assert!((c.fx_px - 960.0).abs() < 1e-9);
        let s = c.scaled_to(640, 360);
        assert!((s.fx_px - 320.0).abs() < 1e-9 && (s.cy_px - 180.0).abs() < 1e-9);
        assert!(s.contains(&Vector2::new(10.0, 10.0)) && !s.contains(&Vector2::new(640.0, 10.0)));
    }
}
