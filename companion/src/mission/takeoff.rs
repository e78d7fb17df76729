//! The takeoff sub-machine and the autopilot results.
//!
//! Order per family:
//! - ArduPilot (and unknown): GUIDED → arm → NAV_TAKEOFF (Copter takes off only in GUIDED);
//! - PX4 (MAVSDK's order): arm (in the current hold/position mode) → NAV_TAKEOFF (AUTO.TAKEOFF)
//!   → climb; at altitude the machine holds with setpoints streaming and only then asks for
//!   OFFBOARD (PX4 refuses it before ≥ 1 s of setpoints).
//!
//! Non-idempotent steps are judged by the vehicle's state, not only the last ACK: a TAKEOFF
//! whose first ACK was lost is answered FAILED on the re-send (the vehicle is no longer
//! landed) while it climbs; an ARM answered late still arms. A failure that may hide a
//! success (`RequestFailure::maybe_executed`) is checked against the state for
//! [`VERIFY_S`] before the takeoff is failed.

use aircap_protocol::{AckResult, AutopilotFamily, FlightMode, MissionState, Severity, Timestamp};

use super::machine::{Mission, alert};
use super::types::{AutopilotRequest, MissionOutput, Observation, RequestFailure, VehicleSnapshot};

/// How long a possibly-executed step is watched for its effect.
pub const VERIFY_S: f64 = 3.0;
/// … a PX4 NAV_TAKEOFF: motor spool-up plus MPC_TKO_RAMP_T before the climb shows; the
/// window is `mission.px4_takeoff_verify_s` (6 s by default, s5).
/// Climb that proves a takeoff is under way.
pub const CLIMB_EVIDENCE_M: f64 = 0.5;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Step {
    SetGuided,
    Arm,
    Takeoff,
}

const ARDUPILOT_ORDER: &[Step] = &[Step::SetGuided, Step::Arm, Step::Takeoff];
const PX4_ORDER: &[Step] = &[Step::Arm, Step::Takeoff];

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Takeoff {
    family: AutopilotFamily,
    steps: &'static [Step],
    idx: usize,
    pub altitude_m: f64,
    pub start_alt_m: f64,
    /// A failed result that may hide a success: watched until then.
    verify_until: Option<Timestamp>,
    /// The PX4 NAV_TAKEOFF watch window (config).
    px4_verify_s: f64,
}

impl Takeoff {
    pub fn new(family: AutopilotFamily, altitude_m: f64, start_alt_m: f64, px4_verify_s: f64) -> Self {
        Takeoff {
            family,
            steps: match family {
                AutopilotFamily::Px4 => PX4_ORDER,
                _ => ARDUPILOT_ORDER,
            },
            idx: 0,
            altitude_m,
            start_alt_m,
            verify_until: None,
            px4_verify_s,
        }
    }

    fn step(&self) -> Step {
        self.steps[self.idx]
    }

    /// A NAV_TAKEOFF went out (its ACK may be lost): the vehicle may be climbing.
    pub fn takeoff_sent(&self) -> bool {
        self.step() == Step::Takeoff
    }

    /// How long the current step is watched for its effect when its answer is unclear.
    pub fn verify_s(&self) -> f64 {
        if self.step() == Step::Takeoff && self.family == AutopilotFamily::Px4 {
            self.px4_verify_s
        } else {
            VERIFY_S
        }
    }

    pub fn request(&self) -> AutopilotRequest {
        match self.step() {
            Step::SetGuided => AutopilotRequest::SetGuided,
            Step::Arm => AutopilotRequest::Arm,
            Step::Takeoff => AutopilotRequest::Takeoff {
                altitude_m: self.altitude_m,
            },
        }
    }

    fn matches(&self, req: AutopilotRequest) -> bool {
        matches!(
            (self.step(), req),
            (Step::SetGuided, AutopilotRequest::SetGuided)
                | (Step::Arm, AutopilotRequest::Arm)
                | (Step::Takeoff, AutopilotRequest::Takeoff { .. })
        )
    }

    /// Whether the vehicle's state shows the current step done.
    fn done_by_state(&self, v: &VehicleSnapshot) -> bool {
        match self.step() {
            Step::SetGuided => v.mode == FlightMode::Guided,
            Step::Arm => v.armed,
            Step::Takeoff => v.armed && super::machine::climbing(v, self.start_alt_m),
        }
    }
}

