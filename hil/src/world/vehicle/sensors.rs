//! GPS, barometer and attitude sensing, and the autopilot's resulting state *estimate*.
//!
//! The estimate differs from the truth the way a real GPS/IMU EKF does: a slowly varying GPS
//! bias (Gauss–Markov random walk, ~0.5 m horizontal / ~1 m vertical over minutes, as in the
//! paper's Fig. 5), filtered white noise, a glitch the filter follows within seconds, dead
//! reckoning drift while GPS is lost, and small attitude biases. Every draw comes from this
//! vehicle's own streams, one per sensor.

use nalgebra::Vector3;

use super::dynamics::{BodyState, wrap_pi};
use crate::scenario::GpsConfig;
use crate::world::rng::{StreamRng, gauss_markov_step, normal};

/// One GPS receiver output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsSample {
    pub stamp_ns: i64,
    /// Measured antenna position (world ENU): truth + bias + glitch + noise.
    pub position_enu_m: Vector3<f64>,
    pub velocity_enu_mps: Vector3<f64>,
    pub fix_3d: bool,
    pub satellites: u8,
    pub h_acc_m: f64,
    pub v_acc_m: f64,
}

/// The autopilot's belief about its own state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    pub position_enu_m: Vector3<f64>,
    pub velocity_enu_mps: Vector3<f64>,
    pub roll_rad: f64,
    pub pitch_rad: f64,
    pub yaw_rad: f64,
    pub yaw_rate_radps: f64,
}

#[derive(Debug, Clone)]
pub struct Sensors {
    cfg: GpsConfig,
    gps_period_ns: i64,
    next_gps_ns: i64,
    boot_ns: i64,
    gps_bias_m: Vector3<f64>,
    ekf_noise_m: Vector3<f64>,
    vel_noise_mps: Vector3<f64>,
    glitch_tracked_m: Vector3<f64>,
    dead_reckoning_m: Vector3<f64>,
    dead_reckoning_vel_mps: Vector3<f64>,
    attitude_bias_rad: [f64; 3],
    attitude_noise_rad: [f64; 3],
    latest_gps: Option<GpsSample>,
    gps_rng: StreamRng,
    ekf_rng: StreamRng,
    attitude_rng: StreamRng,
}

const EKF_NOISE_TAU_S: f64 = 1.0;
const GLITCH_FOLLOW_TAU_S: f64 = 2.0;
const ATT_BIAS_SIGMA_RAD: f64 = 0.005;
const YAW_BIAS_SIGMA_RAD: f64 = 0.015;
const ATT_NOISE_SIGMA_RAD: f64 = 0.002;
const BARO_NOISE_M: f64 = 0.05;

impl Sensors {
    pub fn new(
        cfg: GpsConfig,
        boot_ns: i64,
        mut gps_rng: StreamRng,
        ekf_rng: StreamRng,
        mut attitude_rng: StreamRng,
    ) -> Self {
        // Start from the stationary distribution: the very first fix is already biased.
        let gps_bias_m = Vector3::new(
            cfg.bias_h_sigma_m * normal(&mut gps_rng),
            cfg.bias_h_sigma_m * normal(&mut gps_rng),
            cfg.bias_v_sigma_m * normal(&mut gps_rng),
        );
        let attitude_bias_rad = [
            ATT_BIAS_SIGMA_RAD * normal(&mut attitude_rng),
            ATT_BIAS_SIGMA_RAD * normal(&mut attitude_rng),
            YAW_BIAS_SIGMA_RAD * normal(&mut attitude_rng),
        ];
        let gps_period_ns = (1e9 / cfg.rate_hz).round() as i64;
        // Receivers are not aligned with each other: a random phase.
        let phase_ns = (crate::world::rng::uniform(&mut gps_rng) * gps_period_ns as f64) as i64;
        Sensors {
            cfg,
            gps_period_ns,
            next_gps_ns: boot_ns + phase_ns,
            boot_ns,
            gps_bias_m,
            ekf_noise_m: Vector3::zeros(),
            vel_noise_mps: Vector3::zeros(),
            glitch_tracked_m: Vector3::zeros(),
            dead_reckoning_m: Vector3::zeros(),
            dead_reckoning_vel_mps: Vector3::zeros(),
            attitude_bias_rad,
            attitude_noise_rad: [0.0; 3],
            latest_gps: None,
            gps_rng,
            ekf_rng,
            attitude_rng,
        }
    }

    /// Whether the receiver has (or had at boot) acquired its first fix by `now_ns`.
    pub fn fix_acquired(&self, now_ns: i64) -> bool {
        (now_ns - self.boot_ns) as f64 * 1e-9 >= self.cfg.fix_after_s
    }

