//! The fleet as the operator sees it: the newest of each message per MAV with its arrival
//! time, trails, rates, the fused person estimate and its track, and the alert and command
//! logs. `apply` takes one message, `evaluate` derives the ground station's alerts.

use std::collections::{BTreeMap, VecDeque};

use aircap_protocol::{
    CameraCalibration, FormationSettings, Heartbeat, MavId, NodeRole, PersonDetections, PersonEstimate,
    PlannedTrajectory, Severity, Thumbnail, Timestamp, TrackStatus, VehicleState,
};

use super::Incoming;
use super::alerts::AlertLog;
use super::commands::CommandTracker;
use super::rates::RateMeter;
use super::staleness::{Freshness, StaleLimits};

const TRAIL_MIN_STEP_M: f64 = 0.5;
const TRAIL_MAX_POINTS: usize = 400;
const RATE_WINDOW_S: f64 = 3.0;
/// Battery fractions below which the ground station warns / raises a critical alert.
pub const BATTERY_WARN_FRAC: f64 = 0.25;
pub const BATTERY_CRITICAL_FRAC: f64 = 0.15;

/// A value and when the ground station received it (its own clock).
#[derive(Debug, Clone, PartialEq)]
pub struct Stamped<T> {
    pub value: T,
    pub received: Timestamp,
}

/// The flight area as the companions' safety layer enforces it (fleet frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Geofence {
    Box {
        east_min_m: f64,
        east_max_m: f64,
        north_min_m: f64,
        north_max_m: f64,
    },
    /// Vertical cylinder about the fleet origin.
    Cylinder { radius_m: f64 },
}

impl Geofence {
    pub fn contains(&self, east_m: f64, north_m: f64) -> bool {
        match *self {
            Geofence::Box {
                east_min_m,
                east_max_m,
                north_min_m,
                north_max_m,
            } => (east_min_m..=east_max_m).contains(&east_m) && (north_min_m..=north_max_m).contains(&north_m),
            Geofence::Cylinder { radius_m } => east_m.hypot(north_m) <= radius_m,
        }
    }
}

fn push_trail(trail: &mut VecDeque<[f64; 3]>, p: [f64; 3], max: usize) {
    let far = trail.back().is_none_or(|q| {
        let d = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() >= TRAIL_MIN_STEP_M
    });
    if far {
        trail.push_back(p);
        while trail.len() > max {
            trail.pop_front();
        }
    }
}

/// Everything known about one MAV.
#[derive(Debug, Clone)]
pub struct MavTrack {
    pub mav: MavId,
    pub state: Option<Stamped<VehicleState>>,
    pub heartbeat: Option<Stamped<Heartbeat>>,
    pub estimate: Option<Stamped<PersonEstimate>>,
    pub plan: Option<Stamped<PlannedTrajectory>>,
    pub detections: Option<Stamped<PersonDetections>>,
    pub calibration: Option<CameraCalibration>,
    pub thumbnail: Option<Stamped<Thumbnail>>,
    /// Past positions (ENU), spaced at least half a metre.
    pub trail: VecDeque<[f64; 3]>,
    detection_rate: RateMeter,
    estimate_rate: RateMeter,
}

impl MavTrack {
    fn new(mav: MavId) -> Self {
        MavTrack {
            mav,
            state: None,
            heartbeat: None,
            estimate: None,
            plan: None,
            detections: None,
            calibration: None,
            thumbnail: None,
            trail: VecDeque::new(),
            detection_rate: RateMeter::new(RATE_WINDOW_S),
            estimate_rate: RateMeter::new(RATE_WINDOW_S),
        }
    }

    pub fn state_freshness(&self, now: Timestamp, l: &StaleLimits) -> Freshness {
        Freshness::of(self.state.as_ref().map(|s| s.received), now, l.state_stale_s)
    }

    pub fn heartbeat_freshness(&self, now: Timestamp, l: &StaleLimits) -> Freshness {
        Freshness::of(self.heartbeat.as_ref().map(|s| s.received), now, l.heartbeat_stale_s)
    }

    /// Age of the newest state or heartbeat, whichever is younger.
    pub fn link_freshness(&self, now: Timestamp, l: &StaleLimits) -> Freshness {
        let newest = [
            self.state.as_ref().map(|s| s.received),
            self.heartbeat.as_ref().map(|s| s.received),
        ]
        .into_iter()
        .flatten()
        .max();
        Freshness::of(newest, now, l.link_lost_s)
    }

