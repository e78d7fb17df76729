//! Reference frames and rotation conventions — written down once, here.
//!
//! # Frames
//! - **World / fleet frame**: local ENU (x east, y north, z up, metres) about the
//!   [`FleetOrigin`](crate::geodesy::FleetOrigin). Everything shared between processes uses it.
//! - **NED**: x north, y east, z down — the autopilot's local frame. Converted only by
//!   [`enu_to_ned`] / [`ned_to_enu`] and the attitude helpers below.
//! - **Body (FRD)**: x forward, y right, z down, fixed to the MAV (MAVLink / PX4 / ArduPilot).
//! - **Camera optical**: x right, y down, z forward along the optical axis (OpenCV).
//!
//! # Rotations
//! A rotation named `a_from_b` (type [`Rot`]) maps a vector expressed in frame `b` into frame
//! `a`: `v_a = a_from_b * v_b`. Equivalently it is the orientation of frame `b` seen from `a`.
//! On the wire a rotation is a unit quaternion [`Quat`] (Hamilton, `w, x, y, z`).
//! Autopilot Euler angles are ZYX (yaw, pitch, roll) of FRD relative to NED.

use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Rotation type used in computations.
pub type Rot = UnitQuaternion<f64>;

/// A rotation on the wire: Hamilton unit quaternion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quat {
    pub w: f64,
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl Quat {
    pub const IDENTITY: Quat = Quat {
        w: 1.0,
        x: 0.0,
        y: 0.0,
        z: 0.0,
    };

    pub fn from_rot(r: &Rot) -> Self {
        let q = r.quaternion();
        Quat {
            w: q.w,
            x: q.i,
            y: q.j,
            z: q.k,
        }
    }

    /// Normalises; a zero or non-finite quaternion gives `None`.
    pub fn to_rot(&self) -> Option<Rot> {
        let q = Quaternion::new(self.w, self.x, self.y, self.z);
        let n = q.norm();
        if !n.is_finite() || n < 1e-9 {
            return None;
        }
        Some(UnitQuaternion::new_normalize(q))
    }

    pub fn norm(&self) -> f64 {
        (self.w * self.w + self.x * self.x + self.y * self.y + self.z * self.z).sqrt()
    }
}

/// ENU vector → NED vector (same physical vector).
pub fn enu_to_ned(v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.y, v.x, -v.z)
}

/// NED vector → ENU vector.
pub fn ned_to_enu(v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.y, v.x, -v.z)
}

/// The constant rotation `enu_from_ned` (a reflection-free axis swap).
pub fn enu_from_ned() -> Rot {
    Rot::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 1.0, 0.0, //
        1.0, 0.0, 0.0, //
        0.0, 0.0, -1.0,
    )))
}

/// Autopilot attitude (roll, pitch, yaw of FRD relative to NED, ZYX order, radians) →
/// `ned_from_frd`.
pub fn ned_from_frd_euler(roll_rad: f64, pitch_rad: f64, yaw_rad: f64) -> Rot {
    Rot::from_euler_angles(roll_rad, pitch_rad, yaw_rad)
}

/// Autopilot attitude → `enu_from_frd`, the MAV attitude in the world frame.
pub fn enu_from_frd_euler(roll_rad: f64, pitch_rad: f64, yaw_rad: f64) -> Rot {
    enu_from_ned() * ned_from_frd_euler(roll_rad, pitch_rad, yaw_rad)
}

/// `enu_from_frd` → (roll, pitch, yaw) of FRD relative to NED, radians.
pub fn frd_euler_from_enu(enu_from_frd: &Rot) -> (f64, f64, f64) {
    (enu_from_ned().inverse() * enu_from_frd).euler_angles()
}

/// NED heading (0 = north, +π/2 = east, radians) of a horizontal ENU direction.
pub fn heading_ned_rad(direction_enu: &Vector3<f64>) -> f64 {
    direction_enu.x.atan2(direction_enu.y)
}

