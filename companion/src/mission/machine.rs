//! States: Idle → Armed → TakingOff → Holding ⇄ Searching ⇄ Following → Landing → Landed,
//! plus ReturningToLaunch and Failsafe (see [`MissionState`]).
//!
//! Takeoff runs as a sequence of autopilot requests (guided mode, arm, takeoff), one at a
//! time: the shell executes each [`AutopilotRequest`] and reports back through
//! [`Mission::on_autopilot_result`]. Failsafes are evaluated on every [`Observation`].

use aircap_protocol::{AckResult, Alert, CommandKind, FlightMode, MissionState, OperatorCommand, Severity, Timestamp};

use crate::config::{FailsafeConfig, MissionConfig, NetworkLostAction};
use crate::safety::{Limits, Setpoint};

use super::planner::{Planner, PlannerContext, yaw_toward};

/// How stale the armed flag may be (ArduPilot/PX4 heartbeats come at ≈ 1 Hz).
pub const DISARM_GRACE_S: f64 = 3.0;

/// What the mission needs of the vehicle state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleSnapshot {
    pub position_enu_m: [f64; 3],
    pub velocity_enu_mps: [f64; 3],
    pub yaw_ned_rad: f64,
    pub armed: bool,
    pub mode: FlightMode,
    pub battery_frac: Option<f64>,
    pub battery_v: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PersonSnapshot {
    pub position_enu_m: [f64; 3],
    pub velocity_enu_mps: [f64; 3],
    /// Time of the last accepted measurement behind the estimate.
    pub last_update: Timestamp,
}

/// Everything the machine observes at one tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    pub now: Timestamp,
    pub vehicle: Option<VehicleSnapshot>,
    pub autopilot_link_ok: bool,
    /// Seconds since anything was heard from the ground station or a teammate; `None` when
    /// nothing ever was (the network failsafe arms once something has been heard).
    pub network_silence_s: Option<f64>,
    pub person: Option<PersonSnapshot>,
    /// A fatal error in another part of the daemon (e.g. perception died).
    pub internal_error: Option<String>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AutopilotRequest {
    SetGuided,
    Arm,
    Disarm,
    Takeoff { altitude_m: f64 },
    Land,
    ReturnToLaunch,
}

