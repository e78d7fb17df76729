//! Operator commands (Record*/SetFormation are the daemon's, not the mission's).

use aircap_protocol::{AckResult, CommandKind, MissionState, OperatorCommand};

use super::machine::{FailsafeCause, LANDED_DISARM_S, Mission, Pending, PendingKind, airborne, steering};
use super::types::{AutopilotRequest, LandedState, MissionOutput, Observation};

impl Mission {
    /// Whether the operator may put us in control now: airborne and steering, handed over
    /// to a pilot, or holding on an internal error (not in a link/estimator failsafe).
    fn may_steer(&self) -> bool {
        steering(self.state)
            || self.state == MissionState::PilotControl
            || self.state == MissionState::Failsafe && self.cause == Some(FailsafeCause::Internal)
    }

    pub fn on_command(&mut self, cmd: &OperatorCommand, obs: &Observation) -> Vec<MissionOutput> {
        let obs = &self.judged(obs);
        let mut out = Vec::new();
        let id = cmd.request_id;
        let reject = |reason: &str| MissionOutput::Ack {
            request_id: id,
            result: AckResult::Rejected { reason: reason.into() },
        };
        let ack = |result: AckResult| MissionOutput::Ack { request_id: id, result };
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
                } else if let Some(v) = obs
                    .vehicle
                    .filter(|v| v.armed && v.landed != Some(LandedState::OnGround))
                {
                    // S4: it may be in the air (a companion restarted in flight, a takeoff
                    // judged failed while it climbed): never a takeoff sequence over it.
                    out.push(reject(&format!(
                        "the vehicle is armed and not known to be on the ground (landed state {:?})",
                        v.landed
                    )));
                } else if self.disarms_in_flight > 0 {
                    // S6: the disarm's confirmation would meet the new takeoff.
                    out.push(reject("a disarm is still in flight; try again in a few seconds"));
                } else if obs.estimator_ok == Some(false) {
                    out.push(reject("the autopilot's estimator does not trust the position"));
                } else if self.takeoff.is_some() {
                    out.push(reject("a takeoff is already in progress"));
                } else {
                    out.push(ack(AckResult::Accepted));
                    self.pending = Some(Pending {
                        request_id: id,
                        kind: PendingKind::Takeoff,
                    });
                    self.start_takeoff(obs, *altitude_m, &mut out);
                }
            }
            CommandKind::Follow => {
                if let Some(e) = &obs.internal_error {
                    out.push(reject(&format!("cannot follow while an internal error lasts: {e}")));
                } else if self.may_steer() && self.cause.is_none() && !self.battery_failsafe {
                    out.push(ack(AckResult::Accepted));
                    if matches!(
                        self.pending,
                        Some(Pending {
                            kind: PendingKind::GoTo { .. },
                            ..
                        })
                    ) {
                        self.supersede("follow", &mut out);
                    }
                    self.start_search(None, obs, &mut out);
                    self.engage(obs.vehicle.as_ref(), obs.now, &mut out);
                    self.update_follow(obs, &mut out);
                    out.push(ack(AckResult::Completed));
                } else {
                    out.push(reject(&format!(
                        "follow needs to be airborne with our control possible, state is {s:?}"
                    )));
                }
            }
            CommandKind::Hold => {
                // Hold also stops a landing/RTL, except one forced by the battery.
                let holdable = self.may_steer()
                    || matches!(s, MissionState::Landing | MissionState::ReturningToLaunch) && !self.battery_failsafe;
                if holdable && self.cause.is_none_or(|c| c == FailsafeCause::Internal) {
                    // N9: a LAND/RTL the autopilot (its radio/battery failsafe) or a pilot
                    // chose does not come back once left, as with a GCS mode change on
                    // ArduPilot/PX4: allowed (the operator's call; our battery and ground-link
                    // failsafes still apply), said as Critical.
                    let theirs = matches!(s, MissionState::Landing | MissionState::ReturningToLaunch)
                        && self.land.is_some_and(|l| !l.ours);
                    self.supersede("hold", &mut out);
                    out.push(ack(AckResult::Accepted));
                    if theirs {
                        out.push(super::machine::alert(
                            aircap_protocol::Severity::Critical,
                            "mission.autopilot_landing_stopped",
                            format!(
                                "hold stops a {s:?} the autopilot or a pilot chose; it will not re-trigger by itself"
                            ),
                        ));
                    }
                    // Flying on with a known internal error is the operator's call.
                    self.internal_acked = obs.internal_error.clone();
                    self.hold_here(obs.vehicle.as_ref());
                    self.go(MissionState::Holding, "operator hold", &mut out);
                    self.engage(obs.vehicle.as_ref(), obs.now, &mut out);
                    out.push(ack(AckResult::Completed));
                } else {
                    out.push(reject(&format!(
                        "hold needs to be airborne with a link and a trusted position, state is {s:?}"
                    )));
                }
            }
            CommandKind::Land | CommandKind::Abort => {
                let what = if matches!(cmd.kind, CommandKind::Abort) {
                    "abort"
                } else {
                    "land"
                };
                let v = obs.vehicle.as_ref();
                let flying = self.may_be_flying(v);
                let armed_on_ground = v.is_some_and(|v| v.armed && v.landed == Some(LandedState::OnGround));
                if matches!(cmd.kind, CommandKind::Abort)
                    && airborne(s)
                    && armed_on_ground
                    && self.on_ground_for(obs.now, LANDED_DISARM_S)
                {
                    // S4: landed but still armed (PX4 COM_DISARM_LAND ≤ 0, a lost disarm, a
                    // pilot who landed in a position mode: N5): the autopilot says ON_GROUND
                    // for ≥ 2 s, so a disarm is safe (and it refuses one in the air anyway).
                    // Completed once the vehicle disarms.
                    self.supersede(what, &mut out);
                    if steering(s) || s == MissionState::TakingOff {
                        // Not streaming on the ground; `Landing` (no order) shows the disarm.
                        self.go(MissionState::Landing, "abort: on the ground", &mut out);
                    }
                    out.push(ack(AckResult::Accepted));
                    self.pending = Some(Pending {
                        request_id: id,
                        kind: PendingKind::Land,
                    });
                    self.send_disarm(&mut out);
                } else if !flying && (s == MissionState::Armed || self.takeoff.is_some() || armed_on_ground) {
                    // On the ground in the takeoff sequence (no NAV_TAKEOFF out, no climb):
                    // stop it and disarm; an arm still in flight is cancelled by the shell's
                    // disarm, a late one is disarmed again (disarm watch), and a disarm the
                    // vehicle keeps refusing becomes a LAND.
                    self.supersede(what, &mut out);
                    out.push(ack(AckResult::Accepted));
                    self.disarm_and_watch(obs.now, &mut out);
                    self.go(MissionState::Idle, what, &mut out);
                    out.push(ack(AckResult::Completed));
                } else if flying {
                    // Armed and not known landed (also during an unconfirmed takeoff, or
                    // while we believed Idle): LAND, never a plain disarm in the air.
                    self.supersede(what, &mut out);
                    out.push(ack(AckResult::Accepted));
                    self.pending = Some(Pending {
                        request_id: id,
                        kind: PendingKind::Land,
                    });
                    if !airborne(s) {
                        self.takeoff_since = obs.now;
                    }
                    self.disarm_watch = None;
                    self.hold_here(v);
                    self.go(MissionState::Landing, what, &mut out);
                    self.order_land(AutopilotRequest::Land, obs.now, &mut out);
                } else {
                    out.push(reject(&format!("not flying (state {s:?}, vehicle disarmed)")));
                }
            }
            CommandKind::ReturnToLaunch => {
                if self.may_be_flying(obs.vehicle.as_ref()) {
                    self.supersede("rtl", &mut out);
                    out.push(ack(AckResult::Accepted));
                    self.pending = Some(Pending {
                        request_id: id,
                        kind: PendingKind::Rtl,
                    });
                    if !airborne(s) {
                        self.takeoff_since = obs.now;
                    }
                    self.disarm_watch = None;
                    self.hold_here(obs.vehicle.as_ref());
                    self.go(MissionState::ReturningToLaunch, "operator rtl", &mut out);
                    self.order_land(AutopilotRequest::ReturnToLaunch, obs.now, &mut out);
                } else {
                    out.push(reject(&format!("not flying (state {s:?}, vehicle disarmed)")));
                }
            }
            CommandKind::GoTo {
                position_enu_m,
                yaw_deg,
            } => {
                let target = *position_enu_m;
                if !(self.may_steer() && self.cause.is_none_or(|c| c == FailsafeCause::Internal))
                    || self.battery_failsafe
                {
                    out.push(reject(&format!(
                        "goto needs to be airborne with our control possible, state is {s:?}"
                    )));
                } else if !target.iter().all(|x| x.is_finite()) || !yaw_deg.is_none_or(f64::is_finite) {
                    out.push(reject("goto target or yaw not finite"));
                } else if !self.settings.limits.contains(&target) {
                    out.push(reject(&format!(
                        "goto target {target:?} m is outside the geofence or altitude limits"
                    )));
                } else if let Some(v) = obs.vehicle {
                    self.supersede("goto", &mut out);
                    out.push(ack(AckResult::Accepted));
                    self.internal_acked = obs.internal_error.clone();
                    self.hold_point = Some(target);
                    self.hold_yaw_ned_rad = yaw_deg.map_or(v.yaw_ned_rad, f64::to_radians);
                    // Generous: half the speed limit, plus time to turn and settle.
                    let d = (0..3)
                        .map(|k| (target[k] - v.position_enu_m[k]).powi(2))
                        .sum::<f64>()
                        .sqrt();
                    let budget_s = d / (0.5 * self.settings.limits.max_horizontal_speed_mps.max(0.1)) + 20.0;
                    self.pending = Some(Pending {
                        request_id: id,
                        kind: PendingKind::GoTo {
                            target_enu_m: target,
                            deadline: obs.now.plus_secs(budget_s),
                        },
                    });
                    self.go(MissionState::Holding, "operator goto", &mut out);
                    self.engage(Some(&v), obs.now, &mut out);
                    if d <= self.settings.mission.goto_reached_m {
                        self.finish_pending(AckResult::Completed, &mut out);
                    }
                } else {
                    out.push(reject("no vehicle state yet"));
                }
            }
            CommandKind::RecordStart { .. }
            | CommandKind::RecordStop
            | CommandKind::SetFormation(_)
            | CommandKind::ForgetTeammate { .. } => {
                out.push(reject("not a mission command (handled by the daemon)"));
            }
        }
        out
    }
}