    pub fn detection_rate_hz(&self, now: Timestamp) -> f64 {
        self.detection_rate.rate_hz(now)
    }

    pub fn estimate_rate_hz(&self, now: Timestamp) -> f64 {
        self.estimate_rate.rate_hz(now)
    }

    /// Whether this MAV announced itself as a companion (a heartbeat) or sent a state.
    pub fn is_companion(&self) -> bool {
        self.state.is_some()
            || self
                .heartbeat
                .as_ref()
                .is_some_and(|h| h.value.role == NodeRole::Companion)
    }
}

#[derive(Debug, Clone)]
pub struct FleetModel {
    pub limits: StaleLimits,
    pub mavs: BTreeMap<MavId, MavTrack>,
    /// The fused person estimate shown on the map (see [`FleetModel::person`]).
    pub person_track: VecDeque<[f64; 3]>,
    pub geofence: Option<Geofence>,
    /// The formation the operator last set (the companions' default until then).
    pub formation: FormationSettings,
    pub ground_station_enu_m: Option<[f64; 3]>,
    pub alerts: AlertLog,
    pub commands: CommandTracker,
    person_was_tracked: bool,
}

impl Default for FleetModel {
    fn default() -> Self {
        FleetModel::new(StaleLimits::default())
    }
}

impl FleetModel {
    pub fn new(limits: StaleLimits) -> Self {
        FleetModel {
            limits,
            mavs: BTreeMap::new(),
            person_track: VecDeque::new(),
            geofence: None,
            formation: FormationSettings::default(),
            ground_station_enu_m: None,
            alerts: AlertLog::default(),
            commands: CommandTracker::default(),
            person_was_tracked: false,
        }
    }

    fn track(&mut self, mav: MavId) -> &mut MavTrack {
        self.mavs.entry(mav).or_insert_with(|| MavTrack::new(mav))
    }

    /// Take one message received at `now`.
    pub fn apply(&mut self, msg: Incoming, now: Timestamp) {
        match msg {
            Incoming::State(s) => {
                let t = self.track(s.mav);
                push_trail(&mut t.trail, s.position_enu_m, TRAIL_MAX_POINTS);
                t.state = Some(Stamped {
                    value: s,
                    received: now,
                });
            }
            Incoming::Heartbeat(h) => {
                if h.role != NodeRole::Companion {
                    return;
                }
                let Some(mav) = h.mav else { return };
                for a in &h.alerts {
                    self.alerts
                        .raise(now, Some(mav), a.severity, &a.code, &format!("{mav}: {}", a.text));
                }
                self.track(mav).heartbeat = Some(Stamped {
                    value: h,
                    received: now,
                });
            }
            Incoming::Estimate(e) => {
                let t = self.track(e.producer);
                t.estimate_rate.record(now);
                t.estimate = Some(Stamped {
                    value: e,
                    received: now,
                });
                if let Some(p) = self.person(now) {
                    let pos = p.position_enu_m;
                    push_trail(&mut self.person_track, pos, TRAIL_MAX_POINTS);
                }
            }
            Incoming::Plan(p) => {
                let mav = p.mav;
                self.track(mav).plan = Some(Stamped {
                    value: p,
                    received: now,
                });
            }
            Incoming::Detections(d) => {
                let t = self.track(d.mav);
                t.detection_rate.record(now);
                t.detections = Some(Stamped {
                    value: d,
                    received: now,
                });
            }
            Incoming::Calibration(c) => {
                let mav = c.mav;
                self.track(mav).calibration = Some(c);
            }
            Incoming::Thumbnail(th) => {
                let mav = th.mav;
                self.track(mav).thumbnail = Some(Stamped {
                    value: th,
                    received: now,
                });
            }
            Incoming::Ack(a) => {
                self.commands.offer(&a, now);
            }
        }
    }

    /// Companions heard so far (the targets of an "all MAVs" command).
    pub fn companions(&self) -> Vec<MavId> {
        self.mavs.values().filter(|t| t.is_companion()).map(|t| t.mav).collect()
    }

