//! The failsafes: an ordered list of small functions, run first on every tick. A function
//! may end the tick (`Break`) when nothing else may happen (e.g. no autopilot link).
//!
//! | # | failsafe | trigger | action | recovery |
//! |---|----------|---------|--------|----------|
//! | 1 | autopilot link | no autopilot HEARTBEAT for `failsafe.autopilot_link_lost_s` while airborne (the last landed state heard is latched for the silence: N2) | `Failsafe`, no setpoints (the autopilot's own failsafe flies), Critical alert | HEARTBEATs back: a takeoff that climbs or is in the autopilot's takeoff mode → TakingOff (N4); LAND/RTL mode → Landing/RTL; GUIDED → Holding here; any other mode → PilotControl (a pilot flies); disarmed → Landed |
//! | 2 | landed | disarmed (after the heartbeat grace) while airborne | pending command Completed, `Landed` | — |
//! | 3 | estimator | the autopilot's EKF/estimator says the horizontal position is invalid, while airborne | `Failsafe`, no setpoints (steering on a bad position is worse than the autopilot's own EKF failsafe), Critical alert | estimator good again: as for 1 |
//! | 4 | battery | battery at or below `battery_land_frac` / `battery_land_v` | under our control: LAND (retried until obeyed), `Landing`, Critical alert; a pilot flying: alert only | landed |
//! | 5 | ground link | no ground-station heartbeat or command for T₁ (`network_hold_s`) / T₂ (`network_land_s`) while we steer; teammates do not count | T₁: hold here; T₂: `network_action` (LAND/RTL, retried until obeyed) | the ground station heard again before T₂: back to normal (stays holding) |
//! | 6 | internal error | a daemon part failed (new error text) while we steer | `Failsafe`, hold here under our control, Critical alert | the error clears: `Holding`; or the operator's Hold/GoTo accepts flying on with it (Follow is refused while it lasts) |
//! | 7 | person lost | no person measurement for `person_lost_s` while following (`steering`) | hold where it was lost and search (yaw sweep) | a fresh estimate: `Following` |
//!
//! Between `mission.max_person_age_s` and `person_lost_s` the estimate is too old to steer
//! by: the MAV holds where it is (planners never steer on stale estimates).

use std::ops::ControlFlow;

use aircap_protocol::{AckResult, AutopilotFamily, FlightMode, MissionState, Severity};

use super::machine::{DISARM_GRACE_S, FailsafeCause, Mission, NetStage, airborne, alert, steering};
use super::types::{AutopilotRequest, MissionOutput, Observation, VehicleSnapshot};
use crate::autopilot::family::autopilot_takeoff_mode;
use crate::config::NetworkLostAction;

type Step = fn(&mut Mission, &Observation, &mut Vec<MissionOutput>) -> ControlFlow<()>;

/// The failsafes in priority order (see the module table).
pub const FAILSAFE_TABLE: &[(&str, Step)] = &[
    ("autopilot_link", autopilot_link),
    ("landed", landed),
    ("estimator", estimator),
    ("battery", battery),
    ("ground_link", ground_link),
    ("internal_error", internal_error),
];

impl Mission {
    pub(super) fn run_failsafes(&mut self, obs: &Observation, out: &mut Vec<MissionOutput>) -> ControlFlow<()> {
        for (_, f) in FAILSAFE_TABLE {
            f(self, obs, out)?;
        }
        ControlFlow::Continue(())
    }

    /// After a failsafe that took our control away: who flies now decides the state.
    /// Entering the link/estimator failsafe during a landing: remember it (`resume`).
    pub(super) fn keep_landing_intent(&mut self) {
        if let (Some(order), MissionState::Landing | MissionState::ReturningToLaunch) = (self.land, self.state) {
            self.landing_intent = Some((self.state, order));
        }
    }

