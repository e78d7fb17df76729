//! What the safety layer knows about a teammate, and how far it can trust it now.
//!
//! A teammate's shared state is old when it is used (its rate, the link's latency, losses)
//! and may stop coming at all (its companion or link died while its autopilot keeps flying).
//! So the state is never used raw and never forgotten while the teammate may be airborne: its
//! position is extrapolated with its shared velocity, and the region it may have reached since
//! is a sphere about that point that grows with the age (bounded acceleration, bounded speed).
//! A teammate that is not running this filter on its own setpoints (takeoff, Land/RTL, a
//! failsafe, a pilot, a crashed companion) takes no share of the gap: see `closing.rs`.

use aircap_protocol::{FlightMode, MavId, MissionState, Timestamp, VehicleState};
use nalgebra::Vector3;

use super::limits::Limits;

/// The position error counted per σ of the teammate's reported horizontal position
/// uncertainty. One σ, not more: two receivers of the same kind see the same satellites and
/// atmosphere, so their relative error is smaller than either's absolute σ, and the companion
/// reports a pessimistic 2.5 m when the autopilot gives no accuracy.
pub const SIGMA_K: f64 = 1.0;

/// How long a teammate's autopilot keeps flying its last reference once its companion stops
/// (review s7 N1): ArduPilot Guided holds the last target for `GUID_TIMEOUT` (3 s), PX4
/// Offboard for `COM_OF_LOSS_T` (1 s default) before its loss action. The silent teammate is
/// extrapolated for this long plus its braking time, then kept at that point.
pub const TEAMMATE_KEEPS_REFERENCE_S: f64 = 3.0;
/// The most the sender's stamp may put a state's age at receipt (its sample age and the
/// link's latency), s: more is a clock offset between the companions, not an old state (review
/// s7 N2). Silence is decided on the receipt time, never on the stamp.
pub const MAX_STATE_LATENCY_S: f64 = 0.5;
/// States that must arrive in a row (each within `teammate_stale_s` of the one before) before
/// a teammate that was silent counts as heard again: one state after a gap does not end a hold.
pub const FRESH_STATES_TO_RESUME: u32 = 2;

/// A teammate's heartbeat mission state counts this long after its receipt, s: three periods
/// of the 2 Hz heartbeat, so one lost heartbeat plus jitter does not flip it (review s8 m-c);
/// then it is unknown, i.e. not filtering (review s7 m5: heartbeats that stop while states
/// continue must not leave it "filtered" for good).
pub const MISSION_FRESH_S: f64 = 1.5;
/// Heartbeats that must arrive in a row (each within [`MISSION_FRESH_S`] of the one before)
/// before a teammate's mission counts, at first contact and after it expired: the
/// hysteresis's other half (counting a teammate as filtering is the less cautious side).
pub const HEARTBEATS_TO_TRUST: u32 = 2;

/// A teammate's latest heartbeat mission, when it arrived (s on the receipt clock) and how
/// many arrived in a row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeardMission {
    pub mission: Option<MissionState>,
    pub heard_s: f64,
    pub in_row: u32,
}

impl HeardMission {
    /// A heartbeat carrying `mission` received at `at_s`, after `prev`.
    pub fn heard(prev: Option<&HeardMission>, mission: Option<MissionState>, at_s: f64) -> Self {
        let in_row = match prev {
            Some(p) if at_s - p.heard_s <= MISSION_FRESH_S => p.in_row.saturating_add(1),
            _ => 1,
        };
        HeardMission {
            mission,
            heard_s: at_s,
            in_row,
        }
    }

    /// The mission as it counts at `now_s` (receipt clock): `None` (not filtering) once the
    /// last heartbeat is older than [`MISSION_FRESH_S`] or fewer than [`HEARTBEATS_TO_TRUST`]
    /// arrived in a row. A newer mission (e.g. Landing) counts at once.
    pub fn at(&self, now_s: f64) -> Option<MissionState> {
        let age_s = now_s - self.heard_s;
        self.mission
            .filter(|_| age_s.is_finite() && age_s <= MISSION_FRESH_S && self.in_row >= HEARTBEATS_TO_TRUST)
    }
}

