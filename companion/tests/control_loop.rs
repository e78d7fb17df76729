//! The control loop driven through `ControlLoop::tick` with data, no processes: every
//! setpoint comes out of the safety layer; formation mode plans and shares; failsafes stop
//! the stream; commands are targeted, de-duplicated and never lost behind a flood; the ground
//! station's silence is apart from teammates'; health budgets alert on their edges.

use std::sync::{Arc, Mutex};

use aircap_companion::config::{FailsafeConfig, FollowMode, MissionConfig, NetworkLostAction};
use aircap_companion::control::health::HealthSample;
use aircap_companion::control::inbox::{ORDINARY_CAPACITY, SAFETY_CAPACITY};
use aircap_companion::control::{
    CommandInbox, ControlLoop, DaemonAction, HealthBudgets, HealthMonitor, LinkWatch, LoopInput,
};
use aircap_companion::formation::{FormationMpcParams, MpcFormationPlanner};
use aircap_companion::mission::{
    AutopilotRequest, CompanionStatus, FixedViewpointPlanner, MissionOutput, MissionSettings, Observation,
    PersonSnapshot, VehicleSnapshot,
};
use aircap_companion::safety::{Fence, Limits};
use aircap_protocol::{
    AckResult, AutopilotFamily, CommandKind, CommandTarget, FlightMode, FormationSettings, MavId, MissionState,
    OperatorCommand, Timestamp,
};

fn settings() -> MissionSettings {
    MissionSettings {
        mission: MissionConfig {
            viewpoint_enu_m: [0.0, -8.0, 8.0],
            follow: FollowMode::FixedViewpoint,
            person_expected_enu_m: [0.0, 0.0, 0.0],
            takeoff_done_frac: 0.95,
            control_rate_hz: 20.0,
            goto_reached_m: 1.0,
            max_person_age_s: 1.0,
            px4_takeoff_verify_s: 6.0,
        },
        failsafe: FailsafeConfig {
            autopilot_link_lost_s: 3.0,
            network_hold_s: Some(5.0),
            network_land_s: Some(20.0),
            network_action: NetworkLostAction::Land,
            person_lost_s: 3.0,
            battery_land_frac: 0.2,
            battery_land_v: 0.0,
            search_yaw_rate_deg_s: 20.0,
            teammate_silent_escalate_s: 30.0,
        },
        limits: Limits {
            fence: Fence::Cylinder { radius_m: 60.0 },
            min_altitude_m: 2.0,
            max_altitude_m: 20.0,
            max_horizontal_speed_mps: 5.0,
            max_vertical_speed_mps: 1.0,
            max_acceleration_mps2: 3.0,
            min_separation_m: 3.0,
            teammate_stale_s: 2.0,
            plan_stale_s: 1.0,
            teammate_max_speed_mps: 13.0,
        },
    }
}

fn vehicle(p: [f64; 3], armed: bool, mode: FlightMode) -> VehicleSnapshot {
    VehicleSnapshot {
        position_enu_m: p,
        velocity_enu_mps: [0.0; 3],
        yaw_ned_rad: 0.0,
        armed,
        mode,
        battery_frac: Some(0.9),
        battery_v: 16.0,
        landed: None,
        custom_mode: 0,
    }
}

struct Rig {
    cl: ControlLoop,
    obs: Observation,
    next_id: u64,
}

impl Rig {
    fn new(formation: bool) -> Self {
        Self::with_settings(settings(), formation)
    }

    fn with_settings(s: MissionSettings, formation: bool) -> Self {
        let f = formation.then(|| {
            Arc::new(Mutex::new(
                MpcFormationPlanner::new(FormationMpcParams::default(), MavId(1)).unwrap(),
            ))
        });
        let cl = ControlLoop::new(
            MavId(1),
            s,
            Box::new(FixedViewpointPlanner {
                viewpoint_enu_m: s.mission.viewpoint_enu_m,
            }),
            f,
        );
        Rig {
            cl,
            obs: Observation {
                now: Timestamp::from_secs_f64(1000.0),
                vehicle: Some(vehicle([0.0, -8.0, 0.0], false, FlightMode::Loiter)),
                autopilot_link_ok: true,
                autopilot_silence_s: Some(0.1),
                autopilot_family: AutopilotFamily::ArduPilot,
                estimator_ok: Some(true),
                ground_silence_s: Some(0.1),
                person: None,
                internal_error: None,
            },
            next_id: 1,
        }
    }

