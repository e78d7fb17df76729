//! `evaluation.json`: Step 4's errors per frame over time (the report's numbers are means),
//! for plotting them elsewhere (the GUI's after-the-flight tab). Times are seconds from the
//! session start, as in `fit.json`.

use aircap_protocol::Timestamp;
use serde::{Deserialize, Serialize};

use super::evaluate::TrackErrors;
use super::report::Report;

/// One fit variant's errors per evaluated frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VariantSeries {
    pub name: String,
    pub time_s: Vec<f64>,
    pub mpjpe_m: Vec<f64>,
    pub pa_mpjpe_m: Vec<f64>,
    pub root_error_m: Vec<f64>,
}

/// One person track's root error (Step 1 online, Step 2 forward / smoothed) per point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackSeries {
    pub name: String,
    pub time_s: Vec<f64>,
    pub error_m: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Evaluation {
    pub variants: Vec<VariantSeries>,
    pub tracks: Vec<TrackSeries>,
}

/// The track names `evaluation.json` uses.
pub const STEP1_ONLINE: &str = "step1_online";
pub const STEP2_FORWARD: &str = "step2_forward";
pub const STEP2_SMOOTHED: &str = "step2_smoothed";

/// A track's points in time order (Step 1 holds every MAV's estimates, one MAV after another).
fn track(name: &str, t: &TrackErrors, start: Timestamp) -> TrackSeries {
    let mut points: Vec<(f64, f64)> = t
        .stamps
        .iter()
        .zip(&t.errors_m)
        .map(|(s, e)| (s.seconds_since(start), *e))
        .collect();
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    TrackSeries {
        name: name.to_string(),
        time_s: points.iter().map(|p| p.0).collect(),
        error_m: points.iter().map(|p| p.1).collect(),
    }
}

/// The per-frame errors of a report (empty without a reference).
pub fn evaluation(report: &Report, start: Timestamp) -> Evaluation {
    let variants = report
        .variants
        .iter()
        .filter(|v| !v.errors.is_empty())
        .map(|v| VariantSeries {
            name: v.name.to_string(),
            time_s: v.error_stamps.iter().map(|s| s.seconds_since(start)).collect(),
            mpjpe_m: v.errors.iter().map(|e| e.mpjpe_m).collect(),
            pa_mpjpe_m: v.errors.iter().map(|e| e.pa_mpjpe_m).collect(),
            root_error_m: v.errors.iter().map(|e| e.root_error_m).collect(),
        })
        .collect();
    let tracks = [
        (STEP1_ONLINE, &report.step1),
        (STEP2_FORWARD, &report.step2_forward),
        (STEP2_SMOOTHED, &report.step2_smoothed),
    ]
    .into_iter()
    .filter_map(|(n, t)| t.as_ref().map(|t| track(n, t, start)))
    .collect();
    Evaluation { variants, tracks }
}