/// A teammate's latest shared state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Teammate {
    /// Who it is (from its state); `None` in tests that need no identity. The operator's
    /// `ForgetTeammate` names it.
    pub mav: Option<MavId>,
    pub position_enu_m: [f64; 3],
    pub velocity_enu_mps: [f64; 3],
    /// 1σ horizontal position uncertainty it reported (larger axis), m; 0 when unknown.
    pub position_sigma_m: f64,
    /// Time of the state (the teammate's autopilot estimate, on the sender's clock).
    pub stamp: Timestamp,
    /// When this companion received the state, s on its *receipt clock*: monotonic (never
    /// the wall clock, which NTP or GPS time may step in flight: review s8 m-a), the clock of
    /// [`crate::safety::SafetyInputs::receipt_now_s`]. The daemon reads it in one place.
    pub received_s: f64,
    /// The state's age at receipt from its stamp, within `0..=MAX_STATE_LATENCY_S`, s.
    pub latency_s: f64,
    /// States received in a row, each within `teammate_stale_s` of the one before (saturating).
    pub fresh_states: u32,
    /// Armed when last heard: it may be flying. Such a teammate is never dropped; while it is
    /// silent (nothing received for longer than `teammate_stale_s`) the filter holds.
    pub airborne: bool,
    /// Its companion streams setpoints through this same filter (guided mode, a mission state
    /// that steers): it keeps its half of every gap. Otherwise this MAV takes the whole gap.
    pub filtered: bool,
}

impl Teammate {
    /// A teammate hovering at `position_enu_m`, airborne and running the filter (as every
    /// companion in formation does).
    pub fn hovering(position_enu_m: [f64; 3], stamp: Timestamp) -> Self {
        Teammate {
            mav: None,
            position_enu_m,
            velocity_enu_mps: [0.0; 3],
            position_sigma_m: 0.0,
            stamp,
            // Tests that run one clock: the receipt clock reads the stamp's seconds.
            received_s: stamp.as_secs_f64(),
            latency_s: 0.0,
            fresh_states: FRESH_STATES_TO_RESUME,
            airborne: true,
            filtered: true,
        }
    }

    /// This state as received at `received_wall` (this companion's wall clock, the one the
    /// sender stamps on: only for the latency) and `received_s` (the receipt clock, monotonic:
    /// for silence), after `prev` (the teammate's previous record, if any): the latency comes
    /// from the stamp, bounded; the count of fresh states restarts after a gap longer than
    /// `stale_s`. A first contact counts as heard.
    ///
    /// A state not newer than the previous one (a re-sent frozen state — the sender's
    /// autopilot link died and it keeps publishing the last sample —, a duplicate or an
    /// out-of-order delivery) leaves the record as it was: it is not news of the vehicle, so
    /// it must not keep the teammate from going silent (review s8 P1).
    pub fn heard_at(self, received_wall: Timestamp, received_s: f64, prev: Option<&Teammate>, stale_s: f64) -> Self {
        if let Some(p) = prev
            && self.stamp.as_nanos() <= p.stamp.as_nanos()
        {
            return *p;
        }
        let lat = received_wall.seconds_since(self.stamp);
        let latency_s = if lat.is_finite() {
            lat.clamp(0.0, MAX_STATE_LATENCY_S)
        } else {
            MAX_STATE_LATENCY_S
        };
        let fresh_states = match prev {
            None => FRESH_STATES_TO_RESUME,
            Some(p) if received_s - p.received_s <= stale_s => p.fresh_states.saturating_add(1),
            Some(_) => 1,
        };
        Teammate {
            received_s,
            latency_s,
            fresh_states,
            ..self
        }
    }

    /// From the teammate's shared state and the mission state of its latest heartbeat
    /// (`None`: none heard, counted as not filtering). Filtering needs both: the autopilot in
    /// the guided mode (a pilot's or a failsafe's mode change shows there at the state's rate)
    /// and a mission that steers (not taking off or landing).
    pub fn from_shared(s: &VehicleState, mission: Option<MissionState>) -> Self {
        let c = &s.position_cov_m2;
        let var = c[0][0].max(c[1][1]);
        let steering = matches!(
            mission,
            Some(MissionState::Following | MissionState::Holding | MissionState::Searching)
        );
        Teammate {
            mav: Some(s.mav),
            position_enu_m: s.position_enu_m,
            velocity_enu_mps: s.velocity_enu_mps,
            position_sigma_m: if var.is_finite() && var > 0.0 { var.sqrt() } else { 0.0 },
            stamp: s.stamp,
            // Until `heard_at` records the receipt: the stamp's seconds (one clock).
            received_s: s.stamp.as_secs_f64(),
            latency_s: 0.0,
            fresh_states: FRESH_STATES_TO_RESUME,
            airborne: s.autopilot.armed,
            filtered: s.autopilot.armed && s.autopilot.mode == FlightMode::Guided && steering,
        }
    }

