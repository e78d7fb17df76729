//! The body-model frame (SMPL's): x = the body's left, y = up, z = the facing direction.
//!
//! [`enu_from_body_model`] is the only place this frame is related to the world ENU frame: a body
//! at zero heading faces north, so x → west (−E), y → up (U), z → north (N).

use aircap_protocol::frames::Rot;
use nalgebra::{Matrix3, Rotation3};

/// `enu_from_body_model` for a body facing north (zero heading).
pub fn enu_from_body_model() -> Rot {
    // Columns are the images of the body-model axes in ENU.
    Rot::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::new(
        -1.0, 0.0, 0.0, //
        0.0, 0.0, 1.0, //
        0.0, 1.0, 0.0,
    )))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn axes_map_as_documented() {
        let r = enu_from_body_model();
        assert!((r * Vector3::x() - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-12);
        assert!((r * Vector3::y() - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-12);
        assert!((r * Vector3::z() - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-12);
        assert!((r.to_rotation_matrix().matrix().determinant() - 1.0).abs() < 1e-12);
    }
}
