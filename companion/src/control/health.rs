//! The companion's health against budgets (pure): detector rate, data age, dropped frames,
//! control-loop overruns. A missed budget raises one alert when it starts and one when it
//! ends, never one per tick.

use aircap_protocol::{Alert, HealthReport, Severity};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HealthBudgets {
    /// Below this detector rate the person cannot be followed well.
    pub min_detector_hz: f64,
    /// Person data older than this (at the control loop) is a missed budget.
    pub max_data_age_s: f64,
    /// Fraction of captured frames the pipeline may drop (detector skips by policy are not
    /// drops; frames the recorder could not take are).
    pub max_recorder_drop_frac: f64,
    /// Control-loop overruns per window allowed.
    pub max_loop_overruns: u64,
}

impl Default for HealthBudgets {
    fn default() -> Self {
        HealthBudgets {
            min_detector_hz: 4.0,
            max_data_age_s: 1.0,
            max_recorder_drop_frac: 0.01,
            max_loop_overruns: 2,
        }
    }
}

/// One health reading over the last window (the daemon's counters, differenced).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HealthSample {
    /// Detector runs per second; `None` without perception.
    pub detector_hz: Option<f64>,
    /// Age of the newest person measurement at the control loop; `None` when none.
    pub data_age_s: Option<f64>,
    pub frames_captured: u64,
    pub frames_recorded: u64,
    pub frames_recorder_dropped: u64,
    pub frames_detector_skipped: u64,
    pub loop_overruns: u64,
}

impl HealthSample {
    /// The sample as the heartbeat carries it.
    pub fn report(&self, window_s: f64) -> HealthReport {
        HealthReport {
            window_s,
            detector_hz: self.detector_hz,
            data_age_s: self.data_age_s,
            frames_captured: self.frames_captured,
            frames_recorded: self.frames_recorded,
            frames_recorder_dropped: self.frames_recorder_dropped,
            frames_detector_skipped: self.frames_detector_skipped,
            loop_overruns: self.loop_overruns,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Budget {
    DetectorRate,
    DataAge,
    RecorderDrops,
    LoopOverruns,
}

impl Budget {
    fn code(self) -> &'static str {
        match self {
            Budget::DetectorRate => "health.detector_rate",
            Budget::DataAge => "health.data_age",
            Budget::RecorderDrops => "health.recorder_drops",
            Budget::LoopOverruns => "health.loop_overruns",
        }
    }
}

#[derive(Debug, Clone, Default)]
pub struct HealthMonitor {
    missed: Vec<Budget>,
}

impl HealthMonitor {
    pub fn new() -> Self {
        Self::default()
    }

    /// Judge one window; alerts on the edges of a missed budget.
    pub fn check(&mut self, b: &HealthBudgets, s: &HealthSample, perceiving: bool) -> Vec<Alert> {
        let mut out = Vec::new();
        let rec_total = s.frames_recorded + s.frames_recorder_dropped;
        let drop_frac = if rec_total > 0 {
            s.frames_recorder_dropped as f64 / rec_total as f64
        } else {
            0.0
        };
        let checks = [
            (
                Budget::DetectorRate,
                perceiving && s.detector_hz.is_some_and(|hz| hz < b.min_detector_hz),
                format!(
                    "detector at {:.1} Hz (budget ≥ {} Hz)",
                    s.detector_hz.unwrap_or(0.0),
                    b.min_detector_hz
                ),
            ),
            (
                Budget::DataAge,
                perceiving && s.data_age_s.is_some_and(|a| a > b.max_data_age_s),
                format!(
                    "person data {:.2} s old (budget {} s): holding instead of following",
                    s.data_age_s.unwrap_or(0.0),
                    b.max_data_age_s
                ),
            ),
            (
                Budget::RecorderDrops,
                drop_frac > b.max_recorder_drop_frac,
                format!(
                    "recorder dropped {} of {rec_total} frames (budget {:.0} %)",
                    s.frames_recorder_dropped,
                    b.max_recorder_drop_frac * 100.0
                ),
            ),
            (
                Budget::LoopOverruns,
                s.loop_overruns > b.max_loop_overruns,
                format!(
                    "control loop overran {} times (budget {})",
                    s.loop_overruns, b.max_loop_overruns
                ),
            ),
        ];
        for (budget, missed, text) in checks {
            let was = self.missed.contains(&budget);
            if missed && !was {
                self.missed.push(budget);
                out.push(Alert {
                    severity: Severity::Warning,
                    code: budget.code().into(),
                    text,
                });
            } else if !missed && was {
                self.missed.retain(|x| *x != budget);
                out.push(Alert {
                    severity: Severity::Info,
                    code: format!("{}_ok", budget.code()),
                    text: "back within budget".into(),
                });
            }
        }
        out
    }

    pub fn any_missed(&self) -> bool {
        !self.missed.is_empty()
    }
}