    /// How the filter sees this teammate at `receipt_now_s` (the receipt clock, s: see
    /// `received_s`); `None` when its position is not finite.
    pub fn view(&self, receipt_now_s: f64, l: &Limits) -> Option<MateView> {
        let p = Vector3::from(self.position_enu_m);
        if !p.iter().all(|x| x.is_finite()) {
            return None;
        }
        let u = Vector3::from(self.velocity_enu_mps);
        let u = if u.iter().all(|x| x.is_finite()) {
            u
        } else {
            Vector3::zeros()
        };
        // Silence on this companion's own monotonic clock (review s7 N2, s8 m-a): time since
        // the last receipt.
        let since_s = receipt_now_s - self.received_s;
        let since_s = if since_s.is_finite() {
            since_s.max(0.0)
        } else {
            f64::INFINITY
        };
        let silent = since_s > l.teammate_stale_s || self.fresh_states < FRESH_STATES_TO_RESUME;
        let latency_s = if self.latency_s.is_finite() {
            self.latency_s.clamp(0.0, MAX_STATE_LATENCY_S)
        } else {
            MAX_STATE_LATENCY_S
        };
        let age_s = latency_s + since_s;
        let sigma = if self.position_sigma_m.is_finite() {
            self.position_sigma_m.max(0.0)
        } else {
            0.0
        };
        if !self.airborne {
            // On the ground, disarmed: it stays where it was.
            return Some(MateView {
                position_enu_m: p,
                velocity_enu_mps: Vector3::zeros(),
                sigma_m: SIGMA_K * sigma,
                unknown_m: 0.0,
                cooperative: false,
                silent: false,
            });
        }
        let age = age_s.min(1e6);
        // Constant velocity since the stamp, for as long as its autopilot keeps flying its last
        // reference and then brakes (review s7 N1): past that, a fixed point with no approach
        // speed, so only the growing sphere bounds the closing and nothing pushes away from a
        // phantom. What it may have done besides: accelerate at up to the fleet's limit, and
        // fly at up to a teammate's own speed limit (its autopilot's RTL/waypoint speed,
        // review s7 m6), never less than ours.
        let a = l.max_acceleration_mps2;
        let extrapolate_s = TEAMMATE_KEEPS_REFERENCE_S + if a > 0.0 { u.norm() / a } else { 0.0 };
        let flown_s = age.min(extrapolate_s);
        let stopped = silent && age >= extrapolate_s;
        let own_v = l.max_horizontal_speed_mps.hypot(l.max_vertical_speed_mps);
        let reach_v = l.teammate_max_speed_mps.max(own_v) + u.norm();
        let unknown_m = (0.5 * a * age * age).min(reach_v * age);
        Some(MateView {
            position_enu_m: p + u * flown_s,
            velocity_enu_mps: if stopped { Vector3::zeros() } else { u },
            sigma_m: SIGMA_K * sigma,
            unknown_m,
            cooperative: self.filtered && !silent,
            silent,
        })
    }
}

/// A teammate as the filter uses it at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MateView {
    /// Extrapolated to now with its shared velocity.
    pub position_enu_m: Vector3<f64>,
    pub velocity_enu_mps: Vector3<f64>,
    /// `SIGMA_K`·σ of its reported position, m: like `unknown_m`, kept clear of but not
    /// fled from.
    pub sigma_m: f64,
    /// How far it may be from the extrapolated point because of the state's age, m.
    pub unknown_m: f64,
    /// It keeps its half of the gap (filtered and not silent).
    pub cooperative: bool,
    /// Airborne and nothing received for longer than `teammate_stale_s` (or not yet
    /// [`FRESH_STATES_TO_RESUME`] states since).
    pub silent: bool,
}

#[cfg(test)]
mod tests {
    use aircap_protocol::fixtures::vehicle_state;
    use aircap_protocol::frames::Quat;

    use super::*;