    /// Like `supersede`, but a pending Land/RTL stays pending while its landing is kept, and
    /// a takeoff under way keeps its ack and sub-machine (N4).
    pub(super) fn supersede_unless_landing(&mut self, by: &str, out: &mut Vec<MissionOutput>) {
        let landing = matches!(
            self.pending,
            Some(super::machine::Pending {
                kind: super::machine::PendingKind::Land | super::machine::PendingKind::Rtl,
                ..
            })
        );
        let takeoff = matches!(
            self.pending,
            Some(super::machine::Pending {
                kind: super::machine::PendingKind::Takeoff,
                ..
            })
        ) && self.takeoff_under_way();
        // N4: a takeoff under way (its ack and sub-machine) is judged when the failsafe ends.
        if takeoff {
            return;
        }
        if landing && self.landing_intent.is_some() {
            self.takeoff = None;
        } else {
            self.supersede(by, out);
        }
    }

    /// Entering the link/estimator failsafe: remember what it interrupts (`resume`).
    pub(super) fn enter_failsafe(&mut self, cause: FailsafeCause, why: &str, out: &mut Vec<MissionOutput>) {
        let pre = (self.state != MissionState::Failsafe).then_some(self.state);
        let pre = pre.or(self.pre_failsafe);
        self.go(MissionState::Failsafe, why, out);
        self.cause = Some(cause);
        self.pre_failsafe = pre;
    }

    /// The NAV_TAKEOFF went out: climbing (`TakingOff`), or `Armed` with its answer due or
    /// being verified.
    pub(super) fn takeoff_under_way(&self) -> bool {
        self.state == MissionState::TakingOff
            || self.state == MissionState::Armed && self.takeoff.is_some_and(|t| t.takeoff_sent())
    }

    /// N4: the failsafe interrupted a takeoff. It goes on when the vehicle climbs or is in a
    /// mode of the autopilot's own takeoff (ArduPilot GUIDED, PX4 AUTO.TAKEOFF/LOITER, the
    /// mode it was accepted in): back to `TakingOff` (or `Armed`, still verified, when it has
    /// not climbed yet). Otherwise the takeoff is answered Failed and who flies decides.
    fn resume_takeoff(
        &mut self,
        pre: Option<MissionState>,
        v: Option<VehicleSnapshot>,
        family: AutopilotFamily,
        why: &str,
        out: &mut Vec<MissionOutput>,
    ) -> bool {
        let sent = self.takeoff.is_some_and(|t| t.takeoff_sent());
        let was = match pre {
            Some(MissionState::TakingOff) => true,
            Some(MissionState::Armed) => sent,
            _ => false,
        };
        if !was {
            return false;
        }
        if let Some(v) = v.filter(|v| v.armed && !matches!(v.mode, FlightMode::Land | FlightMode::Rtl)) {
            let climbs = super::machine::climbing(&v, self.takeoff_start_alt_m);
            let autopilot_mode = autopilot_takeoff_mode(family, v.custom_mode);
            // The mode the takeoff was accepted in counts only for that takeoff (`TakingOff`).
            let own_mode =
                autopilot_mode || pre == Some(MissionState::TakingOff) && self.takeoff_mode0 == Some(v.custom_mode);
            // After a blip in `Armed` the takeoff was never seen accepted: a climb is ours only
            // in the autopilot's own takeoff mode; in a pilot's mode (LOITER, POSCTL) it is the
            // pilot's (review s6 M1). From `TakingOff` the climb's mode is checked by the
            // takeoff tick, which hands a pilot's mode over.
            let resumes = match pre {
                Some(MissionState::TakingOff) => climbs || own_mode,
                _ => climbs && autopilot_mode,
            };
            if resumes {
                if pre == Some(MissionState::Armed) {
                    self.takeoff_since = self.last_now;
                    self.takeoff_mode0 = Some(v.custom_mode);
                }
                self.takeoff = None;
                self.go(MissionState::TakingOff, why, out);
                return true;
            }
            if own_mode {
                // Not climbing yet: still the NAV_TAKEOFF step, verified by the state.
                self.go(MissionState::Armed, why, out);
                return true;
            }
            if climbs {
                // A pilot's climb (M1): the takeoff is answered Failed, the pilot keeps it.
                self.supersede("a pilot's climb after the autopilot link loss", out);
                self.hand_over(v.mode, why, out);
                return true;
            }
        }
        self.supersede("the autopilot link loss during the takeoff", out);
        false
    }

