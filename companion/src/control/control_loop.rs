//! One control tick, synchronous: observation in; mission outputs, the safe setpoint, the
//! plan to share and the companion's status out. Also the command dispatch (targeting,
//! duplicate request ids, formation settings). The daemon only moves bytes and time.
//!
//! Invariant: every setpoint that leaves [`ControlLoop::tick`] came out of the safety layer
//! in this same tick; when the mission does not steer, `setpoint` is `None` (streaming
//! stops and the autopilot flies by itself).

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

use aircap_protocol::{
    AckResult, Alert, CommandKind, CommandTarget, FormationSettings, MavId, MissionState, OperatorCommand,
    PlannedTrajectory, Severity,
};

use super::silent_teammates::SilentTeammates;
use crate::formation::MpcFormationPlanner;
use crate::mission::{
    AutopilotRequest, CompanionStatus, Mission, MissionOutput, MissionSettings, Observation, Planner, RequestFailure,
};
use crate::safety::{Intervention, SafetyFilter, SafetyInputs, Setpoint, Teammate};

/// Request ids remembered against duplicates (commands arrive on two keys).
const SEEN_REQUESTS: usize = 128;

/// Everything one tick needs besides the mission observation.
#[derive(Debug, Clone, Default)]
pub struct LoopInput {
    /// Teammates' latest shared positions (for separation).
    pub teammates: Vec<Teammate>,
    /// Teammates' latest plans (for the formation planner).
    pub team_plans: Vec<PlannedTrajectory>,
    /// This MAV's horizontal position uncertainty (1σ, m).
    pub self_sigma_m: Option<f64>,
    /// Teammates that left the formation on purpose (landed, disarmed): the formation re-spaces
    /// without them. A teammate whose plan merely stops keeps its place in the formation.
    pub left_formation: Vec<MavId>,
    /// Now on the receipt clock the teammates' `received_s` are on (monotonic, s; the daemon
    /// reads it in one place). Silence is judged on it (review s8 m-a).
    pub receipt_now_s: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct LoopOutput {
    pub mission: Vec<MissionOutput>,
    /// The setpoint to stream (already through the safety layer); `None` stops streaming.
    pub setpoint: Option<Setpoint>,
    pub interventions: Vec<Intervention>,
    /// This MAV's plan to share with teammates (formation mode, while following).
    pub plan: Option<PlannedTrajectory>,
    pub status: CompanionStatus,
}

/// What the daemon itself must do for a command (I/O the loop does not do).
#[derive(Debug, Clone, PartialEq)]
pub enum DaemonAction {
    RecordStart { request_id: u64, session: String },
    RecordStop { request_id: u64 },
}

pub struct ControlLoop {
    mav: MavId,
    mission: Mission,
    safety: SafetyFilter,
    formation: Option<Arc<Mutex<MpcFormationPlanner>>>,
    seen: VecDeque<u64>,
    ticks: u64,
    /// The safety layer holds for a silent teammate (alerted on the edges).
    teammate_silent: bool,
    /// Forgotten teammates and the hold's escalation (review s7 m1).
    silent_mates: SilentTeammates,
    escalate_s: f64,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl ControlLoop {
    /// `formation`: the formation planner when `mission.follow = "formation"` (the mission
    /// plans with a clone of the handle); otherwise `planner` is used.
    pub fn new(
        mav: MavId,
        settings: MissionSettings,
        planner: Box<dyn Planner>,
        formation: Option<Arc<Mutex<MpcFormationPlanner>>>,
    ) -> Self {
        let planner: Box<dyn Planner> = match &formation {
            Some(f) => Box::new(f.clone()),
            None => planner,
        };
        ControlLoop {
            mav,
            mission: Mission::new(settings, planner),
            safety: SafetyFilter::new(settings.limits),
            formation,
            seen: VecDeque::new(),
            ticks: 0,
            teammate_silent: false,
            silent_mates: SilentTeammates::default(),
            escalate_s: settings.failsafe.teammate_silent_escalate_s,
        }
    }

    pub fn mission(&self) -> &Mission {
        &self.mission
    }

    pub fn state(&self) -> MissionState {
        self.mission.state()
    }

    pub fn formation(&self) -> Option<&Arc<Mutex<MpcFormationPlanner>>> {
        self.formation.as_ref()
    }

    /// One control tick.
    pub fn tick(&mut self, obs: &Observation, input: &LoopInput) -> LoopOutput {
        self.ticks += 1;
        if let Some(f) = &self.formation {
            let mut f = lock(f);
            f.set_teammates(&input.team_plans, obs.now);
            for m in &input.left_formation {
                f.forget_teammate(*m);
            }
            if let Some(s) = input.self_sigma_m {
                f.set_self_uncertainty(s);
            }
        }
        let mut mission = self.mission.on_tick(obs);
        let (teammates, back) = self
            .silent_mates
            .counted(&input.teammates, input.receipt_now_s, self.safety.limits());
        mission.extend(back.into_iter().map(MissionOutput::Alert));
        let desired = self.mission.desired_setpoint(obs);
        let status = self.mission.companion_status(obs);
        if !self.mission.wants_setpoints() {
            self.safety.reset();
            // Not steering: no hold to report; the next steering tick alerts afresh if a
            // teammate is still silent (review s7 m8).
            self.teammate_silent = false;
            self.silent_mates.reset();
            return LoopOutput {
                mission,
                setpoint: None,
                interventions: vec![],
                plan: None,
                status,
            };
        }
        let v = obs.vehicle;
        let safe = self.safety.step(&SafetyInputs {
            now: obs.now,
            receipt_now_s: input.receipt_now_s,
            desired: desired.map(|d| (d, obs.now)),
            vehicle_position_enu_m: v.map(|v| v.position_enu_m).unwrap_or([f64::NAN; 3]),
            vehicle_velocity_enu_mps: v.map(|v| v.velocity_enu_mps).unwrap_or([0.0; 3]),
            vehicle_yaw_ned_rad: v.map(|v| v.yaw_ned_rad).unwrap_or(0.0),
            teammates: &teammates,
        });
        // Teammates space themselves against this plan (every other tick: 10 Hz at 20 Hz).
        let plan = self
            .formation
            .as_ref()
            .filter(|_| self.mission.state() == MissionState::Following && self.ticks.is_multiple_of(2))
            .and_then(|f| lock(f).planned_trajectory(obs.now));
        let (setpoint, interventions) = match safe {
            Some(o) => (Some(o.setpoint), o.interventions),
            None => (None, vec![]),
        };
        let silent = interventions.contains(&Intervention::TeammateSilent);
        if silent != self.teammate_silent {
            self.teammate_silent = silent;
            mission.push(MissionOutput::Alert(teammate_silent_alert(silent)));
        }
        if let Some(a) = self.silent_mates.tick(silent, self.escalate_s) {
            mission.push(MissionOutput::Alert(a));
        }
        LoopOutput {
            mission,
            setpoint,
            interventions,
            plan,
            status,
        }
    }

    /// An operator command: dropped when not for us or already seen (commands arrive on the
    /// MAV's and the fleet's key); mission commands go to the mission, formation settings to
    /// the planner, recording to the daemon.
    pub fn command(&mut self, cmd: &OperatorCommand, obs: &Observation) -> (Vec<MissionOutput>, Option<DaemonAction>) {
        let for_us = match cmd.target {
            CommandTarget::AllMavs => true,
            CommandTarget::Mav(m) => m == self.mav,
        };
        if !for_us || self.seen.contains(&cmd.request_id) {
            return (vec![], None);
        }
        self.seen.push_back(cmd.request_id);
        while self.seen.len() > SEEN_REQUESTS {
            self.seen.pop_front();
        }
        let ack = |result| MissionOutput::Ack {
            request_id: cmd.request_id,
            result,
        };
        match &cmd.kind {
            CommandKind::RecordStart { session } => (
                vec![],
                Some(DaemonAction::RecordStart {
                    request_id: cmd.request_id,
                    session: session.clone(),
                }),
            ),
            CommandKind::RecordStop => (
                vec![],
                Some(DaemonAction::RecordStop {
                    request_id: cmd.request_id,
                }),
            ),
            CommandKind::ForgetTeammate { mav } => {
                let result = match self.silent_mates.forget(*mav, self.mav, self.safety.limits()) {
                    Ok(()) => {
                        if let Some(f) = &self.formation {
                            lock(f).forget_teammate(*mav);
                        }
                        AckResult::Completed
                    }
                    Err(reason) => AckResult::Rejected { reason },
                };
                (vec![ack(result)], None)
            }
            CommandKind::SetFormation(settings) => {
                let result = match &self.formation {
                    Some(f) => apply_formation(f, settings, self.mav, self.safety.limits()),
                    None => AckResult::Rejected {
                        reason: "mission.follow is not \"formation\" on this MAV".into(),
                    },
                };
                (vec![ack(result)], None)
            }
            _ => (self.mission.on_command(cmd, obs), None),
        }
    }

    pub fn autopilot_result(
        &mut self,
        req: AutopilotRequest,
        result: Result<(), RequestFailure>,
        obs: &Observation,
    ) -> Vec<MissionOutput> {
        self.mission.on_autopilot_result(req, result, obs)
    }
}

/// The operator's alert when the safety layer starts / stops holding for a silent teammate.
fn teammate_silent_alert(silent: bool) -> Alert {
    if silent {
        Alert {
            severity: Severity::Warning,
            code: "safety.teammate_silent".into(),
            text:
                "holding: a teammate last seen airborne is silent (its last position is avoided with a growing margin)"
                    .into(),
        }
    } else {
        Alert {
            severity: Severity::Info,
            code: "safety.teammate_heard".into(),
            text: "every airborne teammate heard again: steering resumed".into(),
        }
    }
}

/// An operator's formation settings onto the running planner (validated first; a refused
/// setting leaves the planner as it was). Separation stays the safety layer's job.
fn apply_formation(
    planner: &Mutex<MpcFormationPlanner>,
    settings: &FormationSettings,
    mav: MavId,
    limits: &crate::safety::Limits,
) -> AckResult {
    let mut params = *lock(planner).params();
    params.radius_m = settings.radius_m;
    params.altitude_above_person_m = settings.altitude_above_person_m;
    params.person_keepout_m = settings.person_keepout_m;
    params.max_horizontal_speed_mps = settings.max_horizontal_speed_mps;
    params.max_vertical_speed_mps = settings.max_vertical_speed_mps;
    // Within the safety layer's limits too (as at start-up), or the plan could not be flown.
    match params
        .check_within_safety(limits)
        .and_then(|()| MpcFormationPlanner::new(params, mav))
    {
        Ok(p) => {
            *lock(planner) = p;
            AckResult::Completed
        }
        Err(e) => AckResult::Rejected { reason: e.to_string() },
    }
}