impl Mission {
    /// The shell finished an autopilot request.
    pub fn on_autopilot_result(
        &mut self,
        req: AutopilotRequest,
        result: Result<(), RequestFailure>,
        obs: &Observation,
    ) -> Vec<MissionOutput> {
        let obs = &self.judged(obs);
        let mut out = Vec::new();
        let land_req = matches!(req, AutopilotRequest::Land | AutopilotRequest::ReturnToLaunch);
        if req == AutopilotRequest::Disarm {
            self.disarms_in_flight = self.disarms_in_flight.saturating_sub(1);
        }
        if land_req {
            self.lands_in_flight = self.lands_in_flight.saturating_sub(1);
        }
        let cancelled = result.as_ref().is_err_and(|e| e.cancelled);
        if cancelled && !self.takeoff.is_some_and(|t| t.matches(req)) {
            // Superseded by a newer request of ours (the intent epoch): nothing to judge and
            // nothing to alert (s6); the newer request's result follows. A LAND cancelled by
            // another kind (the S4 Abort disarm) frees its order's wait (N6).
            if land_req {
                self.on_land_cancelled(req, obs);
            }
            return out;
        }
        if let Some(t) = self.takeoff
            && t.matches(req)
        {
            match result {
                Ok(()) => self.advance_takeoff(obs, &mut out),
                Err(e) => match obs.vehicle {
                    Some(v) if t.done_by_state(&v) => {
                        out.push(alert(
                            Severity::Info,
                            "mission.judged_by_state",
                            format!("{req:?} answered \"{e}\" but the vehicle shows it done"),
                        ));
                        self.advance_takeoff(obs, &mut out);
                    }
                    _ if e.maybe_executed => {
                        self.takeoff = Some(Takeoff {
                            verify_until: Some(obs.now.plus_secs(t.verify_s())),
                            ..t
                        });
                    }
                    _ => self.fail_takeoff(format!("{req:?}: {e}"), obs, &mut out),
                },
            }
            return out;
        }
        match (req, result) {
            (AutopilotRequest::SetGuided, r) => self.on_guided_result(r, obs, &mut out),
            (AutopilotRequest::Land | AutopilotRequest::ReturnToLaunch, r) => {
                self.on_land_result(req, r, obs, &mut out)
            }
            // Late results of an aborted takeoff: undo what they did.
            (AutopilotRequest::Arm, Ok(())) if matches!(self.state, MissionState::Idle | MissionState::Landed) => {
                out.push(alert(
                    Severity::Warning,
                    "mission.late_arm",
                    "arming succeeded after the takeoff was cancelled: disarming",
                ));
                self.disarm_and_watch(obs.now, &mut out);
            }
            // N6: the Abort's disarm during a landing refused or unconfirmed: the landing goes
            // on, the Abort is answered.
            (AutopilotRequest::Disarm, Err(e))
                if obs.vehicle.is_some_and(|v| v.armed)
                    && matches!(self.state, MissionState::Landing | MissionState::ReturningToLaunch) =>
            {
                self.land_instead_of_disarm(&format!("disarm refused ({e})"), obs, &mut out);
            }
            // A disarm refused while the vehicle is armed: it may be in the air.
            (AutopilotRequest::Disarm, Err(e))
                if !e.maybe_executed && obs.vehicle.is_some_and(|v| v.armed) && self.state != MissionState::Landed =>
            {
                self.land_instead_of_disarm(&format!("disarm refused ({e})"), obs, &mut out);
            }
            (AutopilotRequest::Takeoff { .. }, Ok(()))
                if matches!(self.state, MissionState::Idle | MissionState::Landed) =>
            {
                out.push(alert(
                    Severity::Critical,
                    "mission.late_takeoff",
                    "takeoff accepted after it was cancelled: landing",
                ));
                self.takeoff_since = obs.now;
                self.hold_here(obs.vehicle.as_ref());
                self.go(MissionState::Landing, "late takeoff", &mut out);
                self.order_land(AutopilotRequest::Land, obs.now, &mut out);
            }
            (r, Err(e)) => out.push(alert(
                Severity::Warning,
                "autopilot.request_failed",
                format!("{r:?}: {e}"),
            )),
            _ => {}
        }
        out
    }

    /// Start the takeoff sequence (the command was accepted).
    pub(super) fn start_takeoff(&mut self, obs: &Observation, altitude_m: f64, out: &mut Vec<MissionOutput>) {
        let start = obs.vehicle.map(|v| v.position_enu_m[2]).unwrap_or(0.0);
        let t = Takeoff::new(
            obs.autopilot_family,
            altitude_m,
            start,
            self.settings.mission.px4_takeoff_verify_s,
        );
        self.takeoff_start_alt_m = start;
        self.takeoff_target_m = altitude_m;
        out.push(MissionOutput::Autopilot(t.request()));
        self.takeoff = Some(t);
        self.disarm_watch = None;
    }