    /// The receiver currently has a 3D fix.
    pub fn has_3d_fix(&self) -> bool {
        self.latest_gps.is_some_and(|g| g.fix_3d)
    }

    pub fn latest_gps(&self) -> Option<GpsSample> {
        self.latest_gps
    }

    /// Advance the sensor processes by `dt_s`; returns a GPS sample when the receiver outputs one.
    pub fn step(
        &mut self,
        now_ns: i64,
        dt_s: f64,
        truth: &BodyState,
        gps_lost: bool,
        glitch_enu_m: &Vector3<f64>,
    ) -> Option<GpsSample> {
        let c = self.cfg;
        let acquired = self.fix_acquired(now_ns);
        let have_gps = acquired && !gps_lost;
        let r = &mut self.gps_rng;
        self.gps_bias_m.x = gauss_markov_step(self.gps_bias_m.x, c.bias_h_sigma_m, c.bias_tau_s, dt_s, r);
        self.gps_bias_m.y = gauss_markov_step(self.gps_bias_m.y, c.bias_h_sigma_m, c.bias_tau_s, dt_s, r);
        self.gps_bias_m.z = gauss_markov_step(self.gps_bias_m.z, c.bias_v_sigma_m, c.bias_tau_s, dt_s, r);
        let e = &mut self.ekf_rng;
        for k in 0..3 {
            let s = if k == 2 { 0.3 * c.noise_v_m } else { 0.3 * c.noise_h_m };
            self.ekf_noise_m[k] = gauss_markov_step(self.ekf_noise_m[k], s, EKF_NOISE_TAU_S, dt_s, e);
            self.vel_noise_mps[k] = gauss_markov_step(self.vel_noise_mps[k], 0.05, 0.5, dt_s, e);
        }
        let a = 1.0 - (-dt_s / GLITCH_FOLLOW_TAU_S).exp();
        if have_gps {
            self.glitch_tracked_m += a * (glitch_enu_m - self.glitch_tracked_m);
            // The filter pulls the dead-reckoned drift back onto GPS.
            self.dead_reckoning_m *= 1.0 - a;
            self.dead_reckoning_vel_mps = Vector3::zeros();
        } else if acquired {
            // Inertial dead reckoning: a velocity random walk integrates into position drift.
            for k in 0..3 {
                self.dead_reckoning_vel_mps[k] += 0.1 * dt_s.sqrt() * normal(e);
            }
            self.dead_reckoning_m += self.dead_reckoning_vel_mps * dt_s;
        }
        let ar = &mut self.attitude_rng;
        for k in 0..3 {
            let s = if k == 2 { YAW_BIAS_SIGMA_RAD } else { ATT_BIAS_SIGMA_RAD };
            self.attitude_bias_rad[k] = gauss_markov_step(self.attitude_bias_rad[k], s, 60.0, dt_s, ar);
            self.attitude_noise_rad[k] = ATT_NOISE_SIGMA_RAD * normal(ar);
        }
        if now_ns < self.next_gps_ns {
            return None;
        }
        self.next_gps_ns += self.gps_period_ns;
        let r = &mut self.gps_rng;
        let noise = Vector3::new(
            c.noise_h_m * normal(r),
            c.noise_h_m * normal(r),
            c.noise_v_m * normal(r),
        );
        let vel_noise = Vector3::new(0.1 * normal(r), 0.1 * normal(r), 0.15 * normal(r));
        let sample = if have_gps {
            GpsSample {
                stamp_ns: now_ns,
                position_enu_m: truth.position_enu_m + self.gps_bias_m + glitch_enu_m + noise,
                velocity_enu_mps: truth.velocity_enu_mps + vel_noise,
                fix_3d: true,
                satellites: c.satellites,
                h_acc_m: (c.noise_h_m + c.bias_h_sigma_m).max(0.1),
                v_acc_m: (c.noise_v_m + c.bias_v_sigma_m).max(0.1),
            }
        } else {
            GpsSample {
                stamp_ns: now_ns,
                position_enu_m: Vector3::zeros(),
                velocity_enu_mps: Vector3::zeros(),
                fix_3d: false,
                satellites: if gps_lost { 0 } else { 3 },
                h_acc_m: 99.0,
                v_acc_m: 99.0,
            }
        };
        self.latest_gps = Some(sample);
        Some(sample)
    }