    /// The person estimate to show: the freshest tracking one, else the freshest one, among
    /// estimates that are not stale.
    pub fn person(&self, now: Timestamp) -> Option<&PersonEstimate> {
        let fresh = self
            .mavs
            .values()
            .filter_map(|t| t.estimate.as_ref())
            .filter(|e| Freshness::of(Some(e.received), now, self.limits.perception_stale_s).is_fresh());
        let best = fresh.max_by_key(|e| (e.value.status == TrackStatus::Tracking, e.value.stamp));
        best.map(|e| &e.value)
    }

    /// Derive the ground station's alerts at `now`: link lost, low battery, separation,
    /// fence, person lost. Call once per frame; conditions that persist refresh their entry.
    pub fn evaluate(&mut self, now: Timestamp) {
        let l = self.limits;
        let mut raised: Vec<(Option<MavId>, Severity, &'static str, String)> = Vec::new();
        let mut fresh_positions: Vec<(MavId, [f64; 3])> = Vec::new();
        for t in self.mavs.values().filter(|t| t.is_companion()) {
            if let Freshness::Stale { age_s } = t.link_freshness(now, &l) {
                raised.push((
                    Some(t.mav),
                    Severity::Critical,
                    "link.lost",
                    format!("{}: link lost ({age_s:.0} s silent)", t.mav),
                ));
                continue;
            }
            let Some(s) = &t.state else { continue };
            let s = &s.value;
            if let Some(f) = s.battery.remaining_frac {
                if f < BATTERY_CRITICAL_FRAC {
                    raised.push((
                        Some(t.mav),
                        Severity::Critical,
                        "battery.low",
                        format!("{}: battery {:.0} %", t.mav, f * 100.0),
                    ));
                } else if f < BATTERY_WARN_FRAC {
                    raised.push((
                        Some(t.mav),
                        Severity::Warning,
                        "battery.low",
                        format!("{}: battery {:.0} %", t.mav, f * 100.0),
                    ));
                }
            }
            if t.state_freshness(now, &l).is_fresh() {
                fresh_positions.push((t.mav, s.position_enu_m));
                if let Some(g) = &self.geofence
                    && s.autopilot.armed
                    && !g.contains(s.position_enu_m[0], s.position_enu_m[1])
                {
                    raised.push((
                        Some(t.mav),
                        Severity::Critical,
                        "fence.outside",
                        format!("{}: outside the geofence", t.mav),
                    ));
                }
            }
        }
        let min_sep = self.formation.min_separation_m;
        for (i, (a, pa)) in fresh_positions.iter().enumerate() {
            for (b, pb) in &fresh_positions[i + 1..] {
                let d = ((pa[0] - pb[0]).powi(2) + (pa[1] - pb[1]).powi(2) + (pa[2] - pb[2]).powi(2)).sqrt();
                // Two MAVs on the ground next to each other are no hazard: only when one is airborne.
                let airborne = pa[2] > 1.0 || pb[2] > 1.0;
                if d < min_sep && airborne {
                    raised.push((
                        None,
                        Severity::Critical,
                        "separation",
                        format!("{a}–{b} separation {d:.1} m < {min_sep:.1} m"),
                    ));
                }
            }
        }
        let tracking = self.person(now).is_some_and(|p| p.status == TrackStatus::Tracking);
        if tracking {
            self.person_was_tracked = true;
        } else if self.person_was_tracked {
            raised.push((
                None,
                Severity::Warning,
                "person.lost",
                "person lost: no MAV is tracking".into(),
            ));
        }
        for (mav, sev, code, text) in raised {
            self.alerts.raise(now, mav, sev, code, &text);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aircap_protocol::fixtures::vehicle_state;
    use aircap_protocol::frames::Quat;
    use aircap_protocol::{Alert, MissionState};

    fn t(s: f64) -> Timestamp {
        Timestamp::from_secs_f64(s)
    }

    fn hb(mav: u16, alerts: Vec<Alert>) -> Heartbeat {
        Heartbeat {
            node: format!("mav{mav}"),
            role: NodeRole::Companion,
            mav: Some(MavId(mav)),
            stamp: Timestamp::ZERO,
            uptime_s: 1.0,
            mission: Some(MissionState::Following),
            recording: true,
            alerts,
            recorder: None,
            health: None,
        }
    }

    fn estimate(mav: u16, status: TrackStatus, p: [f64; 3]) -> PersonEstimate {
        PersonEstimate {
            producer: MavId(mav),
            stamp: Timestamp::ZERO,
            status,
            position_enu_m: p,
            velocity_enu_mps: [0.0; 3],
            covariance: [[0.0; 6]; 6],
            self_offset_enu_m: [0.0; 3],
            last_update: Timestamp::ZERO,
        }
    }

    #[test]
    fn states_build_trails_and_go_stale_then_lost() {
        let mut m = FleetModel::default();
        for i in 0..10 {
            let s = vehicle_state(MavId(1), t(i as f64), [i as f64 * 0.3, 0.0, 8.0], Quat::IDENTITY);
            m.apply(Incoming::State(s), t(i as f64 * 0.1));
        }
        let tr = &m.mavs[&MavId(1)];
        // 0.3 m steps, kept at ≥ 0.5 m spacing: every second one.
        assert_eq!(tr.trail.len(), 5);
        assert!(tr.state_freshness(t(1.0), &m.limits).is_fresh());
        assert!(matches!(tr.state_freshness(t(2.5), &m.limits), Freshness::Stale { .. }));
        assert_eq!(m.companions(), vec![MavId(1)]);
        m.evaluate(t(2.5));
        assert!(m.alerts.is_empty(), "stale but not lost yet");
        m.evaluate(t(7.0));
        assert_eq!(m.alerts.worst(t(7.0)).unwrap().code, "link.lost");
    }

    #[test]
    fn derived_alerts_battery_separation_fence_and_person_lost() {
        let mut m = FleetModel {
            geofence: Some(Geofence::Cylinder { radius_m: 40.0 }),
            ..Default::default()
        };
        let mut a = vehicle_state(MavId(1), t(0.0), [0.0, 0.0, 8.0], Quat::IDENTITY);
        a.battery.remaining_frac = Some(0.2);
        let b = vehicle_state(MavId(2), t(0.0), [1.0, 1.0, 8.0], Quat::IDENTITY);
        let c = vehicle_state(MavId(3), t(0.0), [50.0, 0.0, 8.0], Quat::IDENTITY);
        for s in [a, b, c] {
            m.apply(Incoming::State(s), t(0.0));
        }
        m.apply(
            Incoming::Estimate(estimate(1, TrackStatus::Tracking, [5.0, 5.0, 0.0])),
            t(0.0),
        );
        m.evaluate(t(0.1));
        let codes: Vec<&str> = m.alerts.newest_first().map(|a| a.code.as_str()).collect();
        for want in ["battery.low", "separation", "fence.outside"] {
            assert!(codes.contains(&want), "{want} missing from {codes:?}");
        }
        assert!(!codes.contains(&"person.lost"));
        m.apply(
            Incoming::Estimate(estimate(1, TrackStatus::Coasting, [5.0, 5.0, 0.0])),
            t(0.2),
        );
        m.evaluate(t(0.3));
        assert!(m.alerts.newest_first().any(|a| a.code == "person.lost"));
    }

    #[test]
    fn heartbeat_alerts_are_logged_once_per_window_and_person_prefers_tracking() {
        let mut m = FleetModel::default();
        let alert = Alert {
            severity: Severity::Critical,
            code: "recording.error".into(),
            text: "disk full".into(),
        };
        for i in 0..5 {
            m.apply(Incoming::Heartbeat(hb(2, vec![alert.clone()])), t(i as f64));
        }
        assert_eq!(m.alerts.len(), 1);
        let e = m.alerts.newest_first().next().unwrap();
        assert_eq!(
            (e.mav, e.text.as_str(), e.count),
            (Some(MavId(2)), "mav2: disk full", 5)
        );
        m.apply(
            Incoming::Estimate(estimate(1, TrackStatus::Tracking, [1.0, 0.0, 0.0])),
            t(5.0),
        );
        m.apply(
            Incoming::Estimate(estimate(2, TrackStatus::Coasting, [9.0, 0.0, 0.0])),
            t(5.1),
        );
        assert_eq!(m.person(t(5.2)).unwrap().producer, MavId(1));
        assert!(m.person(t(20.0)).is_none(), "stale estimates are not shown");
    }
}