    fn advance_takeoff(&mut self, obs: &Observation, out: &mut Vec<MissionOutput>) {
        let Some(mut t) = self.takeoff else { return };
        let done = t.step();
        t.verify_until = None;
        if done == Step::Arm {
            self.go(MissionState::Armed, "armed", out);
        }
        t.idx += 1;
        if t.idx == t.steps.len() {
            self.takeoff = None;
            self.takeoff_since = obs.now;
            self.takeoff_mode0 = obs.vehicle.map(|v| v.custom_mode);
            self.go(MissionState::TakingOff, "takeoff accepted by the autopilot", out);
        } else {
            out.push(MissionOutput::Autopilot(t.request()));
            self.takeoff = Some(t);
        }
    }

    fn fail_takeoff(&mut self, reason: String, obs: &Observation, out: &mut Vec<MissionOutput>) {
        let first = self.takeoff.is_some_and(|t| t.idx == 0);
        self.takeoff = None;
        self.finish_pending(AckResult::Failed { reason: reason.clone() }, out);
        out.push(alert(Severity::Warning, "mission.takeoff_failed", reason));
        self.go(MissionState::Idle, "takeoff failed", out);
        if !first && obs.vehicle.is_some_and(|v| v.armed) {
            self.disarm_and_watch(obs.now, out);
        }
    }

    /// Each tick: watched steps, and the climb of an accepted takeoff.
    pub(super) fn takeoff_tick(&mut self, obs: &Observation, v: &VehicleSnapshot, out: &mut Vec<MissionOutput>) {
        if let Some(t) = self.takeoff
            && let Some(until) = t.verify_until
        {
            if t.done_by_state(v) {
                out.push(alert(
                    Severity::Info,
                    "mission.judged_by_state",
                    format!("{:?}: no clear answer, but the vehicle shows it done", t.request()),
                ));
                self.advance_takeoff(obs, out);
            } else if obs.now > until {
                self.fail_takeoff(
                    format!("{:?}: no effect on the vehicle within {} s", t.request(), t.verify_s()),
                    obs,
                    out,
                );
            }
        }
        if self.state != MissionState::TakingOff {
            return;
        }
        // The armed flag comes with the autopilot's HEARTBEAT (≈ 1 Hz): a disarmed reading
        // right after takeoff may predate the arming.
        if !v.armed && obs.now.seconds_since(self.takeoff_since) > super::machine::DISARM_GRACE_S {
            self.finish_pending(
                AckResult::Failed {
                    reason: "disarmed during takeoff".into(),
                },
                out,
            );
            self.go(MissionState::Idle, "disarmed during takeoff", out);
            return;
        }
        // M2: a mode change during the climb that is not the autopilot's own takeoff
        // sequence is a pilot (or the autopilot's failsafe LAND/RTL): never SetGuided over it.
        if self.takeoff_mode0.is_some_and(|c| c != v.custom_mode) {
            self.takeoff_mode0 = None;
        }
        let expected = self.takeoff_mode0 == Some(v.custom_mode)
            || crate::autopilot::family::autopilot_takeoff_mode(obs.autopilot_family, v.custom_mode);
        if v.armed && !expected {
            match v.mode {
                FlightMode::Land | FlightMode::Rtl => {
                    self.finish_pending(
                        AckResult::Failed {
                            reason: format!("takeoff ended by the autopilot ({:?})", v.mode),
                        },
                        out,
                    );
                    self.follow_land(v.mode, "the autopilot switched mode during the climb", out);
                }
                mode => self.hand_over(mode, "the pilot took over during the climb", out),
            }
            return;
        }
        let target = self.takeoff_target_m;
        if v.position_enu_m[2] - self.takeoff_start_alt_m >= self.settings.mission.takeoff_done_frac * target {
            // At altitude the climb ends, with or without an ack still due (never stuck in
            // TakingOff, e.g. after a failsafe resumed it: N4).
            if matches!(
                self.pending,
                Some(super::machine::Pending {
                    kind: super::machine::PendingKind::Takeoff,
                    ..
                })
            ) {
                self.finish_pending(AckResult::Completed, out);
            }
            self.hold_here(Some(v));
            self.go(MissionState::Holding, "takeoff altitude reached", out);
            // PX4: the vehicle holds in AUTO.LOITER; setpoints stream from now on and the
            // OFFBOARD request waits for them in the link.
            self.engage(Some(v), obs.now, out);
        }
    }
}