    /// The failsafe ended: back to what it interrupted where that still holds (S5, s1, a
    /// takeoff: N4), else who flies now decides the state.
    pub(super) fn resume(
        &mut self,
        v: Option<VehicleSnapshot>,
        family: AutopilotFamily,
        why: &str,
        out: &mut Vec<MissionOutput>,
    ) {
        let pre = self.pre_failsafe.take();
        if self.resume_takeoff(pre, v, family, why, out) {
            return;
        }
        if let Some((state, order)) = self.landing_intent.take() {
            match v {
                Some(v) if v.armed && matches!(v.mode, FlightMode::Land | FlightMode::Rtl) => {
                    // Still landing (or the autopilot changed LAND↔RTL): followed.
                    if v.mode == super::landing::target_mode(order.req) {
                        self.go(state, why, out);
                        self.land = Some(super::landing::LandOrder { obeyed: true, ..order });
                        self.control = super::handover::Control::Off;
                    } else {
                        self.follow_land(v.mode, why, out);
                    }
                }
                // Obeyed before the blip, another mode now: a pilot took over meanwhile, not
                // to be fought with another LAND (S5); GUIDED after our own LAND is ours (s2).
                Some(v) if v.armed && order.obeyed && !(v.mode == FlightMode::Guided && order.ours) => {
                    self.hand_over(v.mode, "a pilot took over from the landing during the failsafe", out);
                }
                Some(v) if v.armed => {
                    // The landing goes on: re-sent at once.
                    self.hold_here(Some(&v));
                    self.go(state, why, out);
                    self.land = Some(super::landing::LandOrder {
                        awaiting: false,
                        next_at: self.last_now,
                        obeyed: false,
                        ..order
                    });
                    self.control = super::handover::Control::Off;
                }
                _ => {
                    self.finish_pending(AckResult::Completed, out);
                    self.go(MissionState::Landed, why, out);
                }
            }
            return;
        }
        match (pre, v) {
            (_, Some(v)) if v.armed && matches!(v.mode, FlightMode::Land | FlightMode::Rtl) => {
                self.follow_land(v.mode, why, out)
            }
            // On the ground when it began (armed, landed state unknown): back there, never
            // to Holding (from which Follow would fly off, s1).
            (Some(MissionState::Idle | MissionState::Armed), Some(v)) if v.armed => {
                self.go(MissionState::Idle, why, out)
            }
            (Some(MissionState::Landed), Some(v)) if v.armed => self.go(MissionState::Landed, why, out),
            // Handed over before: stays handed over, also in GUIDED (another GCS), until the
            // operator re-engages (S5).
            (Some(MissionState::PilotControl), Some(v)) if v.armed => {
                self.control = super::handover::Control::Off;
                self.go(MissionState::PilotControl, why, out);
            }
            (_, Some(v)) if v.armed && v.mode == FlightMode::Guided => {
                self.hold_here(Some(&v));
                self.go(MissionState::Holding, why, out);
                self.control = super::handover::Control::Held;
            }
            (_, Some(v)) if v.armed => self.hand_over(v.mode, why, out),
            (Some(MissionState::Idle | MissionState::Armed), _) => self.go(MissionState::Idle, why, out),
            _ => self.go(MissionState::Landed, why, out),
        }
    }
}