    fn cmd_to(&mut self, target: CommandTarget, kind: CommandKind) -> (Vec<MissionOutput>, Option<DaemonAction>) {
        let id = self.next_id;
        self.next_id += 1;
        let c = OperatorCommand {
            request_id: id,
            target,
            issued: self.obs.now,
            kind,
        };
        self.cl.command(&c, &self.obs)
    }

    fn cmd(&mut self, kind: CommandKind) -> Vec<MissionOutput> {
        self.cmd_to(CommandTarget::AllMavs, kind).0
    }

    /// Through the takeoff with the autopilot accepting everything, to Holding at 8 m.
    fn airborne(&mut self) {
        self.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
        self.obs.vehicle = Some(vehicle([0.0, -8.0, 0.0], false, FlightMode::Guided));
        self.cl.autopilot_result(AutopilotRequest::SetGuided, Ok(()), &self.obs);
        self.obs.vehicle = Some(vehicle([0.0, -8.0, 0.0], true, FlightMode::Guided));
        self.cl.autopilot_result(AutopilotRequest::Arm, Ok(()), &self.obs);
        self.cl
            .autopilot_result(AutopilotRequest::Takeoff { altitude_m: 8.0 }, Ok(()), &self.obs);
        self.obs.vehicle = Some(vehicle([0.0, -8.0, 8.0], true, FlightMode::Guided));
        self.obs.now = self.obs.now.plus_secs(4.0);
        self.cl.tick(&self.obs, &LoopInput::default());
        assert_eq!(self.cl.state(), MissionState::Holding);
    }

    /// One tick; the vehicle flies exactly to the safe setpoint (perfect tracking).
    fn step(&mut self, input: &LoopInput) -> aircap_companion::control::LoopOutput {
        self.obs.now = self.obs.now.plus_secs(0.05);
        // The rig runs one clock: the receipt clock reads the same seconds.
        let input = LoopInput {
            receipt_now_s: self.obs.now.as_secs_f64(),
            ..input.clone()
        };
        let out = self.cl.tick(&self.obs, &input);
        if let (Some(sp), Some(v)) = (out.setpoint, self.obs.vehicle.as_mut()) {
            for k in 0..3 {
                v.velocity_enu_mps[k] = (sp.position_enu_m[k] - v.position_enu_m[k]) / 0.05;
            }
            v.position_enu_m = sp.position_enu_m;
        }
        out
    }
}

