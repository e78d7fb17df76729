//! States: Idle → Armed → TakingOff → Holding ⇄ Searching ⇄ Following → Landing → Landed,
//! plus ReturningToLaunch, Failsafe and PilotControl (see [`MissionState`]).
//!
//! One tick ([`Mission::on_tick`]): failsafes in their fixed order (`failsafes`), then the
//! progress of the current state (takeoff, who flies, land orders, following, goto).

use aircap_protocol::{AckResult, Alert, FlightMode, MissionState, Severity, Timestamp};

use super::handover::Control;
use super::landing::LandOrder;
use super::planner::Planner;
use super::takeoff::Takeoff;
use super::types::{CompanionStatus, LandedState, MissionOutput, MissionSettings, Observation, VehicleSnapshot};

/// How stale the armed flag may be (ArduPilot/PX4 heartbeats come at ≈ 1 Hz).
pub const DISARM_GRACE_S: f64 = 3.0;
/// After an abort on the ground, a vehicle seen armed within this window is disarmed again
/// (an arm that was in flight when the abort came).
pub(super) const ABORT_DISARM_WATCH_S: f64 = 10.0;
/// Re-send interval of a disarm while the vehicle still reports armed.
pub(super) const DISARM_RESEND_S: f64 = 1.0;
/// Disarms re-sent to a vehicle that stays armed before it is treated as in the air and
/// landed instead (ArduCopter and PX4 refuse a disarm in flight).
pub(super) const DISARM_ATTEMPTS: u32 = 3;
/// In Landing/RTL, an Abort disarms a vehicle the autopilot has said ON_GROUND for this long
/// (PX4 with COM_DISARM_LAND ≤ 0, a disarm lost): before, nothing could disarm it.
pub(super) const LANDED_DISARM_S: f64 = 2.0;
/// N2: after this long without a HEARTBEAT (they come at ≈ 1 Hz) the landed state cannot
/// have been refreshed: the last one heard is latched for the silence.
pub(super) const LANDED_LATCH_SILENCE_S: f64 = 1.5;