    #[test]
    fn filtering_needs_armed_guided_and_a_steering_mission() {
        let t0 = Timestamp::from_secs_f64(10.0);
        let mut s = vehicle_state(MavId(2), t0, [1.0, 2.0, 8.0], Quat::IDENTITY);
        s.velocity_enu_mps = [1.0, 0.0, 0.0];
        let t = Teammate::from_shared(&s, Some(MissionState::Following));
        assert!(t.filtered && t.airborne);
        assert_eq!(t.velocity_enu_mps, [1.0, 0.0, 0.0]);
        assert!(
            (t.position_sigma_m - 0.5).abs() < 1e-12,
            "horizontal σ: {}",
            t.position_sigma_m
        );
        for m in [
            None,
            Some(MissionState::TakingOff),
            Some(MissionState::Landing),
            Some(MissionState::PilotControl),
        ] {
            assert!(!Teammate::from_shared(&s, m).filtered, "{m:?}");
        }
        for mode in [FlightMode::Land, FlightMode::Rtl, FlightMode::Loiter, FlightMode::Auto] {
            s.autopilot.mode = mode;
            assert!(
                !Teammate::from_shared(&s, Some(MissionState::Following)).filtered,
                "{mode:?}"
            );
        }
        s.autopilot.mode = FlightMode::Guided;
        s.autopilot.armed = false;
        let t = Teammate::from_shared(&s, Some(MissionState::Following));
        assert!(!t.filtered && !t.airborne);
    }

    #[test]
    fn an_old_state_is_extrapolated_and_grows_never_dropped() {
        let l = Limits::for_unit_tests();
        let t0 = Timestamp::from_secs_f64(10.0);
        let t = Teammate {
            velocity_enu_mps: [2.0, 0.0, 0.0],
            ..Teammate::hovering([0.0, 0.0, 8.0], t0)
        };
        let v = t.view((t0.plus_secs(0.3)).as_secs_f64(), &l).unwrap();
        assert!((v.position_enu_m - Vector3::new(0.6, 0.0, 8.0)).norm() < 1e-9);
        // Bounded acceleration since the stamp: ½·3·0.3².
        assert!((v.unknown_m - 0.135).abs() < 1e-9, "{}", v.unknown_m);
        assert!(v.cooperative && !v.silent);
        // Silent for 10 s: still there, not cooperating, its sphere bounded by the speeds; its
        // point flown on for the autopilot's own timeout and braking time only, then fixed,
        // with no approach speed (review s7 N1).
        let v = t.view((t0.plus_secs(10.0)).as_secs_f64(), &l).unwrap();
        assert!(v.silent && !v.cooperative);
        let flown = 2.0 * (TEAMMATE_KEEPS_REFERENCE_S + 2.0 / 3.0);
        assert!(
            (v.position_enu_m - Vector3::new(flown, 0.0, 8.0)).norm() < 1e-9,
            "{:?}",
            v.position_enu_m
        );
        assert_eq!(v.velocity_enu_mps, Vector3::zeros());
        let reach = l.teammate_max_speed_mps + 2.0;
        assert!((v.unknown_m - reach * 10.0).abs() < 1e-9, "{}", v.unknown_m);
        // Within that time it still flies on at its velocity.
        let v = t.view((t0.plus_secs(2.0)).as_secs_f64(), &l).unwrap();
        assert!(v.silent && v.velocity_enu_mps == Vector3::new(2.0, 0.0, 0.0));
        // Landed: stays put, no growth, no hold.
        let landed = Teammate {
            airborne: false,
            filtered: false,
            ..t
        };
        let v = landed.view((t0.plus_secs(10.0)).as_secs_f64(), &l).unwrap();
        assert!(!v.silent && v.unknown_m == 0.0 && v.position_enu_m == Vector3::new(0.0, 0.0, 8.0));
        // Not finite: not usable.
        let bad = Teammate::hovering([f64::NAN, 0.0, 8.0], t0);
        assert!(bad.view(t0.as_secs_f64(), &l).is_none());
    }

