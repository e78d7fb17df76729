//! Rigid-body translational dynamics of a multirotor with a first-order attitude response.
//!
//! The controller asks for an acceleration (world ENU, gravity excluded); the airframe turns it
//! into a thrust vector within its tilt and thrust limits, rotates towards it with a lag, and the
//! resulting specific force plus gravity and linear drag against the air moves the vehicle.
//! Contact with the terrain stops it. Attitude is (roll, pitch, yaw) of FRD relative to NED.

use aircap_protocol::frames::{Rot, enu_from_frd_euler, enu_to_ned, ned_to_enu};
use nalgebra::Vector3;

pub const GRAVITY_MPS2: f64 = 9.80665;
/// Roll/pitch response time constant.
const ATTITUDE_TAU_S: f64 = 0.08;
/// Maximum yaw rate.
pub const MAX_YAW_RATE_RADPS: f64 = 1.5;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AirframeLimits {
    pub max_tilt_rad: f64,
    pub max_thrust_to_weight: f64,
    pub drag_per_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyState {
    pub position_enu_m: Vector3<f64>,
    pub velocity_enu_mps: Vector3<f64>,
    pub roll_rad: f64,
    pub pitch_rad: f64,
    pub yaw_rad: f64,
    pub yaw_rate_radps: f64,
    /// Thrust over weight last applied (for battery drain).
    pub thrust_to_weight: f64,
    /// Resting on the ground.
    pub on_ground: bool,
}

impl BodyState {
    pub fn resting(position_enu_m: Vector3<f64>, yaw_rad: f64) -> Self {
        BodyState {
            position_enu_m,
            velocity_enu_mps: Vector3::zeros(),
            roll_rad: 0.0,
            pitch_rad: 0.0,
            yaw_rad,
            yaw_rate_radps: 0.0,
            thrust_to_weight: 0.0,
            on_ground: true,
        }
    }

    pub fn enu_from_frd(&self) -> Rot {
        enu_from_frd_euler(self.roll_rad, self.pitch_rad, self.yaw_rad)
    }
}

/// What the motors are asked for this step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Actuation {
    /// Motors stopped (disarmed).
    Off,
    /// Desired acceleration (ENU, without gravity) and yaw rate.
    Accel {
        accel_enu_mps2: Vector3<f64>,
        yaw_rate_radps: f64,
    },
}

/// Roll and pitch that point the thrust (−body z) along `thrust_dir_enu` at heading `yaw_rad`.
pub fn attitude_for_thrust(thrust_enu: &Vector3<f64>, yaw_rad: f64) -> (f64, f64) {
    let f = enu_to_ned(thrust_enu);
    // Into the heading frame (rotate by −yaw about NED z).
    let (s, c) = yaw_rad.sin_cos();
    let fx = c * f.x + s * f.y;
    let fy = -s * f.x + c * f.y;
    let t = f.norm().max(1e-9);
    let roll = (fy / t).clamp(-1.0, 1.0).asin();
    let pitch = (-fx).atan2(-f.z);
    (roll, pitch)
}

/// Limit a desired acceleration to what the airframe can produce; returns the thrust vector
/// (specific force, ENU).
pub fn limited_thrust(accel_enu_mps2: &Vector3<f64>, limits: &AirframeLimits) -> Vector3<f64> {
    let mut f = accel_enu_mps2 + Vector3::new(0.0, 0.0, GRAVITY_MPS2);
    // Never ask for downward specific force; keep a minimum for attitude authority.
    f.z = f.z.max(0.1 * GRAVITY_MPS2);
    let h = f.xy().norm();
    let max_h = f.z * limits.max_tilt_rad.tan();
    if h > max_h {
        let s = max_h / h;
        f.x *= s;
        f.y *= s;
    }
    let max_f = limits.max_thrust_to_weight * GRAVITY_MPS2;
    if f.norm() > max_f {
        f *= max_f / f.norm();
    }
    f
}

