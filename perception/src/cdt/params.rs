//! CDT filter parameters (defaults: the original code's, see docs/perception.md).

use serde::{Deserialize, Serialize};

/// Tuning of [`CdtFilter`](super::CdtFilter). All rates are per second of filter time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CdtParams {
    /// The person's velocity decays to `velocity_decay_fraction` of itself over `velocity_decay_time_s`.
    pub velocity_decay_fraction: f64,
    pub velocity_decay_time_s: f64,
    /// The self-localisation offset relaxes toward `offset_prior_enu_m` with this time constant.
    pub offset_decay_time_s: f64,
    pub offset_prior_enu_m: [f64; 3],
    /// Process noise spectral densities (variance per second): velocity x, y, z.
    pub velocity_noise_m2ps3: [f64; 3],
    /// Offset random walk, per axis (variance per second).
    pub offset_noise_m2ps: f64,
    /// A little position noise keeps the covariance well conditioned over long coasts.
    pub position_noise_m2ps: f64,
    /// Initial covariance diagonals: position, velocity, offset.
    pub initial_position_var_m2: [f64; 3],
    pub initial_velocity_var_m2ps2: [f64; 3],
    pub initial_offset_var_m2: [f64; 3],
    /// Measurements farther than this Mahalanobis distance (σ) from the prediction are discarded.
    pub gate_sigma: f64,
    /// Whether teammates' measurements are gated too (the original gated only its own; a
    /// teammate's false positive is just as harmful, so we gate both by default).
    pub gate_teammates: bool,
    /// The track is dropped after this long without an accepted measurement.
    pub reset_after_s: f64,
    /// A track to which no accepted measurement has *arrived* for this long (output time) is
    /// reported as coasting; the age of the newest data is `PersonEstimate::last_update`.
    pub coasting_after_s: f64,
    /// How many accepted measurement steps are kept for out-of-order replay.
    pub history_len: usize,
}

impl Default for CdtParams {
    fn default() -> Self {
        CdtParams {
            velocity_decay_fraction: 0.1,
            velocity_decay_time_s: 3.0,
            offset_decay_time_s: 30.0,
            offset_prior_enu_m: [0.0; 3],
            velocity_noise_m2ps3: [0.5, 0.5, 0.1],
            offset_noise_m2ps: 0.02,
            position_noise_m2ps: 1e-3,
            initial_position_var_m2: [100.0, 100.0, 10.0],
            initial_velocity_var_m2ps2: [1.0, 1.0, 0.5],
            initial_offset_var_m2: [1.0, 1.0, 3.0],
            gate_sigma: 6.0,
            gate_teammates: true,
            reset_after_s: 10.0,
            coasting_after_s: 1.0,
            history_len: 40,
        }
    }
}

/// A parameter that makes no sense.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid CDT parameter {field}: {reason}")]
pub struct InvalidCdtParams {
    pub field: &'static str,
    pub reason: String,
}

impl CdtParams {
    pub fn validate(&self) -> Result<(), InvalidCdtParams> {
        let bad = |field: &'static str, reason: &str| {
            Err(InvalidCdtParams {
                field,
                reason: reason.into(),
            })
        };
        let pos = |x: f64| x.is_finite() && x > 0.0;
        let nonneg = |x: f64| x.is_finite() && x >= 0.0;
        if !(self.velocity_decay_fraction > 0.0 && self.velocity_decay_fraction <= 1.0) {
            return bad("velocity_decay_fraction", "must be in (0, 1]");
        }
        if !pos(self.velocity_decay_time_s) {
            return bad("velocity_decay_time_s", "must be positive");
        }
        if !pos(self.offset_decay_time_s) {
            return bad("offset_decay_time_s", "must be positive");
        }
        if !self.offset_prior_enu_m.iter().all(|x| x.is_finite()) {
            return bad("offset_prior_enu_m", "must be finite");
        }
        if !self.velocity_noise_m2ps3.iter().all(|&x| nonneg(x)) {
            return bad("velocity_noise_m2ps3", "must be finite and ≥ 0");
        }
        if !nonneg(self.offset_noise_m2ps) || !nonneg(self.position_noise_m2ps) {
            return bad("offset_noise_m2ps/position_noise_m2ps", "must be finite and ≥ 0");
        }
        let all_pos = |a: &[f64; 3]| a.iter().all(|&x| pos(x));
        if !all_pos(&self.initial_position_var_m2)
            || !all_pos(&self.initial_velocity_var_m2ps2)
            || !all_pos(&self.initial_offset_var_m2)
        {
            return bad("initial_*_var", "must be positive");
        }
        if !pos(self.gate_sigma) {
            return bad("gate_sigma", "must be positive");
        }
        if !pos(self.reset_after_s) || !nonneg(self.coasting_after_s) {
            return bad("reset_after_s/coasting_after_s", "must be positive");
        }
        if self.history_len < 2 {
            return bad("history_len", "must be at least 2");
        }
        Ok(())
    }
}