#[derive(Debug, Clone, PartialEq)]
pub enum MissionOutput {
    Ack {
        request_id: u64,
        result: AckResult,
    },
    Autopilot(AutopilotRequest),
    Alert(Alert),
    /// The state changed (for logs and heartbeats).
    Transition {
        from: MissionState,
        to: MissionState,
        why: String,
    },
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionSettings {
    pub mission: MissionConfig,
    pub failsafe: FailsafeConfig,
    pub limits: Limits,
}

/// A command whose Completed/Failed ack is still due.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pending {
    request_id: u64,
    kind: PendingKind,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum PendingKind {
    Takeoff {
        altitude_m: f64,
    },
    Land,
    Rtl,
    /// Completes when the vehicle is within `goto_reached_m` of the target.
    GoTo {
        target_enu_m: [f64; 3],
    },
}

/// Which stage of the takeoff sequence awaits an autopilot result.
#[derive(Debug, Clone, Copy, PartialEq)]
enum TakeoffStage {
    Guided,
    Arm,
    Takeoff,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum NetStage {
    Ok,
    Holding,
    Landing,
}

pub struct Mission {
    settings: MissionSettings,
    planner: Box<dyn Planner>,
    state: MissionState,
    pending: Option<Pending>,
    takeoff_stage: Option<TakeoffStage>,
    takeoff_start_alt_m: f64,
    /// When the autopilot accepted the takeoff (armed-flag grace period starts).
    takeoff_since: Timestamp,
    hold_point: Option<[f64; 3]>,
    hold_yaw_ned_rad: f64,
    /// While searching: where (None = the planner's viewpoint) and since when (yaw sweep).
    search_anchor: Option<[f64; 3]>,
    search_since: Timestamp,
    search_yaw0_ned_rad: f64,
    net_stage: NetStage,
    link_failsafe: bool,
    battery_failsafe: bool,
    internal_failsafe: bool,
    last_now: Timestamp,
}

fn alert(severity: Severity, code: &str, text: impl Into<String>) -> MissionOutput {
    MissionOutput::Alert(Alert {
        severity,
        code: code.to_string(),
        text: text.into(),
    })
}

fn airborne(s: MissionState) -> bool {
    matches!(
        s,
        MissionState::TakingOff
            | MissionState::Searching
            | MissionState::Following
            | MissionState::Holding
            | MissionState::Landing
            | MissionState::ReturningToLaunch
            | MissionState::Failsafe
    )
}

impl Mission {
    pub fn new(settings: MissionSettings, planner: Box<dyn Planner>) -> Self {
        Mission {
            settings,
            planner,
            state: MissionState::Idle,
            pending: None,
            takeoff_stage: None,
            takeoff_start_alt_m: 0.0,
            takeoff_since: Timestamp::ZERO,
            hold_point: None,
            hold_yaw_ned_rad: 0.0,
            search_anchor: None,
            search_since: Timestamp::ZERO,
            search_yaw0_ned_rad: 0.0,
            net_stage: NetStage::Ok,
            link_failsafe: false,
            battery_failsafe: false,
            internal_failsafe: false,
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

    /// Whether the companion, not the autopilot, is steering (setpoints must stream).
    pub fn wants_setpoints(&self) -> bool {
        matches!(
            self.state,
            MissionState::Holding | MissionState::Searching | MissionState::Following
        ) || (self.state == MissionState::Failsafe && !self.link_failsafe && self.hold_point.is_some())
    }

    fn go(&mut self, to: MissionState, why: &str, out: &mut Vec<MissionOutput>) {
        if self.state != to {
            out.push(MissionOutput::Transition {
                from: self.state,
                to,
                why: why.to_string(),
            });
            tracing::info!(from = ?self.state, to = ?to, why, "mission transition");
            self.state = to;
        }
    }

    fn finish_pending(&mut self, result: AckResult, out: &mut Vec<MissionOutput>) {
        if let Some(p) = self.pending.take() {
            out.push(MissionOutput::Ack {
                request_id: p.request_id,
                result,
            });
        }
    }

    /// Supersede an unfinished command (its ack says why).
    fn supersede(&mut self, by: &str, out: &mut Vec<MissionOutput>) {
        self.takeoff_stage = None;
        self.finish_pending(
            AckResult::Failed {
                reason: format!("superseded by {by}"),
            },
            out,
        );
    }

    fn hold_here(&mut self, obs_vehicle: Option<&VehicleSnapshot>) {
        if let Some(v) = obs_vehicle {
            self.hold_point = Some(v.position_enu_m);
            self.hold_yaw_ned_rad = v.yaw_ned_rad;
        }
    }

    /// Handle an operator command (Record*/SetFormation are the daemon's, not the mission's).
    pub fn on_command(&mut self, cmd: &OperatorCommand, obs: &Observation) -> Vec<MissionOutput> {
        let mut out = Vec::new();
        let id = cmd.request_id;
        let reject = |reason: &str| MissionOutput::Ack {
            request_id: id,
            result: AckResult::Rejected { reason: reason.into() },
        };
        let s = self.state;
        match &cmd.kind {
            CommandKind::Takeoff { altitude_m } => {
                let l = &self.settings.limits;
                if !matches!(s, MissionState::Idle | MissionState::Landed) {
                    out.push(reject(&format!("takeoff needs Idle or Landed, state is {s:?}")));
                } else if !altitude_m.is_finite() || *altitude_m < l.min_altitude_m || *altitude_m > l.max_altitude_m {
                    out.push(reject(&format!(
                        "takeoff altitude {altitude_m} m outside the limits {}..{} m",
                        l.min_altitude_m, l.max_altitude_m
                    )));
                } else if !obs.autopilot_link_ok || obs.vehicle.is_none() {
                    out.push(reject("no autopilot link / vehicle state yet"));
                } else if self.takeoff_stage.is_some() {
                    out.push(reject("a takeoff is already in progress"));
                } else {
                    out.push(MissionOutput::Ack {
                        request_id: id,
                        result: AckResult::Accepted,
                    });
                    self.pending = Some(Pending {
                        request_id: id,
                        kind: PendingKind::Takeoff {
                            altitude_m: *altitude_m,
                        },
                    });
                    self.takeoff_start_alt_m = obs.vehicle.map(|v| v.position_enu_m[2]).unwrap_or(0.0);
                    self.takeoff_stage = Some(TakeoffStage::Guided);
                    out.push(MissionOutput::Autopilot(AutopilotRequest::SetGuided));
                }
            }
            CommandKind::Follow => {
                if matches!(
                    s,
                    MissionState::Holding | MissionState::Searching | MissionState::Following
                ) || (s == MissionState::Failsafe && !self.link_failsafe && !self.battery_failsafe)
                {
                    out.push(MissionOutput::Ack {
                        request_id: id,
                        result: AckResult::Accepted,
                    });
                    if matches!(
                        self.pending,
                        Some(Pending {
                            kind: PendingKind::GoTo { .. },
                            ..
                        })
                    ) {
                        self.supersede("follow", &mut out);
                    }
                    self.internal_failsafe = false;
                    self.start_search(None, obs, &mut out);
                    if obs.vehicle.is_some_and(|v| v.mode != FlightMode::Guided) {
                        out.push(MissionOutput::Autopilot(AutopilotRequest::SetGuided));
                    }
                    self.update_follow(obs, &mut out);
                    out.push(MissionOutput::Ack {
                        request_id: id,
                        result: AckResult::Completed,
                    });
                } else {
                    out.push(reject(&format!(
                        "follow needs to be airborne under our control, state is {s:?}"
                    )));
                }
            }
            CommandKind::Hold => {
                if matches!(
                    s,
                    MissionState::Holding
                        | MissionState::Searching
                        | MissionState::Following
                        | MissionState::Landing
                        | MissionState::ReturningToLaunch
                        | MissionState::Failsafe
                ) && !self.link_failsafe
                {
                    self.supersede("hold", &mut out);
                    out.push(MissionOutput::Ack {
                        request_id: id,
                        result: AckResult::Accepted,
                    });
                    self.hold_here(obs.vehicle.as_ref());
                    self.go(MissionState::Holding, "operator hold", &mut out);
                    if obs.vehicle.is_some_and(|v| v.mode != FlightMode::Guided) {
                        out.push(MissionOutput::Autopilot(AutopilotRequest::SetGuided));
                    }
                    out.push(MissionOutput::Ack {
                        request_id: id,
                        result: AckResult::Completed,
                    });
                } else {
                    out.push(reject(&format!(
                        "hold needs to be airborne with a link, state is {s:?}"
                    )));
                }
            }
            CommandKind::Land | CommandKind::Abort => {
                let what = if matches!(cmd.kind, CommandKind::Abort) {
                    "abort"
                } else {
                    "land"
                };
                if airborne(s) || (s == MissionState::Armed) {
                    self.supersede(what, &mut out);
                    out.push(MissionOutput::Ack {
                        request_id: id,
                        result: AckResult::Accepted,
                    });
                    if s == MissionState::Armed {
                        out.push(MissionOutput::Autopilot(AutopilotRequest::Disarm));
                        self.go(MissionState::Idle, what, &mut out);
                        out.push(MissionOutput::Ack {
                            request_id: id,
                            result: AckResult::Completed,
                        });
                    } else {
                        self.pending = Some(Pending {
                            request_id: id,
                            kind: PendingKind::Land,
                        });
                        out.push(MissionOutput::Autopilot(AutopilotRequest::Land));
                        self.go(MissionState::Landing, what, &mut out);
                    }
                } else if self.takeoff_stage.is_some() {
                    // Still on the ground in the takeoff sequence: stop it.
                    self.supersede(what, &mut out);
                    out.push(MissionOutput::Ack {
                        request_id: id,
                        result: AckResult::Accepted,
                    });
                    out.push(MissionOutput::Autopilot(AutopilotRequest::Disarm));
                    out.push(MissionOutput::Ack {
                        request_id: id,
                        result: AckResult::Completed,
                    });
                } else {
                    out.push(reject(&format!("not flying (state {s:?})")));
                }
            }
            CommandKind::ReturnToLaunch => {
                if airborne(s) {
                    self.supersede("rtl", &mut out);
                    out.push(MissionOutput::Ack {
                        request_id: id,
                        result: AckResult::Accepted,
                    });
                    self.pending = Some(Pending {
                        request_id: id,
                        kind: PendingKind::Rtl,
                    });
                    out.push(MissionOutput::Autopilot(AutopilotRequest::ReturnToLaunch));
                    self.go(MissionState::ReturningToLaunch, "operator rtl", &mut out);
                } else {
                    out.push(reject(&format!("not flying (state {s:?})")));
                }
            }
            CommandKind::GoTo {
                position_enu_m,
                yaw_deg,
            } => {
                let steering = matches!(
                    s,
                    MissionState::Holding | MissionState::Searching | MissionState::Following
                ) || (s == MissionState::Failsafe && !self.link_failsafe && !self.battery_failsafe);
                let target = *position_enu_m;
                if !steering {
                    out.push(reject(&format!(
                        "goto needs to be airborne under our control, state is {s:?}"
                    )));
                } else if !target.iter().all(|x| x.is_finite()) || !yaw_deg.is_none_or(f64::is_finite) {
                    out.push(reject("goto target or yaw not finite"));
                } else if !self.settings.limits.contains(&target) {
                    out.push(reject(&format!(
                        "goto target {target:?} m is outside the geofence or altitude limits"
                    )));
                } else if let Some(v) = obs.vehicle {
                    self.supersede("goto", &mut out);
                    out.push(MissionOutput::Ack {
                        request_id: id,
                        result: AckResult::Accepted,
                    });
                    self.internal_failsafe = false;
                    self.hold_point = Some(target);
                    self.hold_yaw_ned_rad = yaw_deg.map_or(v.yaw_ned_rad, f64::to_radians);
                    self.pending = Some(Pending {
                        request_id: id,
                        kind: PendingKind::GoTo { target_enu_m: target },
                    });
                    self.go(MissionState::Holding, "operator goto", &mut out);
                    if v.mode != FlightMode::Guided {
                        out.push(MissionOutput::Autopilot(AutopilotRequest::SetGuided));
                    }
                    self.check_goto_reached(&v, &mut out);
                } else {
                    out.push(reject("no vehicle state yet"));
                }
            }
            CommandKind::RecordStart { .. } | CommandKind::RecordStop | CommandKind::SetFormation(_) => {
                out.push(reject("not a mission command (handled by the daemon)"));
            }
        }
        out
    }

    /// The shell finished an autopilot request.
    pub fn on_autopilot_result(
        &mut self,
        req: AutopilotRequest,
        result: Result<(), String>,
        obs: &Observation,
    ) -> Vec<MissionOutput> {
        let mut out = Vec::new();
        match (self.takeoff_stage, req, result) {
            (Some(TakeoffStage::Guided), AutopilotRequest::SetGuided, Ok(())) => {
                self.takeoff_stage = Some(TakeoffStage::Arm);
                out.push(MissionOutput::Autopilot(AutopilotRequest::Arm));
            }
            (Some(TakeoffStage::Arm), AutopilotRequest::Arm, Ok(())) => {
                self.go(MissionState::Armed, "armed", &mut out);
                self.takeoff_stage = Some(TakeoffStage::Takeoff);
                let alt = match self.pending {
                    Some(Pending {
                        kind: PendingKind::Takeoff { altitude_m },
                        ..
                    }) => altitude_m,
                    _ => self.settings.limits.min_altitude_m,
                };
                out.push(MissionOutput::Autopilot(AutopilotRequest::Takeoff { altitude_m: alt }));
            }
            (Some(TakeoffStage::Takeoff), AutopilotRequest::Takeoff { .. }, Ok(())) => {
                self.takeoff_stage = None;
                self.takeoff_since = obs.now;
                self.go(MissionState::TakingOff, "takeoff accepted by the autopilot", &mut out);
            }
            (Some(stage), r, Err(e)) if stage_matches(stage, r) => {
                self.takeoff_stage = None;
                self.finish_pending(
                    AckResult::Failed {
                        reason: format!("{r:?}: {e}"),
                    },
                    &mut out,
                );
                out.push(alert(
                    Severity::Warning,
                    "mission.takeoff_failed",
                    format!("{r:?}: {e}"),
                ));
                if stage != TakeoffStage::Guided && obs.vehicle.is_some_and(|v| v.armed) {
                    out.push(MissionOutput::Autopilot(AutopilotRequest::Disarm));
                }
                self.go(MissionState::Idle, "takeoff failed", &mut out);
            }
            (_, AutopilotRequest::Land | AutopilotRequest::ReturnToLaunch, Err(e)) => {
                // The autopilot refused: keep asking on the next ticks is the shell's job;
                // surface it loudly.
                out.push(alert(
                    Severity::Critical,
                    "mission.land_refused",
                    format!("{req:?}: {e}"),
                ));
            }
            (_, r, Err(e)) => out.push(alert(
                Severity::Warning,
                "autopilot.request_failed",
                format!("{r:?}: {e}"),
            )),
            _ => {}
        }
        out
    }

    /// Complete a pending GoTo once the vehicle holds at (near) its target.
    fn check_goto_reached(&mut self, v: &VehicleSnapshot, out: &mut Vec<MissionOutput>) {
        if let Some(Pending {
            kind: PendingKind::GoTo { target_enu_m },
            ..
        }) = self.pending
            && self.state == MissionState::Holding
            && self.hold_point == Some(target_enu_m)
        {
            let d = (0..3)
                .map(|k| (target_enu_m[k] - v.position_enu_m[k]).powi(2))
                .sum::<f64>()
                .sqrt();
            if d <= self.settings.mission.goto_reached_m {
                self.finish_pending(AckResult::Completed, out);
            }
        }
    }

    fn start_search(&mut self, anchor: Option<[f64; 3]>, obs: &Observation, out: &mut Vec<MissionOutput>) {
        self.search_anchor = anchor;
        self.search_since = obs.now;
        self.search_yaw0_ned_rad = obs.vehicle.map(|v| v.yaw_ned_rad).unwrap_or(0.0);
        self.go(
            MissionState::Searching,
            if anchor.is_some() { "person lost" } else { "follow" },
            out,
        );
    }

    fn person_fresh(&self, obs: &Observation) -> Option<PersonSnapshot> {
        obs.person
            .filter(|p| obs.now.seconds_since(p.last_update) < self.settings.failsafe.person_lost_s)
    }

    fn update_follow(&mut self, obs: &Observation, out: &mut Vec<MissionOutput>) {
        let fresh = self.person_fresh(obs);
        match (self.state, fresh) {
            (MissionState::Searching, Some(_)) => self.go(MissionState::Following, "person found", out),
            (MissionState::Following, None) => {
                let here = obs.vehicle.map(|v| v.position_enu_m);
                out.push(alert(
                    Severity::Warning,
                    "failsafe.person_lost",
                    "no person estimate: holding and searching",
                ));
                self.start_search(here, obs, out);
            }
            _ => {}
        }
    }

    /// One tick: failsafes and progress of the current state.
    pub fn on_tick(&mut self, obs: &Observation) -> Vec<MissionOutput> {
        let mut out = Vec::new();
        self.last_now = obs.now;
        let f = self.settings.failsafe;

        // Autopilot link: nothing can be commanded; the autopilot's own failsafe flies.
        if !obs.autopilot_link_ok {
            if !self.link_failsafe && airborne(self.state) {
                self.link_failsafe = true;
                out.push(alert(
                    Severity::Critical,
                    "failsafe.autopilot_link",
                    "autopilot link lost",
                ));
                self.go(MissionState::Failsafe, "autopilot link lost", &mut out);
            }
            return out;
        }
        if self.link_failsafe {
            self.link_failsafe = false;
            out.push(alert(
                Severity::Warning,
                "failsafe.autopilot_link_restored",
                "autopilot link back: holding",
            ));
            match obs.vehicle {
                Some(v) if v.armed && v.mode == FlightMode::Land => {
                    self.go(MissionState::Landing, "link back, landing", &mut out)
                }
                Some(v) if v.armed && v.mode == FlightMode::Rtl => {
                    self.go(MissionState::ReturningToLaunch, "link back, rtl", &mut out)
                }
                Some(v) if v.armed => {
                    self.hold_here(Some(&v));
                    self.go(MissionState::Holding, "link back", &mut out);
                    if v.mode != FlightMode::Guided {
                        out.push(MissionOutput::Autopilot(AutopilotRequest::SetGuided));
                    }
                }
                _ => self.go(MissionState::Landed, "link back, disarmed", &mut out),
            }
        }
        let Some(v) = obs.vehicle else { return out };

        // Landed detection: disarmed after flying.
        if airborne(self.state)
            && self.state != MissionState::TakingOff
            && !v.armed
            && obs.now.seconds_since(self.takeoff_since) > DISARM_GRACE_S
        {
            self.finish_pending(AckResult::Completed, &mut out);
            self.go(MissionState::Landed, "disarmed", &mut out);
            self.net_stage = NetStage::Ok;
            self.battery_failsafe = false;
            return out;
        }
        if self.state == MissionState::TakingOff {
            // The armed flag comes with the autopilot's HEARTBEAT (≈ 1 Hz): a disarmed
            // reading right after takeoff may predate the arming.
            if !v.armed && obs.now.seconds_since(self.takeoff_since) > DISARM_GRACE_S {
                self.finish_pending(
                    AckResult::Failed {
                        reason: "disarmed during takeoff".into(),
                    },
                    &mut out,
                );
                self.go(MissionState::Idle, "disarmed during takeoff", &mut out);
                return out;
            }
            if let Some(Pending {
                kind: PendingKind::Takeoff { altitude_m },
                ..
            }) = self.pending
                && v.position_enu_m[2] - self.takeoff_start_alt_m
                    >= self.settings.mission.takeoff_done_frac * altitude_m
            {
                self.finish_pending(AckResult::Completed, &mut out);
                self.hold_here(Some(&v));
                self.go(MissionState::Holding, "takeoff altitude reached", &mut out);
                if v.mode != FlightMode::Guided {
                    out.push(MissionOutput::Autopilot(AutopilotRequest::SetGuided));
                }
            }
        }

        // Low battery → land (once).
        let low = v.battery_frac.is_some_and(|b| b <= f.battery_land_frac)
            || (f.battery_land_v > 0.0 && v.battery_v > 0.0 && v.battery_v <= f.battery_land_v);
        if low && !self.battery_failsafe && airborne(self.state) && self.state != MissionState::Landing {
            self.battery_failsafe = true;
            self.supersede("low battery", &mut out);
            out.push(alert(Severity::Critical, "failsafe.battery", "battery low: landing"));
            out.push(MissionOutput::Autopilot(AutopilotRequest::Land));
            self.go(MissionState::Landing, "low battery", &mut out);
        }

        // Network: T₁ → hold, T₂ → land / RTL; counts only while we steer or hold.
        if let Some(silence) = obs.network_silence_s {
            let steering = matches!(
                self.state,
                MissionState::Holding | MissionState::Searching | MissionState::Following
            );
            if silence
                < f.network_hold_s
                    .unwrap_or(f64::INFINITY)
                    .min(f.network_land_s.unwrap_or(f64::INFINITY))
            {
                if self.net_stage != NetStage::Ok {
                    out.push(alert(Severity::Info, "failsafe.network_restored", "network back"));
                }
                self.net_stage = NetStage::Ok;
            } else if f.network_land_s.is_some_and(|t2| silence >= t2)
                && self.net_stage != NetStage::Landing
                && (steering || self.state == MissionState::Failsafe)
            {
                self.net_stage = NetStage::Landing;
                self.supersede("network lost", &mut out);
                let (req, st) = match f.network_action {
                    NetworkLostAction::Land => (AutopilotRequest::Land, MissionState::Landing),
                    NetworkLostAction::Rtl => (AutopilotRequest::ReturnToLaunch, MissionState::ReturningToLaunch),
                };
                out.push(alert(
                    Severity::Critical,
                    "failsafe.network_land",
                    format!("network silent {silence:.1} s: {req:?}"),
                ));
                out.push(MissionOutput::Autopilot(req));
                self.go(st, "network lost (T2)", &mut out);
            } else if f.network_hold_s.is_some_and(|t1| silence >= t1) && self.net_stage == NetStage::Ok && steering {
                self.net_stage = NetStage::Holding;
                out.push(alert(
                    Severity::Warning,
                    "failsafe.network_hold",
                    format!("network silent {silence:.1} s: holding"),
                ));
                self.hold_here(Some(&v));
                self.go(MissionState::Holding, "network lost (T1)", &mut out);
            }
        }

        // Internal error → hold and report (once per error episode).
        match &obs.internal_error {
            Some(e) if !self.internal_failsafe && airborne(self.state) => {
                self.internal_failsafe = true;
                out.push(alert(Severity::Critical, "failsafe.internal_error", e.clone()));
                if matches!(
                    self.state,
                    MissionState::Holding | MissionState::Searching | MissionState::Following
                ) {
                    self.hold_here(Some(&v));
                    self.go(MissionState::Failsafe, "internal error", &mut out);
                }
            }
            None => self.internal_failsafe = false,
            _ => {}
        }

        // A pilot (or the autopilot's own failsafe) took over: follow, do not fight it.
        if matches!(
            self.state,
            MissionState::Holding | MissionState::Searching | MissionState::Following
        ) {
            match v.mode {
                FlightMode::Land => self.go(MissionState::Landing, "autopilot switched to LAND", &mut out),
                FlightMode::Rtl => self.go(MissionState::ReturningToLaunch, "autopilot switched to RTL", &mut out),
                _ => {}
            }
        }

        if matches!(self.state, MissionState::Searching | MissionState::Following) && self.net_stage == NetStage::Ok {
            self.update_follow(obs, &mut out);
        }
        self.check_goto_reached(&v, &mut out);
        out
    }

    /// The setpoint to steer by now (before the safety layer); `None` when the autopilot
    /// flies by itself (takeoff, landing, RTL) or nothing is known.
    pub fn desired_setpoint(&mut self, obs: &Observation) -> Option<Setpoint> {
        if !self.wants_setpoints() {
            return None;
        }
        let v = obs.vehicle?;
        match self.state {
            MissionState::Holding | MissionState::Failsafe => {
                let p = self.hold_point.unwrap_or(v.position_enu_m);
                Some(Setpoint {
                    position_enu_m: p,
                    velocity_enu_mps: [0.0; 3],
                    yaw_ned_rad: self.hold_yaw_ned_rad,
                })
            }
            MissionState::Searching => {
                let rate = self.settings.failsafe.search_yaw_rate_deg_s.to_radians();
                let yaw = self.search_yaw0_ned_rad + rate * obs.now.seconds_since(self.search_since).max(0.0);
                let position = match self.search_anchor {
                    Some(p) => p,
                    None => {
                        let ctx = PlannerContext {
                            vehicle: &v,
                            person: None,
                            person_expected_enu_m: self.settings.mission.person_expected_enu_m,
                        };
                        self.planner
                            .desired(&ctx)
                            .map(|s| s.position_enu_m)
                            .unwrap_or(v.position_enu_m)
                    }
                };
                // Until close to the search point, face the expected area; then sweep.
                let far = (0..3)
                    .map(|k| (position[k] - v.position_enu_m[k]).powi(2))
                    .sum::<f64>()
                    .sqrt()
                    > 2.0;
                let yaw = if far && self.search_anchor.is_none() {
                    yaw_toward(&v.position_enu_m, &self.settings.mission.person_expected_enu_m).unwrap_or(yaw)
                } else {
                    yaw
                };
                if far {
                    // The sweep starts once there.
                    self.search_since = obs.now;
                    self.search_yaw0_ned_rad = yaw;
                }
                Some(Setpoint {
                    position_enu_m: position,
                    velocity_enu_mps: [0.0; 3],
                    yaw_ned_rad: yaw,
                })
            }
            MissionState::Following => {
                let person = self.person_fresh(obs);
                let ctx = PlannerContext {
                    vehicle: &v,
                    person: person.as_ref(),
                    person_expected_enu_m: self.settings.mission.person_expected_enu_m,
                };
                self.planner.desired(&ctx)
            }
            _ => None,
        }
    }
}

fn stage_matches(stage: TakeoffStage, req: AutopilotRequest) -> bool {
    matches!(
        (stage, req),
        (TakeoffStage::Guided, AutopilotRequest::SetGuided)
            | (TakeoffStage::Arm, AutopilotRequest::Arm)
            | (TakeoffStage::Takeoff, AutopilotRequest::Takeoff { .. })
    )
}