/// `frd_from_optical` for a camera looking straight forward: optical z = body x,
/// optical x = body y, optical y = body z.
pub fn frd_from_optical_forward() -> Rot {
    Rot::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 0.0, 1.0, //
        1.0, 0.0, 0.0, //
        0.0, 1.0, 0.0,
    )))
}

/// The fixed, calibrated transform from the MAV body (FRD) to the camera optical frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraMount {
    /// Optical centre in the body frame (FRD, metres) relative to the point whose position the
    /// autopilot reports (GPS antenna / EKF reference point).
    pub translation_frd_m: [f64; 3],
    /// `frd_from_optical`.
    pub frd_from_optical: Quat,
}

impl CameraMount {
    /// A camera looking forward, pitched down by `pitch_down_rad`, turned right by `yaw_right_rad`
    /// about the body z axis, offset by `translation_frd_m`.
    pub fn pitched(pitch_down_rad: f64, yaw_right_rad: f64, translation_frd_m: [f64; 3]) -> Self {
        // A positive rotation about FRD y raises the nose, so pitching down is negative.
        let r = Rot::from_axis_angle(&Vector3::z_axis(), yaw_right_rad)
            * Rot::from_axis_angle(&Vector3::y_axis(), -pitch_down_rad)
            * frd_from_optical_forward();
        CameraMount {
            translation_frd_m,
            frd_from_optical: Quat::from_rot(&r),
        }
    }

    pub fn frd_from_optical(&self) -> Rot {
        self.frd_from_optical.to_rot().unwrap_or_else(frd_from_optical_forward)
    }

    /// Camera pose in the world frame from the MAV pose in the world frame.
    pub fn camera_pose(&self, mav_position_enu_m: &Vector3<f64>, enu_from_frd: &Rot) -> CameraPose {
        let t = Vector3::from(self.translation_frd_m);
        CameraPose {
            position_enu_m: mav_position_enu_m + enu_from_frd * t,
            enu_from_optical: enu_from_frd * self.frd_from_optical(),
        }
    }
}

/// A camera's pose in the world frame, the form every algorithm uses.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraPose {
    /// Optical centre, world ENU, metres.
    pub position_enu_m: Vector3<f64>,
    /// `enu_from_optical`.
    pub enu_from_optical: Rot,
}

impl CameraPose {
    /// World point → optical frame.
    pub fn world_to_optical(&self, p_enu_m: &Vector3<f64>) -> Vector3<f64> {
        self.enu_from_optical
            .inverse_transform_vector(&(p_enu_m - self.position_enu_m))
    }

    /// Optical frame point → world.
    pub fn optical_to_world(&self, p_optical_m: &Vector3<f64>) -> Vector3<f64> {
        self.position_enu_m + self.enu_from_optical * p_optical_m
    }

    /// From an OpenCV extrinsic calibration (world → camera: `x_cam = R·x_world + t`, camera axes
    /// x right, y down, z forward, as the optical frame here). `None` when `R` is not a rotation
    /// (orthonormality or determinant off by more than 1e-6) or a value is not finite.
    pub fn from_opencv(r_cam_from_world: &Matrix3<f64>, t_m: &Vector3<f64>) -> Option<Self> {
        let finite = r_cam_from_world.iter().chain(t_m.iter()).all(|v| v.is_finite());
        let ortho = (r_cam_from_world * r_cam_from_world.transpose() - Matrix3::identity()).amax() < 1e-6;
        if !finite || !ortho || (r_cam_from_world.determinant() - 1.0).abs() > 1e-6 {
            return None;
        }
        let enu_from_optical =
            Rot::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r_cam_from_world.transpose()));
        Some(CameraPose {
            position_enu_m: -(r_cam_from_world.transpose() * t_m),
            enu_from_optical,
        })
    }

    /// The OpenCV extrinsics `(R, t)` (world → camera) of this pose; inverse of [`Self::from_opencv`].
    pub fn to_opencv(&self) -> (Matrix3<f64>, Vector3<f64>) {
        let r = self.enu_from_optical.inverse().to_rotation_matrix().into_inner();
        (r, -(r * self.position_enu_m))
    }

    pub fn to_wire(&self) -> WirePose {
        WirePose {
            position_enu_m: self.position_enu_m.into(),
            orientation: Quat::from_rot(&self.enu_from_optical),
        }
    }
}

