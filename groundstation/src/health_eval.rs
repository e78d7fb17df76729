//! The companions' health over a capture (pure): what their heartbeats reported — detector
//! rate, data age, frames captured / recorded / dropped / skipped, control-loop overruns, the
//! alerts raised and the mission states flown. The CPU-pressure benchmark
//! (`scripts/cpu_pressure.sh`) prints it next to the tracking error.

use std::collections::{BTreeMap, BTreeSet};

use aircap_protocol::{Heartbeat, MavId, MissionState, NodeRole, Severity, Timestamp};

/// One MAV's health over the evaluated window.
#[derive(Debug, Clone, PartialEq)]
pub struct HealthStats {
    pub mav: MavId,
    pub heartbeats: usize,
    /// Median / 10th percentile of the detector rate over the heartbeats' windows.
    pub detector_hz_median: Option<f64>,
    pub detector_hz_p10: Option<f64>,
    /// Median / 95th percentile of the person data age at the control loop.
    pub data_age_median_s: Option<f64>,
    pub data_age_p95_s: Option<f64>,
    pub frames_captured: u64,
    pub frames_recorded: u64,
    pub frames_recorder_dropped: u64,
    pub frames_detector_skipped: u64,
    pub loop_overruns: u64,
    /// Alert codes seen (Warning or Critical), in order of code.
    pub alerts: BTreeSet<String>,
    /// Heartbeats per mission state.
    pub states: BTreeMap<String, usize>,
}

#[derive(Debug, Default)]
pub struct HealthEvaluator {
    ignore_before: Option<Timestamp>,
    per_mav: BTreeMap<MavId, Acc>,
}

#[derive(Debug, Default)]
struct Acc {
    heartbeats: usize,
    detector_hz: Vec<f64>,
    data_age_s: Vec<f64>,
    totals: [u64; 5],
    alerts: BTreeSet<String>,
    states: BTreeMap<String, usize>,
}

impl HealthEvaluator {
    /// Heartbeats stamped before `ignore_before` (warm-up) are not counted.
    pub fn new(ignore_before: Option<Timestamp>) -> Self {
        HealthEvaluator {
            ignore_before,
            per_mav: BTreeMap::new(),
        }
    }

    /// A heartbeat from any node; only companions' count.
    pub fn add(&mut self, hb: &Heartbeat) {
        let (NodeRole::Companion, Some(mav)) = (hb.role, hb.mav) else {
            return;
        };
        if self.ignore_before.is_some_and(|t| hb.stamp < t) {
            return;
        }
        let acc = self.per_mav.entry(mav).or_default();
        acc.heartbeats += 1;
        if let Some(m) = hb.mission {
            *acc.states.entry(mission_name(m).to_string()).or_default() += 1;
        }
        for a in hb.alerts.iter().filter(|a| a.severity != Severity::Info) {
            acc.alerts.insert(a.code.clone());
        }
        if let Some(h) = &hb.health {
            if let Some(hz) = h.detector_hz.filter(|x| x.is_finite()) {
                acc.detector_hz.push(hz);
            }
            if let Some(age) = h.data_age_s.filter(|x| x.is_finite()) {
                acc.data_age_s.push(age);
            }
            let add = [
                h.frames_captured,
                h.frames_recorded,
                h.frames_recorder_dropped,
                h.frames_detector_skipped,
                h.loop_overruns,
            ];
            for (t, a) in acc.totals.iter_mut().zip(add) {
                *t = t.saturating_add(a);
            }
        }
    }

    pub fn stats(&self) -> Vec<HealthStats> {
        self.per_mav
            .iter()
            .map(|(&mav, a)| HealthStats {
                mav,
                heartbeats: a.heartbeats,
                detector_hz_median: quantile(&a.detector_hz, 0.5),
                detector_hz_p10: quantile(&a.detector_hz, 0.1),
                data_age_median_s: quantile(&a.data_age_s, 0.5),
                data_age_p95_s: quantile(&a.data_age_s, 0.95),
                frames_captured: a.totals[0],
                frames_recorded: a.totals[1],
                frames_recorder_dropped: a.totals[2],
                frames_detector_skipped: a.totals[3],
                loop_overruns: a.totals[4],
                alerts: a.alerts.clone(),
                states: a.states.clone(),
            })
            .collect()
    }
}

fn mission_name(m: MissionState) -> &'static str {
    match m {
        MissionState::Idle => "Idle",
        MissionState::Armed => "Armed",
        MissionState::TakingOff => "TakingOff",
        MissionState::Searching => "Searching",
        MissionState::Following => "Following",
        MissionState::Holding => "Holding",
        MissionState::Landing => "Landing",
        MissionState::Landed => "Landed",
        MissionState::ReturningToLaunch => "ReturningToLaunch",
        MissionState::Failsafe => "Failsafe",
        MissionState::PilotControl => "PilotControl",
    }
}

