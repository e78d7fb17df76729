//! Wind: a mean, Gauss–Markov turbulence per axis, and scheduled gusts (faults). One wind field
//! for the whole (small) flight area.

use nalgebra::Vector3;

use super::rng::{StreamRng, gauss_markov_step};
use crate::scenario::WindConfig;

#[derive(Debug, Clone)]
pub struct Wind {
    cfg: WindConfig,
    turbulence_mps: Vector3<f64>,
    rng: StreamRng,
}

impl Wind {
    pub fn new(cfg: WindConfig, rng: StreamRng) -> Self {
        Wind {
            cfg,
            turbulence_mps: Vector3::zeros(),
            rng,
        }
    }

    pub fn step(&mut self, dt_s: f64) {
        let (s, tau) = (self.cfg.gust_sigma_mps, self.cfg.gust_tau_s);
        for k in 0..3 {
            // Vertical turbulence is weaker near the ground.
            let sk = if k == 2 { 0.3 * s } else { s };
            self.turbulence_mps[k] = gauss_markov_step(self.turbulence_mps[k], sk, tau, dt_s, &mut self.rng);
        }
    }

    /// Air velocity (ENU) excluding scheduled gusts, which the world adds.
    pub fn velocity_enu_mps(&self) -> Vector3<f64> {
        Vector3::from(self.cfg.mean_enu_mps) + self.turbulence_mps
    }
}
