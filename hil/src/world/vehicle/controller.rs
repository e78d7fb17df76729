//! Cascaded position → velocity → acceleration controller, like ArduPilot's position
//! controller: a P position loop with a square-root shaper (so big steps approach at the speed
//! limit and settle without overshoot), a PI velocity loop, feed-forward of target velocity and
//! acceleration, and speed limits (horizontal, up, down). Works on the *estimated* state.

use nalgebra::Vector3;

use super::dynamics::GRAVITY_MPS2;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedLimits {
    pub horizontal_mps: f64,
    pub up_mps: f64,
    pub down_mps: f64,
    pub max_tilt_rad: f64,
}

/// What to track this step (world ENU).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Target {
    /// Horizontal position target (x east, y north).
    pub position_xy_m: Option<[f64; 2]>,
    /// Vertical position target (ENU z).
    pub position_z_m: Option<f64>,
    pub velocity_enu_mps: Vector3<f64>,
    pub accel_enu_mps2: Vector3<f64>,
}

const KP_POS_H: f64 = 1.0;
const KP_POS_V: f64 = 1.0;
const KP_VEL_H: f64 = 2.0;
const KI_VEL_H: f64 = 0.5;
const KP_VEL_V: f64 = 4.0;
const KI_VEL_V: f64 = 1.0;
/// Acceleration the square-root shaper assumes for braking.
const SHAPER_ACCEL_MPS2: f64 = 2.5;

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PositionController {
    integral_mps2: Vector3<f64>,
}

/// ArduPilot's sqrt controller: linear near zero, √(2·a·e) far away.
fn sqrt_shaped(error: f64, kp: f64, accel: f64) -> f64 {
    let linear = accel / (kp * kp);
    let e = error.abs();
    let v = if e <= linear {
        kp * e
    } else {
        (2.0 * accel * (e - 0.5 * linear)).sqrt()
    };
    v.copysign(error)
}

impl Target {
    pub fn hold(p: Vector3<f64>) -> Self {
        Target {
            position_xy_m: Some([p.x, p.y]),
            position_z_m: Some(p.z),
            ..Default::default()
        }
    }
}

impl PositionController {
    pub fn reset(&mut self) {
        self.integral_mps2 = Vector3::zeros();
    }

    /// Desired acceleration (ENU, gravity excluded).
    pub fn update(
        &mut self,
        target: &Target,
        est_pos_enu_m: &Vector3<f64>,
        est_vel_enu_mps: &Vector3<f64>,
        limits: &SpeedLimits,
        dt_s: f64,
    ) -> Vector3<f64> {
        let mut vel_cmd = target.velocity_enu_mps;
        if let Some([x, y]) = target.position_xy_m {
            let (ex, ey) = (x - est_pos_enu_m.x, y - est_pos_enu_m.y);
            let n = (ex * ex + ey * ey).sqrt();
            if n > 1e-9 {
                let v = sqrt_shaped(n, KP_POS_H, SHAPER_ACCEL_MPS2);
                vel_cmd.x += ex / n * v;
                vel_cmd.y += ey / n * v;
            }
        }
        if let Some(z) = target.position_z_m {
            vel_cmd.z += sqrt_shaped(z - est_pos_enu_m.z, KP_POS_V, SHAPER_ACCEL_MPS2);
        }
        let h = vel_cmd.xy().norm();
        if h > limits.horizontal_mps {
            let s = limits.horizontal_mps / h;
            vel_cmd.x *= s;
            vel_cmd.y *= s;
        }
        vel_cmd.z = vel_cmd.z.clamp(-limits.down_mps, limits.up_mps);
        let ev = vel_cmd - est_vel_enu_mps;
        let max_h_acc = GRAVITY_MPS2 * limits.max_tilt_rad.tan();
        // Integrate with anti-windup clamps.
        self.integral_mps2.x = (self.integral_mps2.x + KI_VEL_H * ev.x * dt_s).clamp(-0.5 * max_h_acc, 0.5 * max_h_acc);
        self.integral_mps2.y = (self.integral_mps2.y + KI_VEL_H * ev.y * dt_s).clamp(-0.5 * max_h_acc, 0.5 * max_h_acc);
        self.integral_mps2.z = (self.integral_mps2.z + KI_VEL_V * ev.z * dt_s).clamp(-3.0, 3.0);
        let mut acc = Vector3::new(KP_VEL_H * ev.x, KP_VEL_H * ev.y, KP_VEL_V * ev.z)
            + self.integral_mps2
            + target.accel_enu_mps2;
        let ah = acc.xy().norm();
        if ah > max_h_acc {
            let s = max_h_acc / ah;
            acc.x *= s;
            acc.y *= s;
        }
        acc
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sqrt_shaper_is_continuous_and_odd() {
        let l = SHAPER_ACCEL_MPS2 / (KP_POS_H * KP_POS_H);
        let a = sqrt_shaped(l - 1e-9, KP_POS_H, SHAPER_ACCEL_MPS2);
        let b = sqrt_shaped(l + 1e-9, KP_POS_H, SHAPER_ACCEL_MPS2);
        assert!((a - b).abs() < 1e-6);
        assert_eq!(sqrt_shaped(-3.0, 1.0, 2.5), -sqrt_shaped(3.0, 1.0, 2.5));
    }

    #[test]
    fn far_targets_saturate_at_the_speed_limit() {
        let mut c = PositionController::default();
        let lim = SpeedLimits {
            horizontal_mps: 5.0,
            up_mps: 2.5,
            down_mps: 1.5,
            max_tilt_rad: 0.5,
        };
        let t = Target {
            position_xy_m: Some([100.0, 0.0]),
            position_z_m: Some(10.0),
            ..Default::default()
        };
        // Already at the speed limit towards the target: no horizontal acceleration demand.
        let a = c.update(
            &t,
            &Vector3::new(0.0, 0.0, 10.0),
            &Vector3::new(5.0, 0.0, 0.0),
            &lim,
            0.01,
        );
        assert!(a.x.abs() < 0.01, "{a:?}");
    }
}