fn autopilot_link(m: &mut Mission, obs: &Observation, out: &mut Vec<MissionOutput>) -> ControlFlow<()> {
    let limit = m.settings.failsafe.autopilot_link_lost_s;
    let lost = obs.autopilot_silence_s.map_or(!obs.autopilot_link_ok, |s| s >= limit);
    if lost {
        if m.cause != Some(FailsafeCause::AutopilotLink) && m.may_be_flying(obs.vehicle.as_ref()) {
            m.keep_landing_intent();
            m.supersede_unless_landing("autopilot link lost", out);
            out.push(alert(
                Severity::Critical,
                "failsafe.autopilot_link",
                format!("autopilot silent for ≥ {limit} s"),
            ));
            m.enter_failsafe(FailsafeCause::AutopilotLink, "autopilot link lost", out);
        }
        return ControlFlow::Break(());
    }
    if !obs.autopilot_link_ok {
        // Silent but not yet for the failsafe time: nothing can be commanded this tick.
        return ControlFlow::Break(());
    }
    if m.cause == Some(FailsafeCause::AutopilotLink) {
        out.push(alert(
            Severity::Warning,
            "failsafe.autopilot_link_restored",
            "autopilot link back",
        ));
        m.resume(obs.vehicle, obs.autopilot_family, "autopilot link back", out);
    }
    ControlFlow::Continue(())
}

fn landed(m: &mut Mission, obs: &Observation, out: &mut Vec<MissionOutput>) -> ControlFlow<()> {
    let Some(v) = obs.vehicle else {
        return ControlFlow::Break(());
    };
    if airborne(m.state)
        && m.state != MissionState::TakingOff
        && !v.armed
        && obs.now.seconds_since(m.takeoff_since) > DISARM_GRACE_S
    {
        m.finish_pending(AckResult::Completed, out);
        m.go(MissionState::Landed, "disarmed", out);
        m.net_stage = NetStage::Ok;
        m.battery_failsafe = false;
        m.control = super::handover::Control::Off;
        return ControlFlow::Break(());
    }
    ControlFlow::Continue(())
}

fn estimator(m: &mut Mission, obs: &Observation, out: &mut Vec<MissionOutput>) -> ControlFlow<()> {
    let bad = obs.estimator_ok == Some(false);
    if bad && m.cause != Some(FailsafeCause::Estimator) && (steering(m.state) || m.state == MissionState::Failsafe) {
        m.keep_landing_intent();
        m.supersede_unless_landing("estimator failure", out);
        out.push(alert(
            Severity::Critical,
            "failsafe.estimator",
            "the autopilot's estimator does not trust the position: not steering",
        ));
        m.enter_failsafe(FailsafeCause::Estimator, "estimator", out);
    } else if !bad && m.cause == Some(FailsafeCause::Estimator) {
        out.push(alert(
            Severity::Warning,
            "failsafe.estimator_restored",
            "estimator good again",
        ));
        m.resume(obs.vehicle, obs.autopilot_family, "estimator good again", out);
    }
    ControlFlow::Continue(())
}

fn battery(m: &mut Mission, obs: &Observation, out: &mut Vec<MissionOutput>) -> ControlFlow<()> {
    let f = m.settings.failsafe;
    let Some(v) = obs.vehicle else {
        return ControlFlow::Continue(());
    };
    let low = v.battery_frac.is_some_and(|b| b <= f.battery_land_frac)
        || (f.battery_land_v > 0.0 && v.battery_v > 0.0 && v.battery_v <= f.battery_land_v);
    if !low || m.battery_failsafe || !m.may_be_flying(Some(&v)) {
        return ControlFlow::Continue(());
    }
    m.battery_failsafe = true;
    if m.state == MissionState::PilotControl {
        out.push(alert(
            Severity::Critical,
            "failsafe.battery",
            "battery low: a pilot has control, land now",
        ));
        return ControlFlow::Continue(());
    }
    // A landing under way (ordered, or the autopilot's followed: S3) goes on; from now on
    // Hold cannot stop it. A return the autopilot or a pilot chose (its own battery RTL,
    // SmartRTL, a pilot's RTL) is followed too, not replaced by a LAND wherever the vehicle
    // is (review N1): ArduCopter's latched battery failsafe would not bring that RTL back.
    // Only an RTL we ordered becomes a LAND. A landing the pilot left is PilotControl, above.
    let landing = m.state == MissionState::Landing && m.land.is_some();
    let their_return = m.state == MissionState::ReturningToLaunch && m.land.is_some_and(|l| !l.ours);
    if landing || their_return {
        out.push(alert(
            Severity::Critical,
            "failsafe.battery",
            if landing {
                "battery low: already landing"
            } else {
                "battery low: the autopilot is returning (followed, not replaced by a LAND)"
            },
        ));
        return ControlFlow::Continue(());
    }
    m.supersede("low battery", out);
    out.push(alert(Severity::Critical, "failsafe.battery", "battery low: landing"));
    m.hold_here(Some(&v));
    m.go(MissionState::Landing, "low battery", out);
    m.order_land(AutopilotRequest::Land, obs.now, out);
    ControlFlow::Continue(())
}

