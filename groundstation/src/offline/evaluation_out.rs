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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::eval::FrameErrors;
    use crate::offline::report::VariantRow;

    fn errors(mpjpe_m: f64, root_error_m: f64) -> FrameErrors {
        FrameErrors {
            root_error_m,
            root_error_vertical_m: 0.0,
            mpjpe_m,
            pa_mpjpe_m: mpjpe_m / 2.0,
            e_jp_m: vec![],
            e_ja_deg: vec![],
            keypoints: 10,
            low_confidence: false,
        }
    }

    fn report(variants: Vec<VariantRow>, step1: TrackErrors) -> Report {
        Report {
            session: "s".into(),
            range: "..".into(),
            detector: String::new(),
            keypoint_families: vec![],
            prior: String::new(),
            ground_height_m: None,
            mavs: vec![],
            reference: None,
            reference_mismatch_m: None,
            step1: Some(step1),
            step2_forward: None,
            step2_smoothed: None,
            step2_less_shift: None,
            fleet_shift_mean_m: None,
            step2_counts: (0, 0, 0),
            variants,
            skipped: vec![],
            cache: (0, 0),
            images_without_pose: 0,
            stages: vec![],
            total_s: 0.0,
            merged_from: 1,
            fitting: String::new(),
        }
    }

    #[test]
    fn per_frame_errors_with_session_times_and_tracks_in_time_order() {
        let start = Timestamp::from_secs_f64(100.0);
        let at = |s: f64| Timestamp::from_secs_f64(100.0 + s);
        let fitted = VariantRow {
            name: "step3 sequence",
            frames: 2,
            root_less_shift_m: None,
            summary: None,
            errors: vec![errors(0.1, 0.4), errors(0.2, 0.3)],
            error_stamps: vec![at(1.0), at(1.5)],
        };
        let unevaluated = VariantRow {
            name: "no reference",
            frames: 2,
            root_less_shift_m: None,
            summary: None,
            errors: vec![],
            error_stamps: vec![],
        };
        // Step 1 as recorded: one MAV's estimates after the other's.
        let step1 = TrackErrors {
            stamps: vec![at(2.0), at(3.0), at(1.0), at(2.5)],
            errors_m: vec![2.0, 3.0, 1.0, 2.5],
            horizontal_m: vec![0.0; 4],
            unevaluated: 0,
        };
        let e = evaluation(&report(vec![fitted, unevaluated], step1), start);
        assert_eq!(e.variants.len(), 1, "a variant without errors has no series");
        let v = &e.variants[0];
        assert_eq!(v.name, "step3 sequence");
        assert!((v.time_s[0] - 1.0).abs() < 1e-9 && (v.time_s[1] - 1.5).abs() < 1e-9);
        assert_eq!(
            (v.mpjpe_m.clone(), v.pa_mpjpe_m.clone(), v.root_error_m.clone()),
            (vec![0.1, 0.2], vec![0.05, 0.1], vec![0.4, 0.3])
        );
        assert_eq!(e.tracks.len(), 1);
        let t = &e.tracks[0];
        assert_eq!(t.name, STEP1_ONLINE);
        assert_eq!(
            t.error_m,
            vec![1.0, 2.0, 2.5, 3.0],
            "sorted by time, each error with its time"
        );
        assert!(t.time_s.windows(2).all(|w| w[0] <= w[1]));
        let back: Evaluation = serde_json::from_str(&serde_json::to_string(&e).unwrap()).unwrap();
        assert_eq!(back, e);
    }
}
