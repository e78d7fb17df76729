//! `[clock]` of the companion config.

use serde::Deserialize;

/// Where the companion's time comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClockSource {
    /// The system clock (real flights).
    #[default]
    Wall,
    /// The hil's simulation clock (`aircap/<fleet>/hil/sim_clock` on this config's Zenoh
    /// session): requires `aircap-hil --clock sim`.
    Sim,
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClockConfig {
    #[serde(default)]
    pub source: ClockSource,
    /// Sim clock only: wall seconds without a sim clock message before the companion warns
    /// (alert `clock.sim_stalled`); everything on the sim clock waits meanwhile.
    #[serde(default = "default_stall_alert_s")]
    pub stall_alert_s: f64,
}

fn default_stall_alert_s() -> f64 {
    5.0
}

impl Default for ClockConfig {
    fn default() -> Self {
        ClockConfig {
            source: ClockSource::Wall,
            stall_alert_s: default_stall_alert_s(),
        }
    }
}