    #[test]
    fn silence_is_on_the_receipt_clock_with_hysteresis() {
        let l = Limits::for_unit_tests();
        let t0 = Timestamp::from_secs_f64(10.0);
        // The sender's clock is 2 s ahead (or behind): received now, so not silent, and the
        // stamp's age is bounded to the latency allowed.
        for offset_s in [2.0, -2.0] {
            let t = Teammate {
                velocity_enu_mps: [1.0, 0.0, 0.0],
                ..Teammate::hovering([0.0, 0.0, 8.0], t0.plus_secs(offset_s))
            }
            .heard_at(t0, t0.as_secs_f64(), None, l.teammate_stale_s);
            let v = t.view((t0.plus_secs(0.1)).as_secs_f64(), &l).unwrap();
            assert!(!v.silent && v.cooperative, "offset {offset_s} s");
            let lat = if offset_s > 0.0 { 0.0 } else { MAX_STATE_LATENCY_S };
            assert!(
                (v.position_enu_m.x - (lat + 0.1)).abs() < 1e-9,
                "offset {offset_s}: {:?}",
                v.position_enu_m
            );
        }
        // Silent after `teammate_stale_s` without a state; one state after the gap does not
        // end it, the second in a row does.
        let first = Teammate::hovering([0.0, 0.0, 8.0], t0).heard_at(t0, t0.as_secs_f64(), None, l.teammate_stale_s);
        assert!(!first.view((t0.plus_secs(0.5)).as_secs_f64(), &l).unwrap().silent);
        assert!(first.view((t0.plus_secs(0.51)).as_secs_f64(), &l).unwrap().silent);
        let t1 = t0.plus_secs(2.0);
        let again =
            Teammate::hovering([0.0, 0.0, 8.0], t1).heard_at(t1, t1.as_secs_f64(), Some(&first), l.teammate_stale_s);
        assert_eq!(again.fresh_states, 1);
        assert!(again.view(t1.as_secs_f64(), &l).unwrap().silent);
        let t2 = t1.plus_secs(0.1);
        let twice =
            Teammate::hovering([0.0, 0.0, 8.0], t2).heard_at(t2, t2.as_secs_f64(), Some(&again), l.teammate_stale_s);
        assert!(!twice.view(t2.as_secs_f64(), &l).unwrap().silent);
    }

    /// Review s8 P1: a companion whose autopilot link died keeps re-publishing its last state.
    /// Those copies (same stamp) are not news: the teammate goes silent as if nothing arrived.
    #[test]
    fn a_re_sent_frozen_state_does_not_keep_a_teammate_heard() {
        let l = Limits::for_unit_tests();
        let t0 = Timestamp::from_secs_f64(10.0);
        let mut mate = Teammate::hovering([0.0, 0.0, 8.0], t0).heard_at(t0, t0.as_secs_f64(), None, l.teammate_stale_s);
        // The same sample re-sent every 100 ms for 3 s.
        for k in 1..=30 {
            let t = t0.plus_secs(0.1 * k as f64);
            mate =
                Teammate::hovering([0.0, 0.0, 8.0], t0).heard_at(t, t.as_secs_f64(), Some(&mate), l.teammate_stale_s);
        }
        assert_eq!(
            mate.received_s,
            t0.as_secs_f64(),
            "copies must not refresh the receipt time"
        );
        assert!(mate.view((t0.plus_secs(3.0)).as_secs_f64(), &l).unwrap().silent);
        // An older state (out of order) does not either; a newer one does.
        let older = Teammate::hovering([0.0, 0.0, 8.0], t0.plus_secs(-1.0)).heard_at(
            t0.plus_secs(3.0),
            (t0.plus_secs(3.0)).as_secs_f64(),
            Some(&mate),
            l.teammate_stale_s,
        );
        assert_eq!(older, mate);
        let t4 = t0.plus_secs(4.0);
        let newer =
            Teammate::hovering([0.0, 0.0, 8.0], t4).heard_at(t4, t4.as_secs_f64(), Some(&mate), l.teammate_stale_s);
        assert_eq!(newer.received_s, t4.as_secs_f64());
    }

    /// Review s8 m-a: a wall-clock step (NTP, GPS time arriving) in flight. States keep
    /// arriving every 100 ms on the monotonic clock; a forward step must not make the
    /// teammate look silent, and after a backward step a teammate whose states stop must
    /// still turn silent after `teammate_stale_s`.
    #[test]
    fn a_wall_clock_step_neither_silences_nor_freshens_a_teammate() {
        let l = Limits::for_unit_tests();
        for step_s in [-5.0, 5.0] {
            // Monotonic seconds m → (wall clock, as the daemon read it).
            let wall = |m: f64| Timestamp::from_secs_f64(1000.0 + m + if m >= 5.0 { step_s } else { 0.0 });
            let mut mate: Option<Teammate> = None;
            let stop_at = if step_s > 0.0 { 10.0 } else { 5.0 };
            let mut false_silence = 0;
            let mut missed_silence = 0;
            for k in 0..100 {
                let m = 0.1 * k as f64;
                if m < stop_at {
                    // The sender's stamp is on its own (unstepped) clock.
                    let stamp = Timestamp::from_secs_f64(1000.0 + m - 0.05);
                    mate = Some(Teammate::hovering([0.0, 0.0, 8.0], stamp).heard_at(
                        wall(m),
                        m,
                        mate.as_ref(),
                        l.teammate_stale_s,
                    ));
                }
                // A control tick 50 ms later.
                let v = mate.unwrap().view(m + 0.05, &l).unwrap();
                let since_last_s = m + 0.05 - (stop_at - 0.1).min(m);
                if m < stop_at && v.silent {
                    false_silence += 1;
                }
                if since_last_s > l.teammate_stale_s + 0.1 && !v.silent {
                    missed_silence += 1;
                }
            }
            assert_eq!(
                (false_silence, missed_silence),
                (0, 0),
                "wall step {step_s} s: ticks falsely silent, ticks silence missed"
            );
        }
    }