/// A command whose Completed/Failed ack is still due.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Pending {
    pub request_id: u64,
    pub kind: PendingKind,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum PendingKind {
    Takeoff,
    Land,
    Rtl,
    /// Completes when the vehicle is within `goto_reached_m` of the target; fails after
    /// the deadline.
    GoTo {
        target_enu_m: [f64; 3],
        deadline: Timestamp,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum NetStage {
    Ok,
    Holding,
    Landing,
}

/// Why the machine is in `Failsafe`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum FailsafeCause {
    /// Nothing can be commanded; the autopilot's own failsafe flies.
    AutopilotLink,
    /// The estimator does not trust the position: no position setpoints.
    Estimator,
    /// Another part of the daemon failed: hold under our control.
    Internal,
}

pub struct Mission {
    pub(super) settings: MissionSettings,
    pub(super) planner: Box<dyn Planner>,
    pub(super) state: MissionState,
    pub(super) pending: Option<Pending>,
    pub(super) takeoff: Option<Takeoff>,
    /// When the autopilot accepted the takeoff (armed-flag grace period starts).
    pub(super) takeoff_since: Timestamp,
    pub(super) takeoff_start_alt_m: f64,
    /// The raw mode when the takeoff was accepted, until it changes (a change to anything
    /// but the autopilot's own takeoff modes during the climb is a pilot).
    pub(super) takeoff_mode0: Option<u32>,
    pub(super) takeoff_target_m: f64,
    pub(super) hold_point: Option<[f64; 3]>,
    pub(super) hold_yaw_ned_rad: f64,
    /// While searching: where (None = the planner's viewpoint) and since when (yaw sweep).
    pub(super) search_anchor: Option<[f64; 3]>,
    pub(super) search_since: Timestamp,
    pub(super) search_yaw0_ned_rad: f64,
    /// While following a stale estimate: where we wait for fresh data.
    pub(super) coast_hold: Option<[f64; 3]>,
    pub(super) control: Control,
    pub(super) land: Option<LandOrder>,
    /// After an abort on the ground: until when an armed vehicle is disarmed, next resend.
    pub(super) disarm_watch: Option<(Timestamp, Timestamp)>,
    /// Disarms re-sent by the watch so far.
    pub(super) disarm_resends: u32,
    /// Disarms dispatched whose result has not come back (Takeoff waits for them: a
    /// disarm's confirmation must not meet the new takeoff; the watch waits too).
    pub(super) disarms_in_flight: u32,
    /// Since when the autopilot says ON_GROUND (EXTENDED_SYS_STATE), while it does.
    pub(super) on_ground_since: Option<Timestamp>,
    /// N2: the last landed state heard, judged by during an autopilot silence (the link
    /// clears it at the heartbeat timeout and it is stale after 3 s).
    pub(super) landed_latch: Option<LandedState>,
    /// N6: LAND/RTL requests dispatched whose result has not come back. A result applies to
    /// the order only when it is the last one due (an older, cancelled attempt's result does
    /// not free the newer attempt's wait).
    pub(super) lands_in_flight: u32,
    /// N7: when a LAND of ours was re-sent after the mode became GUIDED (the last 30 s).
    pub(super) land_regrabs: Vec<Timestamp>,
    /// The state the link/estimator failsafe interrupted (a handover or a ground state is
    /// returned to, not replaced by "who flies now").
    pub(super) pre_failsafe: Option<MissionState>,
    /// A landing (LAND/RTL order) interrupted by the link or estimator failsafe: resumed
    /// when the failsafe ends (battery and ground-link landings are never re-issued).
    pub(super) landing_intent: Option<(MissionState, LandOrder)>,
    pub(super) cause: Option<FailsafeCause>,
    pub(super) net_stage: NetStage,
    pub(super) battery_failsafe: bool,
    /// The internal error the operator chose to fly on with (Hold/GoTo): not re-tripped.
    pub(super) internal_acked: Option<String>,
    /// The internal error last alerted (one alert per distinct error).
    pub(super) internal_alerted: Option<String>,
    pub(super) last_mode: Option<FlightMode>,
    pub(super) last_now: Timestamp,
}

pub(super) fn alert(severity: Severity, code: &str, text: impl Into<String>) -> MissionOutput {
    MissionOutput::Alert(Alert {
        severity,
        code: code.to_string(),
        text: text.into(),
    })
}

/// In the air (or possibly so): disarming shows the landing.
pub(super) fn airborne(s: MissionState) -> bool {
    matches!(
        s,
        MissionState::TakingOff
            | MissionState::Searching
            | MissionState::Following
            | MissionState::Holding
            | MissionState::Landing
            | MissionState::ReturningToLaunch
            | MissionState::Failsafe
            | MissionState::PilotControl
    )
}

/// No HEARTBEAT for long enough that the landed state cannot be current (N2).
fn autopilot_silent(obs: &Observation) -> bool {
    !obs.autopilot_link_ok || obs.autopilot_silence_s.is_some_and(|s| s > LANDED_LATCH_SILENCE_S)
}

/// The companion steers (streams setpoints) in these states.
pub(super) fn steering(s: MissionState) -> bool {
    matches!(
        s,
        MissionState::Holding | MissionState::Searching | MissionState::Following
    )
}

/// Evidence of a climb from `start_alt_m` (what proves a takeoff under way). The autopilot's
/// landed state, when known, decides below [`super::takeoff::CLIMB_EVIDENCE_M`]: ON_GROUND
/// means the vertical speed is EKF noise during spool-up (s5), TAKEOFF/IN_AIR a lift-off.
pub(super) fn climbing(v: &VehicleSnapshot, start_alt_m: f64) -> bool {
    if v.position_enu_m[2] - start_alt_m >= super::takeoff::CLIMB_EVIDENCE_M {
        return true;
    }
    match v.landed {
        Some(LandedState::OnGround) => false,
        Some(LandedState::Takeoff | LandedState::InAir) => true,
        _ => v.velocity_enu_mps[2] > 0.3,
    }
}

impl Mission {
    /// Whether the vehicle may be in the air, whatever our own belief: armed and not known to
    /// be on the ground. Land/RTL and the battery, ground-link and autopilot-link failsafes
    /// act whenever this holds (a lost NAV_TAKEOFF ACK, a refused disarm, a pilot who armed
    /// and flew must not leave a flying vehicle without them). The autopilot's landed state
    /// decides when it is known (S4): in the air is flying in any state; on the ground is
    /// not, outside our own flight states.
    pub fn may_be_flying(&self, v: Option<&VehicleSnapshot>) -> bool {
        if airborne(self.state) {
            return true;
        }
        let Some(v) = v.filter(|v| v.armed) else {
            return false;
        };
        match v.landed {
            Some(LandedState::InAir | LandedState::Takeoff | LandedState::Landing) => return true,
            Some(LandedState::OnGround) if self.takeoff.is_none_or(|t| !t.takeoff_sent()) => return false,
            _ => {}
        }
        match self.takeoff {
            // On the ground in the takeoff sequence until a NAV_TAKEOFF went out or it climbs.
            Some(t) => t.takeoff_sent() || climbing(v, self.takeoff_start_alt_m),
            // Armed outside our takeoff sequence (Idle, Landed): nothing says it is landed.
            None => self.state != MissionState::Armed || climbing(v, self.takeoff_start_alt_m),
        }
    }

    /// The observation as the mission judges it: during an autopilot silence an unknown
    /// landed state is the last one heard (N2). Nothing new can have happened to it that
    /// the autopilot told us; a pilot's takeoff meanwhile shows when the link is back.
    pub(super) fn judged(&self, obs: &Observation) -> Observation {
        let mut o = obs.clone();
        if autopilot_silent(obs)
            && let Some(v) = o.vehicle.as_mut()
            && v.landed.is_none()
        {
            v.landed = self.landed_latch;
        }
        o
    }

    /// The autopilot has said ON_GROUND for at least `s` seconds.
    pub(super) fn on_ground_for(&self, now: Timestamp, s: f64) -> bool {
        self.on_ground_since.is_some_and(|t| now.seconds_since(t) >= s)
    }

    /// Send a disarm (counted until its result comes back).
    pub(super) fn send_disarm(&mut self, out: &mut Vec<MissionOutput>) {
        out.push(MissionOutput::Autopilot(super::types::AutopilotRequest::Disarm));
        self.disarms_in_flight += 1;
    }

    /// Disarm and keep watching: re-sent while the vehicle reports armed, then a LAND.
    pub(super) fn disarm_and_watch(&mut self, now: Timestamp, out: &mut Vec<MissionOutput>) {
        self.send_disarm(out);
        self.disarm_watch = Some((now.plus_secs(ABORT_DISARM_WATCH_S), now.plus_secs(DISARM_RESEND_S)));
        self.disarm_resends = 0;
    }

    /// A disarm refused (or ignored) while the vehicle stays armed: it may be in the air,
    /// where ArduCopter and PX4 refuse to disarm. Land instead.
    pub(super) fn land_instead_of_disarm(&mut self, why: &str, obs: &Observation, out: &mut Vec<MissionOutput>) {
        self.disarm_watch = None;
        self.disarm_resends = 0;
        if matches!(self.state, MissionState::Landing | MissionState::ReturningToLaunch) {
            // N6: the Abort's disarm of a landed vehicle failed: answer it, and the landing
            // goes on (its LAND asked again when nothing else is out).
            out.push(alert(
                Severity::Critical,
                "mission.disarm_refused",
                format!("{why}: still armed; the landing goes on"),
            ));
            self.finish_pending(
                AckResult::Failed {
                    reason: why.to_string(),
                },
                out,
            );
            match self.land.as_mut() {
                Some(o) => {
                    o.awaiting = self.lands_in_flight > 0;
                    o.obeyed = false;
                    o.next_at = obs.now;
                }
                None => self.order_land(super::types::AutopilotRequest::Land, obs.now, out),
            }
            return;
        }
        out.push(alert(
            Severity::Critical,
            "mission.disarm_refused",
            format!("{why}: the vehicle may be in the air; landing"),
        ));
        self.takeoff = None;
        // The landed failsafe's grace on the armed flag starts now.
        self.takeoff_since = obs.now;
        self.hold_here(obs.vehicle.as_ref());
        self.go(MissionState::Landing, why, out);
        self.order_land(super::types::AutopilotRequest::Land, obs.now, out);
    }

    pub fn new(settings: MissionSettings, planner: Box<dyn Planner>) -> Self {
        Mission {
            settings,
            planner,
            state: MissionState::Idle,
            pending: None,
            takeoff: None,
            takeoff_since: Timestamp::ZERO,
            takeoff_start_alt_m: 0.0,
            takeoff_mode0: None,
            takeoff_target_m: 0.0,
            hold_point: None,
            hold_yaw_ned_rad: 0.0,
            search_anchor: None,
            search_since: Timestamp::ZERO,
            search_yaw0_ned_rad: 0.0,
            coast_hold: None,
            control: Control::Off,
            land: None,
            disarm_watch: None,
            disarm_resends: 0,
            disarms_in_flight: 0,
            on_ground_since: None,
            landed_latch: None,
            lands_in_flight: 0,
            land_regrabs: Vec::new(),
            pre_failsafe: None,
            landing_intent: None,
            cause: None,
            net_stage: NetStage::Ok,
            battery_failsafe: false,
            internal_acked: None,
            internal_alerted: None,
            last_mode: None,
            last_now: Timestamp::ZERO,
        }
    }

    pub fn state(&self) -> MissionState {
        self.state
    }

    /// Replace the planner (the formation planner plugs in here).
    pub fn set_planner(&mut self, planner: Box<dyn Planner>) {
        self.planner = planner;
    }

    /// Whether the companion, not the autopilot, is steering (setpoints must stream). Also
    /// true while a guided-mode switch is pending: PX4 accepts OFFBOARD only after ≥ 1 s of
    /// setpoints, and those come from here, through the safety layer.
    pub fn wants_setpoints(&self) -> bool {
        if self.cause.is_some_and(|c| c != FailsafeCause::Internal) {
            return false;
        }
        match self.state {
            MissionState::Holding | MissionState::Searching | MissionState::Following => true,
            MissionState::Failsafe => self.cause == Some(FailsafeCause::Internal) && self.hold_point.is_some(),
            // A land/RTL order not yet obeyed while the vehicle is still in the guided mode:
            // hold there instead of leaving it without setpoints.
            MissionState::Landing | MissionState::ReturningToLaunch => {
                self.land.is_some_and(|l| !l.obeyed)
                    && self.last_mode == Some(FlightMode::Guided)
                    && self.hold_point.is_some()
            }
            _ => false,
        }
    }

    /// The MAV_STATE our MAVLink heartbeat announces.
    pub fn companion_status(&self, obs: &Observation) -> CompanionStatus {
        if self.state == MissionState::Failsafe || self.battery_failsafe || obs.internal_error.is_some() {
            CompanionStatus::Critical
        } else if matches!(self.state, MissionState::Idle | MissionState::Landed) {
            CompanionStatus::Standby
        } else {
            CompanionStatus::Active
        }
    }

    pub(super) fn go(&mut self, to: MissionState, why: &str, out: &mut Vec<MissionOutput>) {
        if self.state != to {
            out.push(MissionOutput::Transition {
                from: self.state,
                to,
                why: why.to_string(),
            });
            tracing::info!(from = ?self.state, to = ?to, why, "mission transition");
            self.state = to;
        }
        if to != MissionState::Failsafe {
            self.cause = None;
            self.pre_failsafe = None;
        }
        if !matches!(to, MissionState::Landing | MissionState::ReturningToLaunch) {
            self.land = None;
        }
        if to != MissionState::Following {
            self.coast_hold = None;
        }
        if matches!(
            to,
            MissionState::Idle | MissionState::Landed | MissionState::PilotControl
        ) {
            self.landing_intent = None;
        }
    }

    pub(super) fn finish_pending(&mut self, result: AckResult, out: &mut Vec<MissionOutput>) {
        if let Some(p) = self.pending.take() {
            out.push(MissionOutput::Ack {
                request_id: p.request_id,
                result,
            });
        }
    }

    /// Supersede an unfinished command (its ack says why).
    pub(super) fn supersede(&mut self, by: &str, out: &mut Vec<MissionOutput>) {
        self.takeoff = None;
        self.finish_pending(
            AckResult::Failed {
                reason: format!("superseded by {by}"),
            },
            out,
        );
    }

    pub(super) fn hold_here(&mut self, v: Option<&VehicleSnapshot>) {
        if let Some(v) = v {
            self.hold_point = Some(v.position_enu_m);
            self.hold_yaw_ned_rad = v.yaw_ned_rad;
        }
    }

    /// One tick: failsafes in order, then the progress of the current state.
    pub fn on_tick(&mut self, obs: &Observation) -> Vec<MissionOutput> {
        let mut out = Vec::new();
        let silent = autopilot_silent(obs);
        match obs.vehicle.map(|v| v.landed) {
            Some(Some(l)) => self.landed_latch = Some(l),
            _ if !silent => self.landed_latch = None,
            _ => {}
        }
        let obs = &self.judged(obs);
        self.last_now = obs.now;
        if let Some(v) = obs.vehicle {
            self.last_mode = Some(v.mode);
            self.on_ground_since = match v.landed {
                Some(LandedState::OnGround) => Some(self.on_ground_since.unwrap_or(obs.now)),
                _ => None,
            };
        }
        if self.run_failsafes(obs, &mut out).is_break() {
            return out;
        }
        let Some(v) = obs.vehicle else { return out };
        self.flying_outside_our_flight(&v, &mut out);
        self.takeoff_tick(obs, &v, &mut out);
        self.disarm_watch_tick(obs, &v, &mut out);
        self.handover_tick(obs, &v, &mut out);
        self.landing_tick(obs, &v, &mut out);
        if matches!(self.state, MissionState::Searching | MissionState::Following) && self.net_stage == NetStage::Ok {
            self.update_follow(obs, &mut out);
        }
        self.check_goto(obs, &v, &mut out);
        out
    }

    /// S4: armed and in the air (the autopilot says so) while the mission thinks it is on the
    /// ground and is not taking off or disarming: a companion restarted in flight, or a pilot
    /// who armed and flew. Someone else flies: say so, send nothing.
    fn flying_outside_our_flight(&mut self, v: &VehicleSnapshot, out: &mut Vec<MissionOutput>) {
        let in_air = matches!(
            v.landed,
            Some(LandedState::InAir | LandedState::Takeoff | LandedState::Landing)
        );
        if matches!(self.state, MissionState::Idle | MissionState::Landed)
            && self.takeoff.is_none()
            && self.disarm_watch.is_none()
            && v.armed
            && in_air
        {
            self.hand_over(v.mode, "armed and in the air outside a takeoff of ours", out);
        }
    }

    /// After an abort on the ground, keep disarming a vehicle that still reports armed.
    fn disarm_watch_tick(&mut self, obs: &Observation, v: &VehicleSnapshot, out: &mut Vec<MissionOutput>) {
        let Some((until, next)) = self.disarm_watch else { return };
        if obs.now > until || airborne(self.state) || self.takeoff.is_some() {
            self.disarm_watch = None;
            self.disarm_resends = 0;
            return;
        }
        // The previous disarm is still being confirmed (≤ 2 × (ACK + 2.5 s)): wait for it (s6).
        if self.disarms_in_flight > 0 {
            return;
        }
        if v.armed && obs.now >= next && self.disarm_resends >= DISARM_ATTEMPTS {
            self.land_instead_of_disarm("still armed after repeated disarms", obs, out);
            return;
        }
        if v.armed && obs.now >= next {
            self.disarm_resends += 1;
            out.push(alert(
                Severity::Warning,
                "mission.disarm_again",
                "vehicle armed after the abort: disarming",
            ));
            self.send_disarm(out);
            self.disarm_watch = Some((until, obs.now.plus_secs(DISARM_RESEND_S)));
        }
    }

    /// Complete a pending GoTo once the vehicle holds at (near) its target; fail it after
    /// its deadline (the safety layer may keep it away: separation, fence).
    fn check_goto(&mut self, obs: &Observation, v: &VehicleSnapshot, out: &mut Vec<MissionOutput>) {
        let Some(Pending {
            kind: PendingKind::GoTo { target_enu_m, deadline },
            ..
        }) = self.pending
        else {
            return;
        };
        let d = (0..3)
            .map(|k| (target_enu_m[k] - v.position_enu_m[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        if self.hold_point == Some(target_enu_m) && d <= self.settings.mission.goto_reached_m {
            self.finish_pending(AckResult::Completed, out);
        } else if obs.now > deadline {
            self.finish_pending(
                AckResult::Failed {
                    reason: format!("goto target not reached in time ({d:.1} m away); holding there"),
                },
                out,
            );
        }
    }
}
