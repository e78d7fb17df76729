//! Axis-angle helpers shared by skinning, motion and the solver's derivatives.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// Rodrigues: axis-angle (axis × angle, radians) → rotation matrix.
pub fn matrix_from_axis_angle(w: &Vector3<f64>) -> Matrix3<f64> {
    Rotation3::from_scaled_axis(*w).into_inner()
}

/// Rotation matrix → axis-angle with angle in [0, π].
pub fn axis_angle_from_matrix(r: &Matrix3<f64>) -> Vector3<f64> {
    UnitQuaternion::from_matrix(r).scaled_axis()
}

/// Left Jacobian of SO(3): `exp(w + δ) ≈ exp(J_l(w) δ) · exp(w)`.
pub fn so3_left_jacobian(w: &Vector3<f64>) -> Matrix3<f64> {
    let theta2 = w.norm_squared();
    let k = w.cross_matrix();
    if theta2 < 1e-10 {
        return Matrix3::identity() + 0.5 * k + (1.0 / 6.0) * k * k;
    }
    let theta = theta2.sqrt();
    let a = (1.0 - theta.cos()) / theta2;
    let b = (theta - theta.sin()) / (theta2 * theta);
    Matrix3::identity() + a * k + b * k * k
}

/// Spherical interpolation of two local rotations given as axis-angles.
pub fn slerp_axis_angle(a: &Vector3<f64>, b: &Vector3<f64>, t: f64) -> Vector3<f64> {
    let qa = UnitQuaternion::from_scaled_axis(*a);
    let qb = UnitQuaternion::from_scaled_axis(*b);
    // Shortest path; `slerp` fails only for antipodal quaternions, which `try_slerp` reports.
    match qa.try_slerp(&qb, t, 1e-9) {
        Some(q) => q.scaled_axis(),
        None => {
            if t < 0.5 {
                *a
            } else {
                *b
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn left_jacobian_matches_finite_differences() {
        for w in [
            Vector3::new(0.3, -0.7, 1.1),
            Vector3::new(1e-7, 0.0, 2e-7),
            Vector3::new(0.0, 2.5, 0.4),
        ] {
            let jl = so3_left_jacobian(&w);
            let r0 = matrix_from_axis_angle(&w);
            let h = 1e-6;
            for k in 0..3 {
                let mut d = Vector3::zeros();
                d[k] = h;
                // exp(w + d) exp(w)^T ≈ exp(J_l d)
                let dr = matrix_from_axis_angle(&(w + d)) * r0.transpose();
                let phi = axis_angle_from_matrix(&dr) / h;
                assert!(
                    (phi - jl.column(k)).norm() < 1e-5,
                    "w={w:?} k={k}: {phi:?} vs {:?}",
                    jl.column(k)
                );
            }
        }
    }

    #[test]
    fn slerp_endpoints_and_midpoint() {
        let a = Vector3::new(0.0, 0.0, 0.2);
        let b = Vector3::new(0.0, 0.0, 0.6);
        assert!((slerp_axis_angle(&a, &b, 0.0) - a).norm() < 1e-12);
        assert!((slerp_axis_angle(&a, &b, 1.0) - b).norm() < 1e-12);
        assert!((slerp_axis_angle(&a, &b, 0.5) - Vector3::new(0.0, 0.0, 0.4)).norm() < 1e-12);
    }
}