pub fn step(
    state: &mut BodyState,
    act: Actuation,
    wind_enu_mps: &Vector3<f64>,
    ground_z_m: f64,
    limits: &AirframeLimits,
    dt_s: f64,
) {
    let (thrust_enu, yaw_rate) = match act {
        Actuation::Off => (Vector3::zeros(), 0.0),
        Actuation::Accel {
            accel_enu_mps2,
            yaw_rate_radps,
        } => (
            limited_thrust(&accel_enu_mps2, limits),
            yaw_rate_radps.clamp(-MAX_YAW_RATE_RADPS, MAX_YAW_RATE_RADPS),
        ),
    };
    state.yaw_rate_radps = yaw_rate;
    state.yaw_rad = wrap_pi(state.yaw_rad + yaw_rate * dt_s);
    let magnitude = thrust_enu.norm();
    let (roll_des, pitch_des) = if magnitude > 0.0 {
        attitude_for_thrust(&thrust_enu, state.yaw_rad)
    } else {
        (0.0, 0.0)
    };
    let a = 1.0 - (-dt_s / ATTITUDE_TAU_S).exp();
    if state.on_ground && magnitude < GRAVITY_MPS2 {
        // Sitting on the ground: the frame stays level.
        state.roll_rad = 0.0;
        state.pitch_rad = 0.0;
    } else {
        state.roll_rad += a * (roll_des - state.roll_rad);
        state.pitch_rad += a * (pitch_des - state.pitch_rad);
    }
    // Specific force along the actual body "up" (−z FRD).
    let up_body_enu = state.enu_from_frd() * Vector3::new(0.0, 0.0, -1.0);
    let specific_force = up_body_enu * magnitude;
    let drag = limits.drag_per_s * (wind_enu_mps - state.velocity_enu_mps);
    let accel = specific_force + drag - Vector3::new(0.0, 0.0, GRAVITY_MPS2);
    state.thrust_to_weight = magnitude / GRAVITY_MPS2;
    if state.on_ground && accel.z <= 0.0 {
        // Friction holds it on the ground until the thrust lifts it.
        state.velocity_enu_mps = Vector3::zeros();
        state.position_enu_m.z = ground_z_m;
        return;
    }
    // Semi-implicit Euler.
    state.velocity_enu_mps += accel * dt_s;
    state.position_enu_m += state.velocity_enu_mps * dt_s;
    state.on_ground = false;
    if state.position_enu_m.z <= ground_z_m {
        state.position_enu_m.z = ground_z_m;
        state.velocity_enu_mps = Vector3::zeros();
        state.on_ground = true;
    }
}

pub fn wrap_pi(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let r = (a + std::f64::consts::PI).rem_euclid(t) - std::f64::consts::PI;
    if r.is_finite() { r } else { 0.0 }
}

/// NED velocity of an ENU velocity (naming helper for telemetry).
pub fn velocity_ned(v_enu: &Vector3<f64>) -> Vector3<f64> {
    enu_to_ned(v_enu)
}

/// ENU of an NED vector (naming helper for setpoints).
pub fn ned_vector_to_enu(v_ned: &Vector3<f64>) -> Vector3<f64> {
    ned_to_enu(v_ned)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> AirframeLimits {
        AirframeLimits {
            max_tilt_rad: 30f64.to_radians(),
            max_thrust_to_weight: 2.0,
            drag_per_s: 0.3,
        }
    }

    #[test]
    fn thrust_limits_hold() {
        let f = limited_thrust(&Vector3::new(50.0, 0.0, 0.0), &limits());
        let tilt = f.xy().norm().atan2(f.z);
        assert!((tilt - 30f64.to_radians()).abs() < 1e-9);
        let f = limited_thrust(&Vector3::new(0.0, 0.0, 100.0), &limits());
        assert!((f.norm() - 2.0 * GRAVITY_MPS2).abs() < 1e-9);
    }

    #[test]
    fn attitude_tilts_towards_the_acceleration() {
        // Heading north, accelerate north: nose down (negative pitch).
        let (r, p) = attitude_for_thrust(&Vector3::new(0.0, 2.0, GRAVITY_MPS2), 0.0);
        assert!(p < -0.1 && r.abs() < 1e-9);
        // Heading north, accelerate east: roll right (positive).
        let (r, _) = attitude_for_thrust(&Vector3::new(2.0, 0.0, GRAVITY_MPS2), 0.0);
        assert!(r > 0.1);
    }

    #[test]
    fn hover_thrust_holds_altitude_and_off_falls() {
        let mut s = BodyState::resting(Vector3::new(0.0, 0.0, 10.0), 0.0);
        s.on_ground = false;
        let still = Vector3::zeros();
        for _ in 0..400 {
            step(
                &mut s,
                Actuation::Accel {
                    accel_enu_mps2: Vector3::zeros(),
                    yaw_rate_radps: 0.0,
                },
                &still,
                0.0,
                &limits(),
                0.0025,
            );
        }
        assert!((s.position_enu_m.z - 10.0).abs() < 1e-6);
        for _ in 0..2000 {
            step(&mut s, Actuation::Off, &still, 0.0, &limits(), 0.0025);
        }
        assert!(s.on_ground && s.position_enu_m.z == 0.0);
    }

    #[test]
    fn wrap_is_in_range() {
        for a in [-10.0, -3.2, 0.0, 3.2, 100.0] {
            let w = wrap_pi(a);
            assert!((-std::f64::consts::PI..std::f64::consts::PI).contains(&w));
            assert!(((a - w) / std::f64::consts::TAU - ((a - w) / std::f64::consts::TAU).round()).abs() < 1e-9);
        }
    }
}