/// A pose on the wire: position in world ENU and the orientation `enu_from_<frame>`; which
/// frame is named by the field holding it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WirePose {
    pub position_enu_m: [f64; 3],
    pub orientation: Quat,
}

impl WirePose {
    pub fn to_camera_pose(&self) -> Option<CameraPose> {
        Some(CameraPose {
            position_enu_m: Vector3::from(self.position_enu_m),
            enu_from_optical: self.orientation.to_rot()?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn enu_ned_swap_is_an_involution_and_a_rotation() {
        let v = Vector3::new(1.0, 2.0, 3.0);
        assert_eq!(enu_to_ned(&v), Vector3::new(2.0, 1.0, -3.0));
        assert_eq!(ned_to_enu(&enu_to_ned(&v)), v);
        assert!((enu_from_ned() * enu_to_ned(&v) - v).norm() < 1e-12);
        assert!((enu_from_ned().to_rotation_matrix().matrix().determinant() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn yaw_east_points_body_forward_east() {
        // Yaw = +90° in NED: nose east.
        let r = enu_from_frd_euler(0.0, 0.0, FRAC_PI_2);
        let fwd = r * Vector3::x();
        assert!((fwd - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12, "{fwd:?}");
        let down = r * Vector3::z();
        assert!((down - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
        let (roll, pitch, yaw) = frd_euler_from_enu(&r);
        assert!(roll.abs() < 1e-12 && pitch.abs() < 1e-12 && (yaw - FRAC_PI_2).abs() < 1e-12);
        assert!((heading_ned_rad(&Vector3::new(1.0, 0.0, 0.0)) - FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn positive_pitch_raises_the_nose() {
        let r = enu_from_frd_euler(0.0, 0.3, 0.0);
        assert!((r * Vector3::x()).z > 0.0);
    }

    #[test]
    fn pitched_camera_looks_forward_and_down() {
        let mount = CameraMount::pitched(0.5, 0.0, [0.1, 0.0, 0.05]);
        // MAV at 8 m facing north.
        let pose = mount.camera_pose(&Vector3::new(0.0, 0.0, 8.0), &enu_from_frd_euler(0.0, 0.0, 0.0));
        let axis = pose.enu_from_optical * Vector3::z();
        assert!(axis.y > 0.8 && axis.z < -0.4, "optical axis {axis:?}");
        // Optical x (image right) points east when facing north.
        let right = pose.enu_from_optical * Vector3::x();
        assert!((right - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-9);
        // The 0.1 m forward offset lands north of the MAV.
        assert!((pose.position_enu_m - Vector3::new(0.0, 0.1, 7.95)).norm() < 1e-12);
        let p = Vector3::new(1.0, 9.0, 0.0);
        assert!((pose.optical_to_world(&pose.world_to_optical(&p)) - p).norm() < 1e-12);
    }

    #[test]
    fn quat_wire_round_trip_and_rejects_zero() {
        let r = Rot::from_euler_angles(0.1, -0.2, 2.0);
        let back = Quat::from_rot(&r).to_rot().unwrap();
        assert!(r.angle_to(&back) < 1e-12);
        assert!(
            Quat {
                w: 0.0,
                x: 0.0,
                y: 0.0,
                z: 0.0
            }
            .to_rot()
            .is_none()
        );
        assert!(
            Quat {
                w: f64::NAN,
                x: 0.0,
                y: 0.0,
                z: 0.0
            }
            .to_rot()
            .is_none()
        );
    }
}