fn ground_link(m: &mut Mission, obs: &Observation, out: &mut Vec<MissionOutput>) -> ControlFlow<()> {
    let f = m.settings.failsafe;
    let (Some(silence), Some(v)) = (obs.ground_silence_s, obs.vehicle) else {
        return ControlFlow::Continue(());
    };
    let steers = steering(m.state);
    let first = f
        .network_hold_s
        .unwrap_or(f64::INFINITY)
        .min(f.network_land_s.unwrap_or(f64::INFINITY));
    if silence < first {
        if m.net_stage != NetStage::Ok {
            out.push(alert(
                Severity::Info,
                "failsafe.network_restored",
                "ground station back",
            ));
        }
        m.net_stage = NetStage::Ok;
    } else if f.network_land_s.is_some_and(|t2| silence >= t2)
        && m.net_stage != NetStage::Landing
        && (steers
            || m.state == MissionState::Failsafe && m.cause == Some(FailsafeCause::Internal)
            // Armed and not known landed while we do not steer (an unconfirmed takeoff,
            // the climb, a state we got wrong): the ground-link action still applies.
            || matches!(
                m.state,
                MissionState::Idle | MissionState::Armed | MissionState::Landed | MissionState::TakingOff
            ) && m.may_be_flying(Some(&v)))
    {
        m.net_stage = NetStage::Landing;
        m.supersede("ground station lost", out);
        let (req, st) = match f.network_action {
            NetworkLostAction::Land => (AutopilotRequest::Land, MissionState::Landing),
            NetworkLostAction::Rtl => (AutopilotRequest::ReturnToLaunch, MissionState::ReturningToLaunch),
        };
        out.push(alert(
            Severity::Critical,
            "failsafe.network_land",
            format!("ground station silent {silence:.1} s: {req:?}"),
        ));
        m.hold_here(Some(&v));
        m.go(st, "ground station lost (T2)", out);
        m.order_land(req, obs.now, out);
    } else if f.network_hold_s.is_some_and(|t1| silence >= t1) && m.net_stage == NetStage::Ok && steers {
        m.net_stage = NetStage::Holding;
        out.push(alert(
            Severity::Warning,
            "failsafe.network_hold",
            format!("ground station silent {silence:.1} s: holding"),
        ));
        m.hold_here(Some(&v));
        m.go(MissionState::Holding, "ground station lost (T1)", out);
    }
    ControlFlow::Continue(())
}

fn internal_error(m: &mut Mission, obs: &Observation, out: &mut Vec<MissionOutput>) -> ControlFlow<()> {
    let Some(e) = &obs.internal_error else {
        m.internal_acked = None;
        if m.internal_alerted.take().is_some() {
            out.push(alert(
                Severity::Info,
                "failsafe.internal_error_cleared",
                "internal error cleared",
            ));
        }
        if m.cause == Some(FailsafeCause::Internal) {
            m.go(MissionState::Holding, "internal error cleared", out);
        }
        return ControlFlow::Continue(());
    };
    if m.internal_alerted.as_ref() != Some(e) && airborne(m.state) {
        m.internal_alerted = Some(e.clone());
        out.push(alert(Severity::Critical, "failsafe.internal_error", e.clone()));
    }
    if steering(m.state) && m.internal_acked.as_ref() != Some(e) {
        m.supersede("internal error", out);
        m.hold_here(obs.vehicle.as_ref());
        m.go(MissionState::Failsafe, "internal error", out);
        m.cause = Some(FailsafeCause::Internal);
    }
    ControlFlow::Continue(())
}