    /// Review s8 m-c: heartbeats at 2 Hz with ±0.1 s jitter and one lost now and then: the
    /// teammate's mission (and so `filtered`) must not flap to unknown on one late heartbeat.
    #[test]
    fn one_late_heartbeat_does_not_flap_the_teammate_to_unfiltered() {
        let m = Some(MissionState::Following);
        // Arrival times: every 0.5 s, 0.1 s early, then (a slower path) 0.1 s late; the 10th
        // (at the change) and the 15th lost.
        let arrivals: Vec<f64> = (0..20)
            .filter(|k| *k != 10 && *k != 15)
            .map(|k| 0.5 * k as f64 + if k < 10 { -0.1 } else { 0.1 })
            .collect();
        let mut last: Option<HeardMission> = None;
        let mut flaps = 0;
        let mut next = 0;
        for tick in 0..190 {
            // From the second heartbeat on (the first alone is not trusted).
            let now = 0.05 * tick as f64 + 0.4;
            while next < arrivals.len() && arrivals[next] <= now {
                last = Some(HeardMission::heard(last.as_ref(), m, arrivals[next]));
                next += 1;
            }
            if last.unwrap().at(now).is_none() {
                flaps += 1;
            }
        }
        assert_eq!(flaps, 0, "ticks the teammate counted as not filtering");
    }

    /// Review s7 m6: a silent teammate that flies off on its own autopilot (an RTL at PX4's
    /// `MPC_XY_VEL_MAX` 12 m/s, accelerating at 3 m/s²) stays inside the region it may have
    /// reached: the sphere grows at `teammate_max_speed_mps`, not at this fleet's 5 m/s.
    #[test]
    fn a_teammate_faster_than_the_fleet_stays_inside_its_sphere() {
        let l = Limits::for_unit_tests();
        let t0 = Timestamp::from_secs_f64(10.0);
        let mate = Teammate::hovering([0.0, 0.0, 8.0], t0);
        let mut worst = f64::INFINITY;
        for k in 1..=200 {
            let t = 0.1 * k as f64;
            // 0 → 12 m/s at 3 m/s² (4 s), then 12 m/s.
            let flown_m = if t < 4.0 { 1.5 * t * t } else { 24.0 + 12.0 * (t - 4.0) };
            let v = mate.view(t0.plus_secs(t).as_secs_f64(), &l).unwrap();
            worst = worst.min(v.unknown_m - flown_m);
        }
        assert!(worst >= -1e-9, "the teammate got {:.1} m outside its sphere", -worst);
    }

    #[test]
    fn a_heartbeat_mission_expires_after_three_periods_and_needs_two_to_return() {
        let m = Some(MissionState::Following);
        let t0 = 10.0;
        let first = HeardMission::heard(None, m, t0);
        assert_eq!(first.at(t0), None, "one heartbeat alone is not trusted");
        let second = HeardMission::heard(Some(&first), m, t0 + 0.5);
        assert_eq!(second.at(t0 + 0.5 + MISSION_FRESH_S), m);
        assert_eq!(second.at(t0 + 0.5 + MISSION_FRESH_S + 0.01), None, "expired");
        // After the expiry one heartbeat does not bring it back, the second in a row does.
        let t1 = t0 + 10.0;
        let back = HeardMission::heard(Some(&second), m, t1);
        assert_eq!(back.at(t1), None);
        let back2 = HeardMission::heard(Some(&back), m, t1 + 0.5);
        assert_eq!(back2.at(t1 + 0.5), m);
        // A change of mission counts at once.
        let landing = HeardMission::heard(Some(&back2), Some(MissionState::Landing), t1 + 1.0);
        assert_eq!(landing.at(t1 + 1.0), Some(MissionState::Landing));
        assert_eq!(HeardMission::heard(Some(&back2), None, t1 + 1.0).at(t1 + 1.0), None);
    }
}