    /// The estimate given the truth; only meaningful once a fix was acquired.
    pub fn estimate(&self, truth: &BodyState) -> Estimate {
        let baro = BARO_NOISE_M * self.attitude_noise_rad[0] / ATT_NOISE_SIGMA_RAD;
        let offset = self.gps_bias_m
            + self.ekf_noise_m
            + self.glitch_tracked_m
            + self.dead_reckoning_m
            + Vector3::new(0.0, 0.0, baro);
        Estimate {
            position_enu_m: truth.position_enu_m + offset,
            velocity_enu_mps: truth.velocity_enu_mps + self.vel_noise_mps + self.dead_reckoning_vel_mps,
            roll_rad: truth.roll_rad + self.attitude_bias_rad[0] + self.attitude_noise_rad[0],
            pitch_rad: truth.pitch_rad + self.attitude_bias_rad[1] + self.attitude_noise_rad[1],
            yaw_rad: wrap_pi(truth.yaw_rad + self.attitude_bias_rad[2] + self.attitude_noise_rad[2]),
            yaw_rate_radps: truth.yaw_rate_radps,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::rng::stream_rng;

    fn sensors(cfg: GpsConfig) -> Sensors {
        Sensors::new(
            cfg,
            0,
            stream_rng(1, "gps", 0),
            stream_rng(1, "ekf", 0),
            stream_rng(1, "att", 0),
        )
    }

    #[test]
    fn gps_rate_fix_delay_and_loss() {
        let cfg = GpsConfig::default();
        let mut s = sensors(cfg);
        let truth = BodyState::resting(Vector3::new(1.0, 2.0, 0.0), 0.0);
        let dt = 0.0025;
        let mut samples = vec![];
        for i in 1..=4000 {
            let t = (i as f64 * dt * 1e9) as i64;
            let lost = (6.0..7.0).contains(&(i as f64 * dt));
            if let Some(g) = s.step(t, dt, &truth, lost, &Vector3::zeros()) {
                samples.push((i as f64 * dt, g));
            }
        }
        // 10 s at 5 Hz.
        assert!((49..=51).contains(&samples.len()), "{}", samples.len());
        assert!(samples.iter().filter(|(t, _)| *t < 3.0).all(|(_, g)| !g.fix_3d));
        assert!(
            samples
                .iter()
                .filter(|(t, _)| (6.0..7.0).contains(t))
                .all(|(_, g)| !g.fix_3d && g.satellites == 0)
        );
        let good: Vec<_> = samples
            .iter()
            .filter(|(t, _)| *t > 3.0 && !(6.0..7.0).contains(t))
            .collect();
        assert!(
            good.iter()
                .all(|(_, g)| g.fix_3d && (g.position_enu_m - truth.position_enu_m).norm() < 6.0)
        );
    }

    #[test]
    fn bias_drifts_slowly_with_the_configured_size() {
        let cfg = GpsConfig {
            noise_h_m: 0.0,
            noise_v_m: 0.0,
            ..GpsConfig::default()
        };
        let truth = BodyState::resting(Vector3::zeros(), 0.0);
        // Over many independent vehicles, the horizontal bias spread matches the configuration.
        let mut sum2 = 0.0;
        let n = 400;
        for k in 0..n {
            let mut s = Sensors::new(
                cfg,
                0,
                stream_rng(k, "gps", 0),
                stream_rng(k, "ekf", 0),
                stream_rng(k, "att", 0),
            );
            s.step(4_000_000_000, 0.01, &truth, false, &Vector3::zeros());
            let e = s.estimate(&truth).position_enu_m;
            sum2 += e.x * e.x;
            // Within one second the bias barely changes.
            let before = s.gps_bias_m;
            for i in 0..100 {
                s.step(4_000_000_000 + i * 10_000_000, 0.01, &truth, false, &Vector3::zeros());
            }
            assert!((s.gps_bias_m - before).xy().norm() < 0.4);
        }
        let sd = (sum2 / n as f64).sqrt();
        assert!((0.4..0.65).contains(&sd), "horizontal bias sd {sd}");
    }

    #[test]
    fn the_estimate_follows_a_glitch_within_seconds() {
        let cfg = GpsConfig {
            fix_after_s: 0.0,
            ..GpsConfig::default()
        };
        let mut s = sensors(cfg);
        let truth = BodyState::resting(Vector3::zeros(), 0.0);
        let jump = Vector3::new(5.0, 0.0, 0.0);
        let before = s.estimate(&truth).position_enu_m.x;
        for i in 0..1000 {
            s.step(i * 10_000_000, 0.01, &truth, false, &jump);
        }
        let after = s.estimate(&truth).position_enu_m.x;
        assert!(after - before > 4.0, "{before} → {after}");
    }
}