/// Nearest-rank quantile; `None` for no data.
fn quantile(xs: &[f64], q: f64) -> Option<f64> {
    if xs.is_empty() {
        return None;
    }
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let i = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    Some(v[i])
}

fn opt(x: Option<f64>, unit: &str) -> String {
    x.map(|v| format!("{v:.2}{unit}")).unwrap_or_else(|| "–".into())
}

/// The health table (one line per MAV) and each MAV's alerts and mission states.
pub fn format_health_table(stats: &[HealthStats]) -> String {
    let mut s = format!(
        "{:<6} {:>10} {:>10} {:>9} {:>9} {:>9} {:>9} {:>8} {:>8} {:>9}\n",
        "MAV",
        "det Hz med",
        "det Hz p10",
        "age med",
        "age p95",
        "captured",
        "recorded",
        "rec drop",
        "det skip",
        "overruns"
    );
    for h in stats {
        s += &format!(
            "{:<6} {:>10} {:>10} {:>9} {:>9} {:>9} {:>9} {:>8} {:>8} {:>9}\n",
            h.mav.to_string(),
            opt(h.detector_hz_median, ""),
            opt(h.detector_hz_p10, ""),
            opt(h.data_age_median_s, " s"),
            opt(h.data_age_p95_s, " s"),
            h.frames_captured,
            h.frames_recorded,
            h.frames_recorder_dropped,
            h.frames_detector_skipped,
            h.loop_overruns,
        );
    }
    for h in stats {
        let states: Vec<String> = h.states.iter().map(|(k, n)| format!("{k} {n}")).collect();
        let alerts: Vec<&str> = h.alerts.iter().map(String::as_str).collect();
        s += &format!(
            "{}: states [{}], alerts [{}]\n",
            h.mav,
            states.join(", "),
            alerts.join(", ")
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use aircap_protocol::{Alert, HealthReport};

    fn beat(mav: u16, t_s: f64, hz: f64, age_s: f64, dropped: u64, alert: Option<&str>) -> Heartbeat {
        Heartbeat {
            node: format!("mav{mav}"),
            role: NodeRole::Companion,
            mav: Some(MavId(mav)),
            stamp: Timestamp::from_secs_f64(t_s),
            uptime_s: t_s,
            mission: Some(MissionState::Following),
            recording: true,
            alerts: alert
                .map(|c| Alert {
                    severity: Severity::Warning,
                    code: c.into(),
                    text: String::new(),
                })
                .into_iter()
                .collect(),
            recorder: None,
            health: Some(HealthReport {
                window_s: 0.5,
                detector_hz: Some(hz),
                data_age_s: Some(age_s),
                frames_captured: 15,
                frames_recorded: 15 - dropped,
                frames_recorder_dropped: dropped,
                frames_detector_skipped: 10,
                loop_overruns: 0,
            }),
        }
    }

    #[test]
    fn sums_windows_takes_quantiles_and_skips_the_warm_up() {
        let mut e = HealthEvaluator::new(Some(Timestamp::from_secs_f64(10.0)));
        e.add(&beat(1, 5.0, 0.1, 9.0, 15, Some("health.data_age"))); // warm-up: ignored
        for i in 0..10 {
            let t = 10.0 + i as f64 * 0.5;
            e.add(&beat(1, t, 8.0 + i as f64, 0.2 + 0.1 * i as f64, (i == 9) as u64, None));
        }
        e.add(&beat(2, 12.0, 3.0, 2.0, 0, Some("health.detector_rate")));
        let s = e.stats();
        assert_eq!(s.len(), 2);
        let m1 = &s[0];
        assert_eq!(m1.heartbeats, 10);
        assert_eq!(m1.detector_hz_median, Some(12.0));
        assert_eq!(m1.detector_hz_p10, Some(8.0));
        assert!((m1.data_age_p95_s.unwrap() - 1.1).abs() < 1e-9);
        assert_eq!(m1.frames_captured, 150);
        assert_eq!(m1.frames_recorder_dropped, 1);
        assert_eq!(m1.frames_recorded, 149);
        assert!(m1.alerts.is_empty(), "the warm-up's alert must not count");
        assert_eq!(m1.states.get("Following"), Some(&10));
        assert!(s[1].alerts.contains("health.detector_rate"));
        let table = format_health_table(&s);
        assert!(
            table.contains("mav2: states [Following 1], alerts [health.detector_rate]"),
            "{table}"
        );
    }

    #[test]
    fn ground_stations_and_beats_without_health_are_counted_without_figures() {
        let mut e = HealthEvaluator::new(None);
        let mut gs = beat(1, 1.0, 5.0, 0.1, 0, None);
        gs.role = NodeRole::GroundStation;
        e.add(&gs);
        assert!(e.stats().is_empty());
        let mut old = beat(3, 1.0, 5.0, 0.1, 0, None);
        old.health = None;
        e.add(&old);
        let s = e.stats();
        assert_eq!(s[0].heartbeats, 1);
        assert_eq!(s[0].detector_hz_median, None);
        assert!(format_health_table(&s).contains('–'));
    }
}