#[test]
fn setpoints_come_out_of_the_safety_layer_and_stop_when_not_steering() {
    let mut r = Rig::new(false);
    // On the ground nothing streams.
    let out = r.step(&LoopInput::default());
    assert_eq!(out.setpoint, None);
    assert_eq!(out.status, CompanionStatus::Standby);
    r.airborne();
    // A goto 40 m away: the stream moves at most at the speed limit per tick, never jumps.
    r.cmd(CommandKind::GoTo {
        position_enu_m: [40.0, -8.0, 8.0],
        yaw_deg: None,
    });
    let mut last = r.obs.vehicle.unwrap().position_enu_m;
    for _ in 0..40 {
        let out = r.step(&LoopInput::default());
        let sp = out.setpoint.expect("steering: a setpoint every tick");
        let d = ((sp.position_enu_m[0] - last[0]).powi(2) + (sp.position_enu_m[1] - last[1]).powi(2)).sqrt();
        assert!(d <= 5.0 * 0.05 + 1e-9, "moved {d} m in one tick");
        last = sp.position_enu_m;
    }
    // A teammate in the way: separation held whatever the goal.
    let mate = aircap_companion::safety::Teammate::hovering([last[0] + 2.0, last[1], last[2]], r.obs.now);
    let input = LoopInput {
        teammates: vec![mate],
        ..Default::default()
    };
    for _ in 0..40 {
        let out = r.step(&input);
        let sp = out.setpoint.unwrap();
        let d = (0..3)
            .map(|k| (sp.position_enu_m[k] - mate.position_enu_m[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(d >= 3.0 - 1e-6, "separation {d} m");
    }
    // Link lost: the stream stops.
    r.obs.autopilot_link_ok = false;
    r.obs.autopilot_silence_s = Some(3.5);
    let out = r.step(&LoopInput::default());
    assert_eq!(r.cl.state(), MissionState::Failsafe);
    assert_eq!(out.setpoint, None);
    assert_eq!(out.status, CompanionStatus::Critical);
}

#[test]
fn formation_mode_plans_and_shares_its_plan_through_tick() {
    let mut r = Rig::new(true);
    r.airborne();
    let out = r.cmd(CommandKind::Follow);
    assert!(out.contains(&MissionOutput::Ack {
        request_id: 2,
        result: AckResult::Completed
    }));
    let mut plans = 0;
    let mut setpoints = 0;
    for _ in 0..40 {
        r.obs.person = Some(PersonSnapshot {
            position_enu_m: [0.0, 0.0, 0.0],
            velocity_enu_mps: [0.0; 3],
            last_update: r.obs.now,
        });
        let out = r.step(&LoopInput::default());
        setpoints += out.setpoint.is_some() as usize;
        if let Some(p) = out.plan {
            assert_eq!(p.mav, MavId(1));
            assert!(!p.points.is_empty());
            plans += 1;
        }
    }
    assert_eq!(r.cl.state(), MissionState::Following);
    assert_eq!(setpoints, 40);
    assert!(plans >= 10, "a plan shared every other tick while following ({plans})");
    // SetFormation reaches the planner; a bad one is refused and changes nothing.
    let (out, _) = r.cmd_to(
        CommandTarget::AllMavs,
        CommandKind::SetFormation(FormationSettings {
            radius_m: -1.0,
            altitude_above_person_m: 8.0,
            min_separation_m: 3.0,
            person_keepout_m: 3.0,
            max_horizontal_speed_mps: 3.0,
            max_vertical_speed_mps: 0.5,
        }),
    );
    assert!(matches!(
        &out[..],
        [MissionOutput::Ack {
            result: AckResult::Rejected { .. },
            ..
        }]
    ));
}

#[test]
fn commands_are_targeted_and_deduplicated() {
    let mut r = Rig::new(false);
    let (out, _) = r.cmd_to(CommandTarget::Mav(MavId(2)), CommandKind::Takeoff { altitude_m: 8.0 });
    assert!(out.is_empty(), "for another MAV");
    let c = OperatorCommand {
        request_id: 77,
        target: CommandTarget::Mav(MavId(1)),
        issued: r.obs.now,
        kind: CommandKind::RecordStart { session: "s1".into() },
    };
    let (_, action) = r.cl.command(&c, &r.obs);
    assert_eq!(
        action,
        Some(DaemonAction::RecordStart {
            request_id: 77,
            session: "s1".into()
        })
    );
    let (out, action) = r.cl.command(&c, &r.obs);
    assert!(
        out.is_empty() && action.is_none(),
        "the same request id (second key) is ignored"
    );
    let (out, _) = r.cmd_to(
        CommandTarget::AllMavs,
        CommandKind::SetFormation(FormationSettings {
            radius_m: 8.0,
            altitude_above_person_m: 8.0,
            min_separation_m: 3.0,
            person_keepout_m: 3.0,
            max_horizontal_speed_mps: 3.0,
            max_vertical_speed_mps: 0.5,
        }),
    );
    assert!(
        matches!(&out[..], [MissionOutput::Ack { result: AckResult::Rejected { reason }, .. }] if reason.contains("formation"))
    );
}

/// Defect 8: a flood of ordinary commands cannot push a Land out; dropped commands are
/// answered. Before: a 1024 drop-when-full queue then a 64-slot channel, Land droppable.
#[test]
fn a_command_flood_never_drops_a_land() {
    let mut inbox = CommandInbox::new();
    let cmd = |id: u64, kind: CommandKind| OperatorCommand {
        request_id: id,
        target: CommandTarget::AllMavs,
        issued: Timestamp::ZERO,
        kind,
    };
    for id in 0..1000 {
        inbox.push(cmd(id, CommandKind::Hold));
    }
    inbox.push(cmd(5000, CommandKind::Land));
    for id in 1000..2000 {
        inbox.push(cmd(id, CommandKind::Follow));
    }
    inbox.push(cmd(5001, CommandKind::Abort));
    inbox.push(cmd(5001, CommandKind::Abort));
    assert_eq!(inbox.pop().unwrap().request_id, 5000, "Land first");
    assert_eq!(inbox.pop().unwrap().request_id, 5001, "then Abort (once)");
    let dropped = inbox.take_dropped();
    assert_eq!(dropped.len(), 2000 - ORDINARY_CAPACITY);
    assert!(
        dropped
            .iter()
            .all(|(_, r)| matches!(r, AckResult::Rejected { reason } if reason.contains("dropped")))
    );
    assert_eq!(inbox.len(), ORDINARY_CAPACITY);
    assert_eq!(
        inbox.pop().unwrap().request_id,
        2000 - ORDINARY_CAPACITY as u64,
        "the newest kept"
    );
}

/// s4 (flight review s4): without `[command_auth]` the safety lane is bounded too (a flood of
/// distinct Lands cannot grow it without limit), dropped ones are answered, the newest kept,
/// and a repeated request id is still added once. Before: unbounded, O(n) dedup per push.
#[test]
fn s4_the_safety_lane_is_bounded_and_drops_unanswered() {
    let mut inbox = CommandInbox::new();
    let cmd = |id: u64, kind: CommandKind| OperatorCommand {
        request_id: id,
        target: CommandTarget::AllMavs,
        issued: Timestamp::ZERO,
        kind,
    };
    for id in 0..20_000u64 {
        inbox.push(cmd(id, CommandKind::Land));
    }
    assert_eq!(inbox.len(), SAFETY_CAPACITY);
    // Review N8: not answered (an answer ends the ground station's resends of a real Land),
    // counted.
    assert!(inbox.take_dropped().is_empty());
    assert_eq!(inbox.safety_dropped(), (20_000 - SAFETY_CAPACITY) as u64);
    let newest = 20_000 - 1;
    inbox.push(cmd(newest, CommandKind::Land));
    assert_eq!(inbox.len(), SAFETY_CAPACITY, "a repeated id is added once");
    assert_eq!(inbox.pop().unwrap().request_id, (20_000 - SAFETY_CAPACITY) as u64);
    // Popped, its id may come again (a resend after it was served).
    let first = (20_000 - SAFETY_CAPACITY) as u64;
    inbox.push(cmd(first, CommandKind::Abort));
    assert_eq!(inbox.len(), SAFETY_CAPACITY);
}

/// Defect 7: teammates' traffic does not hide a silent ground station.
#[test]
fn teammates_do_not_count_as_the_ground_station() {
    let mut w = LinkWatch::new();
    let t0 = Timestamp::from_secs_f64(10.0);
    assert_eq!(w.ground_silence_s(t0), None);
    w.on_ground(t0);
    for k in 1..=30 {
        w.on_teammate(t0.plus_secs(k as f64));
    }
    let now = t0.plus_secs(30.0);
    assert!((w.ground_silence_s(now).unwrap() - 30.0).abs() < 1e-6);
    assert!(w.teammates_silence_s(now).unwrap() < 1e-6);
    // Through the loop: ground silent 6 s while teammates talk → hold (T1 = 5 s).
    let mut r = Rig::new(false);
    r.airborne();
    r.cmd(CommandKind::Follow);
    r.obs.ground_silence_s = w.ground_silence_s(t0.plus_secs(6.0));
    let out = r.step(&LoopInput::default());
    assert!(
        out.mission
            .iter()
            .any(|o| matches!(o, MissionOutput::Alert(a) if a.code == "failsafe.network_hold"))
    );
}

#[test]
fn health_budgets_alert_on_their_edges() {
    let b = HealthBudgets::default();
    let mut m = HealthMonitor::new();
    let bad = HealthSample {
        detector_hz: Some(2.0),
        data_age_s: Some(1.3),
        frames_captured: 30,
        frames_recorded: 20,
        frames_recorder_dropped: 10,
        frames_detector_skipped: 25,
        loop_overruns: 5,
    };
    let a = m.check(&b, &bad, true);
    let codes: Vec<_> = a.iter().map(|a| a.code.as_str()).collect();
    assert_eq!(
        codes,
        vec![
            "health.detector_rate",
            "health.data_age",
            "health.recorder_drops",
            "health.loop_overruns"
        ]
    );
    assert!(m.check(&b, &bad, true).is_empty(), "once per episode");
    let good = HealthSample {
        detector_hz: Some(10.0),
        data_age_s: Some(0.2),
        frames_captured: 30,
        frames_recorded: 30,
        ..Default::default()
    };
    let a = m.check(&b, &good, true);
    assert_eq!(a.len(), 4);
    assert!(a.iter().all(|a| a.code.ends_with("_ok")));
    assert!(!m.any_missed());
}

/// A teammate last seen airborne falls silent: the safety layer holds (its reference stops),
/// the operator gets an alert on the edge, and another when it is heard again. A disarmed
/// (landed) teammate's silence is no reason to hold.
#[test]
fn a_silent_teammate_holds_the_stream_and_alerts_the_operator() {
    use aircap_companion::safety::{Intervention, Teammate};
    let mut r = Rig::new(false);
    r.airborne();
    r.cmd(CommandKind::GoTo {
        position_enu_m: [40.0, -8.0, 8.0],
        yaw_deg: None,
    });
    let heard = r.obs.now;
    let mate = Teammate::hovering([-20.0, 10.0, 8.0], heard);
    let input = LoopInput {
        teammates: vec![mate],
        ..Default::default()
    };
    let alerts = |out: &aircap_companion::control::LoopOutput| -> Vec<String> {
        out.mission
            .iter()
            .filter_map(|o| match o {
                MissionOutput::Alert(a) => Some(a.code.clone()),
                _ => None,
            })
            .collect()
    };
    let stale_s = settings().limits.teammate_stale_s;
    let mut raised = 0;
    let mut last_speed = f64::NAN;
    for k in 0..120 {
        let out = r.step(&input);
        let age = r.obs.now.seconds_since(heard);
        let silent = out.interventions.contains(&Intervention::TeammateSilent);
        assert_eq!(silent, age > stale_s, "tick {k}, age {age} s: {:?}", out.interventions);
        raised += alerts(&out).iter().filter(|c| *c == "safety.teammate_silent").count();
        let v = out.setpoint.unwrap().velocity_enu_mps;
        last_speed = v[0].hypot(v[1]);
    }
    assert_eq!(raised, 1, "one alert on the edge");
    assert!(last_speed < 1e-9, "held: still moving at {last_speed} m/s");
    // Heard again: steering resumes, with an alert saying so.
    let fresh = LoopInput {
        teammates: vec![Teammate::hovering(mate.position_enu_m, r.obs.now.plus_secs(0.05))],
        ..Default::default()
    };
    let out = r.step(&fresh);
    assert!(!out.interventions.contains(&Intervention::TeammateSilent));
    assert_eq!(alerts(&out), vec!["safety.teammate_heard".to_string()]);
    // A landed (disarmed) teammate's silence does not hold.
    let landed = LoopInput {
        teammates: vec![Teammate {
            airborne: false,
            filtered: false,
            ..Teammate::hovering(mate.position_enu_m, heard)
        }],
        ..Default::default()
    };
    let out = r.step(&landed);
    assert!(
        !out.interventions.contains(&Intervention::TeammateSilent),
        "{:?}",
        out.interventions
    );
}

fn alert_codes(out: &[MissionOutput]) -> Vec<String> {
    out.iter()
        .filter_map(|o| match o {
            MissionOutput::Alert(a) => Some(a.code.clone()),
            _ => None,
        })
        .collect()
}

/// A rig holding in GoTo with an armed teammate that fell silent at `silent_at` (its last
/// state received then), 20 m away horizontally, or 4 m straight below when `below`.
fn rig_with_a_silent_teammate(escalate_s: f64, below: bool) -> (Rig, aircap_companion::safety::Teammate) {
    use aircap_companion::safety::Teammate;
    let mut s = settings();
    s.failsafe.teammate_silent_escalate_s = escalate_s;
    let mut r = Rig::with_settings(s, false);
    r.airborne();
    let own = r.obs.vehicle.unwrap().position_enu_m;
    let p = if below {
        [own[0], own[1], own[2] - 4.0]
    } else {
        [own[0] - 20.0, own[1] + 10.0, own[2]]
    };
    let mate = Teammate {
        mav: Some(MavId(2)),
        ..Teammate::hovering(p, r.obs.now)
    };
    (r, mate)
}

/// Review s7 m1 / s9 Q2: after `failsafe.teammate_silent_escalate_s` of holding for a silent
/// teammate, a Critical alert to the operator, repeated every 30 s; the MAV keeps holding
/// (no autonomous LAND: it could not check its descent column against every teammate).
#[test]
fn a_long_hold_on_a_silent_teammate_escalates_to_the_operator_and_keeps_holding() {
    let (mut r, mate) = rig_with_a_silent_teammate(5.0, false);
    let input = LoopInput {
        teammates: vec![mate],
        ..Default::default()
    };
    let mut critical_at = Vec::new();
    for k in 0..800 {
        let out = r.step(&input);
        let t = 0.05 * (k + 1) as f64;
        if alert_codes(&out.mission).contains(&"safety.teammate_silent_escalated".to_string()) {
            critical_at.push(t);
        }
        assert!(
            !out.mission.contains(&MissionOutput::Autopilot(AutopilotRequest::Land)),
            "no LAND"
        );
        assert!(out.setpoint.is_some(), "holding: the stream goes on");
    }
    // Silent after teammate_stale_s (2 s), held for 5 s: the alert at ≈ 7 s, again 30 s later.
    assert_eq!(critical_at.len(), 2, "{critical_at:?}");
    assert!((6.9..7.3).contains(&critical_at[0]), "{critical_at:?}");
    assert!((critical_at[1] - critical_at[0] - 30.0).abs() < 0.11, "{critical_at:?}");
    assert_eq!(r.cl.state(), MissionState::Holding);
}

/// Review s7 m1 / s9 Q1: the operator's "forget MAV 2" (refused while it is heard or for an
/// unknown MAV) ends the hold but keeps a static keep-out around where it may hover; a newer
/// state from it counts again.
#[test]
fn the_operator_can_forget_a_silent_teammate_until_it_is_heard_again() {
    use aircap_companion::safety::{Intervention, Teammate};
    let (mut r, _) = rig_with_a_silent_teammate(600.0, false);
    // The teammate 2 m from us, heard now.
    let own = r.obs.vehicle.unwrap().position_enu_m;
    let heard_at = r.obs.now.plus_secs(0.05);
    let mate = Teammate {
        mav: Some(MavId(2)),
        ..Teammate::hovering([own[0] + 2.0, own[1], own[2]], heard_at)
    };
    let input = LoopInput {
        teammates: vec![mate],
        ..Default::default()
    };
    r.step(&input);
    let forget = |r: &mut Rig, mav: u16| r.cmd(CommandKind::ForgetTeammate { mav: MavId(mav) });
    let rejected = |out: &[MissionOutput]| {
        matches!(
            out,
            [MissionOutput::Ack {
                result: AckResult::Rejected { .. },
                ..
            }]
        )
    };
    assert!(rejected(&forget(&mut r, 2)), "heard: not forgotten");
    assert!(rejected(&forget(&mut r, 3)), "never heard");
    assert!(rejected(&forget(&mut r, 1)), "this MAV");
    for _ in 0..60 {
        r.step(&input);
    }
    let out = r.step(&input);
    assert!(out.interventions.contains(&Intervention::TeammateSilent));
    let out = forget(&mut r, 2);
    assert!(
        matches!(
            &out[..],
            [MissionOutput::Ack {
                result: AckResult::Completed,
                ..
            }]
        ),
        "{out:?}"
    );
    // Forgotten: no hold, but a GoTo through its last position keeps the separation.
    r.cmd(CommandKind::GoTo {
        position_enu_m: [own[0] + 2.0, own[1], own[2]],
        yaw_deg: None,
    });
    let mut closest = f64::INFINITY;
    for _ in 0..80 {
        let out = r.step(&input);
        assert!(!out.interventions.contains(&Intervention::TeammateSilent));
        let p = out.setpoint.unwrap().position_enu_m;
        closest = closest.min(
            (0..3)
                .map(|k| (p[k] - mate.position_enu_m[k]).powi(2))
                .sum::<f64>()
                .sqrt(),
        );
    }
    assert!(
        closest >= 3.0 - 1e-6,
        "came within {closest} m of the forgotten teammate"
    );
    // Heard again (a newer state): kept clear of again, with an alert.
    let back = LoopInput {
        teammates: vec![Teammate {
            mav: Some(MavId(2)),
            ..Teammate::hovering(mate.position_enu_m, r.obs.now.plus_secs(0.05))
        }],
        ..Default::default()
    };
    let out = r.step(&back);
    assert!(alert_codes(&out.mission).contains(&"safety.teammate_back".to_string()));
    let p = out.setpoint.unwrap().position_enu_m;
    let d = (0..3)
        .map(|k| (p[k] - mate.position_enu_m[k]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(d >= 3.0 - 1e-6, "{d} m from the teammate heard again");
}
