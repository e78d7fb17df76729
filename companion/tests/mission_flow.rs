//! The mission state machine driven with data: commands, autopilot results, observations.

use aircap_companion::config::{FailsafeConfig, MissionConfig, NetworkLostAction};
use aircap_companion::mission::{
    AutopilotRequest, CompanionStatus, FixedViewpointPlanner, LandedState, Mission, MissionOutput, MissionSettings,
    Observation, PersonSnapshot, RequestFailure, VehicleSnapshot,
};
use aircap_companion::safety::{Fence, Limits};
use aircap_protocol::{
    AckResult, AutopilotFamily, CommandKind, CommandTarget, FlightMode, MissionState, OperatorCommand, Timestamp,
};

fn settings(action: NetworkLostAction) -> MissionSettings {
    MissionSettings {
        mission: MissionConfig {
            viewpoint_enu_m: [0.0, -8.0, 8.0],
            follow: aircap_companion::config::FollowMode::FixedViewpoint,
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
            network_action: action,
            person_lost_s: 3.0,
            battery_land_frac: 0.2,
            battery_land_v: 0.0,
            search_yaw_rate_deg_s: 20.0,
            teammate_silent_escalate_s: 30.0,
        },
        limits: Limits {
            fence: Fence::Cylinder { radius_m: 40.0 },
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

struct Sim {
    m: Mission,
    obs: Observation,
    out: Vec<MissionOutput>,
    next_id: u64,
}

fn vehicle(z: f64, armed: bool, mode: FlightMode) -> VehicleSnapshot {
    VehicleSnapshot {
        position_enu_m: [0.0, -8.0, z],
        velocity_enu_mps: [0.0; 3],
        yaw_ned_rad: 0.0,
        armed,
        mode,
        custom_mode: FILL_CUSTOM_MODE,
        battery_frac: Some(0.9),
        battery_v: 16.0,
        landed: None,
    }
}

/// `custom_mode` to be filled from `mode` and the family (the family's real numbers).
const FILL_CUSTOM_MODE: u32 = u32::MAX;

fn custom_mode_of(family: AutopilotFamily, mode: FlightMode) -> u32 {
    use aircap_companion::autopilot::family::{copter, px4};
    match (family, mode) {
        (AutopilotFamily::Px4, FlightMode::Auto) => px4::custom_mode(px4::MAIN_AUTO, px4::SUB_AUTO_TAKEOFF),
        (AutopilotFamily::Px4, FlightMode::Loiter) => px4::custom_mode(px4::MAIN_AUTO, px4::SUB_AUTO_LOITER),
        (AutopilotFamily::Px4, FlightMode::Guided) => px4::custom_mode(px4::MAIN_OFFBOARD, 0),
        (AutopilotFamily::Px4, FlightMode::Land) => px4::custom_mode(px4::MAIN_AUTO, px4::SUB_AUTO_LAND),
        (AutopilotFamily::Px4, FlightMode::Rtl) => px4::custom_mode(px4::MAIN_AUTO, px4::SUB_AUTO_RTL),
        (AutopilotFamily::Px4, _) => px4::custom_mode(px4::MAIN_STABILIZED, 0),
        (_, FlightMode::Guided) => copter::GUIDED,
        (_, FlightMode::Loiter) => copter::LOITER,
        (_, FlightMode::Land) => copter::LAND,
        (_, FlightMode::Rtl) => copter::RTL,
        (_, FlightMode::Auto) => copter::AUTO,
        (_, FlightMode::AltHold) => copter::ALT_HOLD,
        (_, _) => copter::STABILIZE,
    }
}

impl Sim {
    fn new(action: NetworkLostAction) -> Self {
        Self::with_settings(settings(action))
    }
    fn with_settings(s: MissionSettings) -> Self {
        let m = Mission::new(
            s,
            Box::new(FixedViewpointPlanner {
                viewpoint_enu_m: s.mission.viewpoint_enu_m,
            }),
        );
        let obs = Observation {
            now: Timestamp::from_secs_f64(100.0),
            vehicle: Some(vehicle(0.0, false, FlightMode::Loiter)),
            autopilot_link_ok: true,
            autopilot_silence_s: Some(0.1),
            autopilot_family: AutopilotFamily::ArduPilot,
            estimator_ok: Some(true),
            ground_silence_s: Some(0.1),
            person: None,
            internal_error: None,
        };
        Sim {
            m,
            obs,
            out: vec![],
            next_id: 1,
        }
    }
    fn fill(&mut self) {
        let family = self.obs.autopilot_family;
        if let Some(v) = self.obs.vehicle.as_mut()
            && v.custom_mode == FILL_CUSTOM_MODE
        {
            v.custom_mode = custom_mode_of(family, v.mode);
        }
    }
    fn cmd(&mut self, kind: CommandKind) -> u64 {
        self.fill();
        let id = self.next_id;
        self.next_id += 1;
        let c = OperatorCommand {
            request_id: id,
            target: CommandTarget::AllMavs,
            issued: self.obs.now,
            kind,
        };
        self.out = self.m.on_command(&c, &self.obs);
        id
    }
    fn ap(&mut self, req: AutopilotRequest, r: Result<(), RequestFailure>) {
        self.fill();
        self.out = self.m.on_autopilot_result(req, r, &self.obs);
    }
    fn tick(&mut self, dt_s: f64) {
        self.fill();
        self.obs.now = self.obs.now.plus_secs(dt_s);
        self.out = self.m.on_tick(&self.obs);
    }
    fn acks(&self, id: u64) -> Vec<AckResult> {
        self.out
            .iter()
            .filter_map(|o| match o {
                MissionOutput::Ack { request_id, result } if *request_id == id => Some(result.clone()),
                _ => None,
            })
            .collect()
    }
    fn requests(&self) -> Vec<AutopilotRequest> {
        self.out
            .iter()
            .filter_map(|o| {
                if let MissionOutput::Autopilot(r) = o {
                    Some(*r)
                } else {
                    None
                }
            })
            .collect()
    }
    fn alert_codes(&self) -> Vec<String> {
        self.out
            .iter()
            .filter_map(|o| {
                if let MissionOutput::Alert(a) = o {
                    Some(a.code.clone())
                } else {
                    None
                }
            })
            .collect()
    }

    /// Take off to 8 m and end up Holding.
    fn airborne(&mut self) {
        let id = self.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
        assert_eq!(self.acks(id), vec![AckResult::Accepted]);
        assert_eq!(self.requests(), vec![AutopilotRequest::SetGuided]);
        self.obs.vehicle = Some(vehicle(0.0, false, FlightMode::Guided));
        self.ap(AutopilotRequest::SetGuided, Ok(()));
        assert_eq!(self.requests(), vec![AutopilotRequest::Arm]);
        self.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Guided));
        self.ap(AutopilotRequest::Arm, Ok(()));
        assert_eq!(self.m.state(), MissionState::Armed);
        assert_eq!(self.requests(), vec![AutopilotRequest::Takeoff { altitude_m: 8.0 }]);
        self.ap(AutopilotRequest::Takeoff { altitude_m: 8.0 }, Ok(()));
        assert_eq!(self.m.state(), MissionState::TakingOff);
        assert!(!self.m.wants_setpoints(), "the autopilot climbs by itself");
        // A stale "disarmed" right after takeoff (heartbeats are slow) is not a failure.
        self.obs.vehicle = Some(vehicle(0.2, false, FlightMode::Guided));
        self.tick(0.05);
        assert_eq!(self.m.state(), MissionState::TakingOff);
        self.obs.vehicle = Some(vehicle(5.0, true, FlightMode::Guided));
        self.tick(3.0);
        assert_eq!(self.m.state(), MissionState::TakingOff);
        self.obs.vehicle = Some(vehicle(7.7, true, FlightMode::Guided));
        self.tick(0.05);
        assert_eq!(self.m.state(), MissionState::Holding);
        assert_eq!(self.acks(id), vec![AckResult::Completed]);
        assert!(self.m.wants_setpoints());
    }
}

#[test]
fn takeoff_follow_lose_person_land() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    let hold = s.m.desired_setpoint(&s.obs).unwrap();
    assert_eq!(hold.position_enu_m, [0.0, -8.0, 7.7]);

    // A second takeoff while flying is refused with a reason.
    let id = s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    assert!(matches!(&s.acks(id)[..], [AckResult::Rejected { reason }] if reason.contains("Holding")));

    let id = s.cmd(CommandKind::Follow);
    assert_eq!(s.acks(id), vec![AckResult::Accepted, AckResult::Completed]);
    assert_eq!(s.m.state(), MissionState::Searching);
    let sp = s.m.desired_setpoint(&s.obs).unwrap();
    assert_eq!(sp.position_enu_m, [0.0, -8.0, 8.0], "flies to the configured viewpoint");

    // Person found east-north-east: following yaws toward it (NED heading from north).
    s.obs.person = Some(PersonSnapshot {
        position_enu_m: [8.0, 0.0, 0.0],
        velocity_enu_mps: [0.0; 3],
        last_update: s.obs.now,
    });
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Following);
    let sp = s.m.desired_setpoint(&s.obs).unwrap();
    let expected = (8.0f64).atan2(8.0); // ΔE = 8, ΔN = 8 → 45°
    assert!((sp.yaw_ned_rad - expected).abs() < 1e-9, "{}", sp.yaw_ned_rad);

    // No update for T3 = 3 s → hold here and turn to search.
    s.tick(3.1);
    assert_eq!(s.m.state(), MissionState::Searching);
    assert!(s.alert_codes().contains(&"failsafe.person_lost".to_string()));
    let a = s.m.desired_setpoint(&s.obs).unwrap();
    s.obs.now = s.obs.now.plus_secs(1.0);
    let b = s.m.desired_setpoint(&s.obs).unwrap();
    assert_eq!(a.position_enu_m, [0.0, -8.0, 7.7], "holds where the person was lost");
    assert!(
        (b.yaw_ned_rad - a.yaw_ned_rad - 20f64.to_radians()).abs() < 1e-9,
        "yaw sweeps at the search rate"
    );

    let id = s.cmd(CommandKind::Land);
    assert_eq!(s.acks(id), vec![AckResult::Accepted]);
    assert_eq!(s.requests(), vec![AutopilotRequest::Land]);
    assert_eq!(s.m.state(), MissionState::Landing);
    s.obs.vehicle = Some(vehicle(0.0, false, FlightMode::Land));
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Landed);
    assert_eq!(s.acks(id), vec![AckResult::Completed]);
}

#[test]
fn network_loss_holds_then_lands_or_rtls() {
    for (action, req, state) in [
        (NetworkLostAction::Land, AutopilotRequest::Land, MissionState::Landing),
        (
            NetworkLostAction::Rtl,
            AutopilotRequest::ReturnToLaunch,
            MissionState::ReturningToLaunch,
        ),
    ] {
        let mut s = Sim::new(action);
        s.airborne();
        s.cmd(CommandKind::Follow);
        s.obs.ground_silence_s = Some(5.5);
        s.tick(0.05);
        assert_eq!(s.m.state(), MissionState::Holding);
        assert!(s.alert_codes().contains(&"failsafe.network_hold".to_string()));
        s.obs.ground_silence_s = Some(20.5);
        s.tick(0.05);
        assert_eq!(s.m.state(), state);
        assert_eq!(s.requests(), vec![req]);
        assert!(s.alert_codes().contains(&"failsafe.network_land".to_string()));
    }
}

#[test]
fn low_battery_lands_once() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    let mut v = s.obs.vehicle.unwrap();
    v.battery_frac = Some(0.15);
    s.obs.vehicle = Some(v);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Landing);
    assert_eq!(s.requests(), vec![AutopilotRequest::Land]);
    s.tick(0.05);
    assert!(s.requests().is_empty(), "land is requested once");
}

#[test]
fn autopilot_link_loss_enters_failsafe_and_holds_when_back() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    s.obs.autopilot_link_ok = false;
    s.obs.autopilot_silence_s = Some(3.2);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Failsafe);
    assert!(!s.m.wants_setpoints(), "nothing to send to a lost link");
    assert!(s.alert_codes().contains(&"failsafe.autopilot_link".to_string()));
    s.obs.autopilot_link_ok = true;
    s.obs.autopilot_silence_s = Some(0.1);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Holding);
}

#[test]
fn internal_error_holds_and_reports() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    s.cmd(CommandKind::Follow);
    s.obs.internal_error = Some("perception thread died".into());
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Failsafe);
    assert!(s.alert_codes().contains(&"failsafe.internal_error".to_string()));
    assert!(s.m.wants_setpoints(), "holds position under our control");
    let sp = s.m.desired_setpoint(&s.obs).unwrap();
    assert_eq!(sp.position_enu_m, [0.0, -8.0, 7.7]);
}

#[test]
fn refused_arming_fails_the_takeoff_with_the_reason() {
    let mut s = Sim::new(NetworkLostAction::Land);
    let id = s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    s.ap(AutopilotRequest::SetGuided, Ok(()));
    s.ap(
        AutopilotRequest::Arm,
        Err(RequestFailure::refused("MAV_RESULT_FAILED after 60 s of retries")),
    );
    assert!(matches!(&s.acks(id)[..], [AckResult::Failed { reason }] if reason.contains("MAV_RESULT_FAILED")));
    assert_eq!(s.m.state(), MissionState::Idle);
    // Out-of-range takeoff altitudes are rejected.
    let id = s.cmd(CommandKind::Takeoff { altitude_m: 50.0 });
    assert!(matches!(&s.acks(id)[..], [AckResult::Rejected { .. }]));
}

#[test]
fn goto_flies_to_target_and_completes_there() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    let target = [10.0, 5.0, 8.0];
    let id = s.cmd(CommandKind::GoTo {
        position_enu_m: target,
        yaw_deg: Some(90.0),
    });
    assert_eq!(s.acks(id), vec![AckResult::Accepted], "not there yet: no Completed");
    assert_eq!(s.m.state(), MissionState::Holding);
    let sp = s.m.desired_setpoint(&s.obs).unwrap();
    assert_eq!(sp.position_enu_m, target);
    assert!((sp.yaw_ned_rad - 90f64.to_radians()).abs() < 1e-12);
    s.tick(0.05);
    assert!(s.acks(id).is_empty());
    let mut v = vehicle(8.0, true, FlightMode::Guided);
    v.position_enu_m = [10.3, 5.2, 7.9];
    s.obs.vehicle = Some(v);
    s.tick(0.05);
    assert_eq!(s.acks(id), vec![AckResult::Completed]);

    // Outside the fence (radius 40 m) or above the ceiling: refused, target unchanged.
    for bad in [[50.0, 0.0, 8.0], [0.0, 0.0, 25.0], [f64::NAN, 0.0, 8.0]] {
        let id = s.cmd(CommandKind::GoTo {
            position_enu_m: bad,
            yaw_deg: None,
        });
        assert!(matches!(&s.acks(id)[..], [AckResult::Rejected { .. }]), "{bad:?}");
    }
    assert_eq!(s.m.desired_setpoint(&s.obs).unwrap().position_enu_m, target);

    // A newer command supersedes an unfinished goto.
    let id = s.cmd(CommandKind::GoTo {
        position_enu_m: [-10.0, 0.0, 8.0],
        yaw_deg: None,
    });
    assert_eq!(s.acks(id), vec![AckResult::Accepted]);
    let follow = s.cmd(CommandKind::Follow);
    assert!(matches!(&s.acks(id)[..], [AckResult::Failed { reason }] if reason.contains("follow")));
    assert_eq!(s.acks(follow), vec![AckResult::Accepted, AckResult::Completed]);
}

#[test]
fn goto_refused_on_the_ground() {
    let mut s = Sim::new(NetworkLostAction::Land);
    let id = s.cmd(CommandKind::GoTo {
        position_enu_m: [0.0, 0.0, 8.0],
        yaw_deg: None,
    });
    assert!(matches!(&s.acks(id)[..], [AckResult::Rejected { reason }] if reason.contains("Idle")));
}

#[test]
fn offset_follow_keeps_the_viewpoint_offset_from_the_moving_person() {
    use aircap_companion::mission::{OffsetFollowPlanner, Planner, PlannerContext};
    let mut p = OffsetFollowPlanner {
        viewpoint_enu_m: [0.0, -8.0, 8.0],
        person_expected_enu_m: [0.0, 0.0, 0.0],
    };
    let v = vehicle(8.0, true, FlightMode::Guided);
    let person = PersonSnapshot {
        position_enu_m: [3.0, 20.0, 0.9],
        velocity_enu_mps: [0.2, 1.1, 0.05],
        last_update: Timestamp::from_secs_f64(100.0),
    };
    let ctx = PlannerContext {
        vehicle: &v,
        person: Some(&person),
        person_expected_enu_m: [0.0, 0.0, 0.0],
    };
    let sp = p.desired(&ctx).unwrap();
    assert_eq!(sp.position_enu_m, [3.0, 12.0, 8.0], "8 m south of the person, at 8 m");
    assert_eq!(sp.velocity_enu_mps, [0.2, 1.1, 0.0], "horizontal feed-forward only");
    let toward = aircap_companion::mission::planner::yaw_toward(&v.position_enu_m, &person.position_enu_m).unwrap();
    assert!((sp.yaw_ned_rad - toward).abs() < 1e-12);
    // No estimate: hold the configured viewpoint.
    let none = PlannerContext { person: None, ..ctx };
    assert_eq!(p.desired(&none).unwrap().position_enu_m, [0.0, -8.0, 8.0]);
}

fn mode_of(s: &Sim) -> FlightMode {
    s.obs.vehicle.unwrap().mode
}

fn set_mode(s: &mut Sim, mode: FlightMode) {
    let mut v = s.obs.vehicle.unwrap();
    v.mode = mode;
    v.custom_mode = FILL_CUSTOM_MODE;
    s.obs.vehicle = Some(v);
}

/// Defect 1: PX4 takes off in MAVSDK's order — arm, NAV_TAKEOFF (AUTO.TAKEOFF), climb — and
/// OFFBOARD is asked for only once the mission holds with setpoints streaming (PX4 refuses
/// it before ≥ 1 s of setpoints). Before: SetGuided first, on the ground, with the mission
/// not steering (so the daemon stopped the stream every tick and OFFBOARD never came).
#[test]
fn px4_takeoff_arms_first_and_asks_offboard_only_while_streaming() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.obs.autopilot_family = AutopilotFamily::Px4;
    let id = s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    assert_eq!(s.acks(id), vec![AckResult::Accepted]);
    assert_eq!(
        s.requests(),
        vec![AutopilotRequest::Arm],
        "PX4 arms in its current mode"
    );
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Loiter));
    s.ap(AutopilotRequest::Arm, Ok(()));
    assert_eq!(s.requests(), vec![AutopilotRequest::Takeoff { altitude_m: 8.0 }]);
    s.ap(AutopilotRequest::Takeoff { altitude_m: 8.0 }, Ok(()));
    assert_eq!(s.m.state(), MissionState::TakingOff);
    assert!(!s.m.wants_setpoints());
    s.obs.vehicle = Some(vehicle(4.0, true, FlightMode::Auto)); // AUTO.TAKEOFF
    s.tick(2.0);
    assert!(s.requests().is_empty());
    s.obs.vehicle = Some(vehicle(7.8, true, FlightMode::Loiter)); // AUTO.LOITER at altitude
    s.tick(2.0);
    assert_eq!(s.m.state(), MissionState::Holding);
    assert_eq!(s.acks(id), vec![AckResult::Completed]);
    assert_eq!(s.requests(), vec![AutopilotRequest::SetGuided]);
    assert!(
        s.m.wants_setpoints(),
        "setpoints stream while OFFBOARD is requested (the link waits for ≥ 1.2 s of them)"
    );
    assert!(s.m.desired_setpoint(&s.obs).is_some());
    // Not yet in OFFBOARD (AUTO.LOITER still): not a pilot takeover, and not asked again early.
    s.tick(1.0);
    assert_eq!(s.m.state(), MissionState::Holding);
    assert!(s.requests().is_empty());
    set_mode(&mut s, FlightMode::Guided);
    s.ap(AutopilotRequest::SetGuided, Ok(()));
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Holding);
    assert!(s.m.wants_setpoints());
}

/// Defect 2: an abort on the ground cancels the takeoff; an arm that still succeeds late is
/// undone, and a vehicle seen armed after the abort is disarmed again. Before: the late
/// success was ignored and the vehicle stayed armed on the ground.
#[test]
fn abort_during_arming_disarms_and_undoes_a_late_arm() {
    let mut s = Sim::new(NetworkLostAction::Land);
    let id = s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    s.obs.vehicle = Some(vehicle(0.0, false, FlightMode::Guided));
    s.ap(AutopilotRequest::SetGuided, Ok(()));
    assert_eq!(s.requests(), vec![AutopilotRequest::Arm]);
    let abort = s.cmd(CommandKind::Abort);
    assert_eq!(s.requests(), vec![AutopilotRequest::Disarm]);
    assert_eq!(s.acks(abort), vec![AckResult::Accepted, AckResult::Completed]);
    assert_eq!(s.m.state(), MissionState::Idle);
    // The arm that was in flight succeeds after all.
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Guided));
    s.ap(AutopilotRequest::Arm, Ok(()));
    assert_eq!(s.requests(), vec![AutopilotRequest::Disarm], "a late arm is undone");
    assert!(s.alert_codes().contains(&"mission.late_arm".to_string()));
    assert_eq!(s.m.state(), MissionState::Idle);
    // Still armed a while later (that disarm was lost): disarmed again, at most once a second
    // and only after the previous disarm's result (s6): the abort's was cancelled by the
    // late-arm disarm (intent epoch), which got no ACK.
    s.ap(AutopilotRequest::Disarm, Err(RequestFailure::superseded("cancelled")));
    s.ap(AutopilotRequest::Disarm, Err(RequestFailure::unknown("no COMMAND_ACK")));
    s.tick(1.1);
    assert_eq!(s.requests(), vec![AutopilotRequest::Disarm]);
    s.tick(0.1);
    assert!(s.requests().is_empty());
    s.obs.vehicle = Some(vehicle(0.0, false, FlightMode::Guided));
    s.tick(1.5);
    assert!(s.requests().is_empty());
    let _ = id;
}

/// Defect 3: a refused or unanswered LAND is asked again until the mode shows LAND, and the
/// vehicle is held by setpoints meanwhile (not left in GUIDED without any). Before: one
/// alert, then nothing.
#[test]
fn refused_land_is_retried_until_the_mode_shows() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    s.cmd(CommandKind::Land);
    assert_eq!(s.requests(), vec![AutopilotRequest::Land]);
    s.ap(
        AutopilotRequest::Land,
        Err(RequestFailure::refused("MAV_RESULT_DENIED")),
    );
    assert!(s.alert_codes().contains(&"mission.land_refused".to_string()));
    assert_eq!(s.m.state(), MissionState::Landing);
    assert!(
        s.m.wants_setpoints(),
        "still in GUIDED: hold, do not leave it without setpoints"
    );
    assert_eq!(s.m.desired_setpoint(&s.obs).unwrap().position_enu_m, [0.0, -8.0, 7.7]);
    s.tick(0.5);
    assert!(s.requests().is_empty(), "not before the retry interval");
    s.tick(0.6);
    assert_eq!(s.requests(), vec![AutopilotRequest::Land], "asked again");
    // Unanswered this time (no ACK): asked again after the confirm time.
    s.ap(AutopilotRequest::Land, Err(RequestFailure::unknown("no COMMAND_ACK")));
    s.tick(1.1);
    assert_eq!(s.requests(), vec![AutopilotRequest::Land]);
    // Accepted, and the heartbeat shows LAND: no more requests, no more setpoints.
    s.ap(AutopilotRequest::Land, Ok(()));
    set_mode(&mut s, FlightMode::Land);
    s.tick(0.05);
    assert!(!s.m.wants_setpoints());
    s.tick(5.0);
    assert!(s.requests().is_empty());
    assert_eq!(mode_of(&s), FlightMode::Land);
}

/// Defect 3 (RTL): an RTL the autopilot keeps refusing becomes a LAND.
#[test]
fn rtl_refused_three_times_lands() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    s.cmd(CommandKind::ReturnToLaunch);
    for _ in 0..3 {
        assert_eq!(s.requests(), vec![AutopilotRequest::ReturnToLaunch]);
        s.ap(AutopilotRequest::ReturnToLaunch, Err(RequestFailure::refused("DENIED")));
        s.tick(1.1);
    }
    assert_eq!(s.requests(), vec![AutopilotRequest::Land]);
    assert_eq!(s.m.state(), MissionState::Landing);
    assert!(s.alert_codes().contains(&"mission.rtl_refused".to_string()));
}

/// Defect 4: an internal error trips once per distinct error; the operator's GoTo flies on
/// with it (no re-trip on the next tick) and completes; Follow is refused while it lasts;
/// once cleared the machine holds. Before: GoTo reset the flag, the next tick tripped
/// again and the GoTo never completed.
#[test]
fn internal_error_goto_completes_and_follow_is_refused() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    s.obs.internal_error = Some("perception: model failed".into());
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Failsafe);
    let target = [2.0, -8.0, 8.0];
    let id = s.cmd(CommandKind::GoTo {
        position_enu_m: target,
        yaw_deg: None,
    });
    assert_eq!(s.acks(id), vec![AckResult::Accepted]);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Holding, "the same error does not trip again");
    let mut v = vehicle(8.0, true, FlightMode::Guided);
    v.position_enu_m = [2.1, -8.0, 7.9];
    s.obs.vehicle = Some(v);
    s.tick(0.05);
    assert_eq!(s.acks(id), vec![AckResult::Completed]);
    let f = s.cmd(CommandKind::Follow);
    assert!(matches!(&s.acks(f)[..], [AckResult::Rejected { reason }] if reason.contains("perception")));
    // A different error trips again.
    s.obs.internal_error = Some("camera: unplugged".into());
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Failsafe);
    assert!(s.alert_codes().contains(&"failsafe.internal_error".to_string()));
    assert_eq!(s.m.companion_status(&s.obs), CompanionStatus::Critical);
    // Cleared: back to holding under our control.
    s.obs.internal_error = None;
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Holding);
    let f = s.cmd(CommandKind::Follow);
    assert_eq!(s.acks(f), vec![AckResult::Accepted, AckResult::Completed]);
}

/// Defect 4: a GoTo the vehicle cannot reach (the safety layer keeps it away) fails after
/// its deadline instead of staying Accepted for ever.
#[test]
fn unreachable_goto_fails_after_its_deadline() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    let id = s.cmd(CommandKind::GoTo {
        position_enu_m: [10.0, 0.0, 8.0],
        yaw_deg: None,
    });
    assert_eq!(s.acks(id), vec![AckResult::Accepted]);
    s.tick(10.0);
    assert!(s.acks(id).is_empty());
    s.tick(30.0);
    assert!(matches!(&s.acks(id)[..], [AckResult::Failed { reason }] if reason.contains("not reached")));
}

/// Defect 5: a mode change by a pilot while we steer hands over; the link coming back with
/// the pilot in LOITER does not take control back; only the operator re-engages. Before:
/// any armed state after a link loss got SetGuided.
#[test]
fn pilot_takeover_hands_over_and_stays_until_the_operator_reengages() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    s.cmd(CommandKind::Follow);
    s.tick(0.05);
    set_mode(&mut s, FlightMode::Loiter);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::PilotControl);
    assert!(s.alert_codes().contains(&"mission.pilot_control".to_string()));
    assert!(s.requests().is_empty(), "no SetGuided: the pilot flies");
    assert!(!s.m.wants_setpoints());
    for _ in 0..10 {
        s.tick(1.0);
        assert!(s.requests().is_empty());
    }
    // Link lost and back, the pilot still in STABILIZE: stays handed over.
    s.obs.autopilot_link_ok = false;
    s.obs.autopilot_silence_s = Some(3.5);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Failsafe);
    s.obs.autopilot_link_ok = true;
    s.obs.autopilot_silence_s = Some(0.2);
    set_mode(&mut s, FlightMode::Stabilize);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::PilotControl);
    assert!(s.requests().is_empty());
    // Low battery while the pilot flies: said loudly, nothing commanded.
    let mut v = s.obs.vehicle.unwrap();
    v.battery_frac = Some(0.1);
    s.obs.vehicle = Some(v);
    s.tick(0.05);
    assert!(s.alert_codes().contains(&"failsafe.battery".to_string()));
    assert!(s.requests().is_empty());
    v.battery_frac = Some(0.9);
    s.obs.vehicle = Some(v);
    // The operator re-engages.
    let id = s.cmd(CommandKind::Hold);
    assert!(s.acks(id).contains(&AckResult::Completed));
    assert_eq!(s.requests(), vec![AutopilotRequest::SetGuided]);
    assert_eq!(s.m.state(), MissionState::Holding);
}

/// Defect 7: the estimator's verdict gates steering; takeoff is refused on a bad estimate.
#[test]
fn a_bad_estimator_stops_steering_and_refuses_takeoff() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.obs.estimator_ok = Some(false);
    let id = s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    assert!(matches!(&s.acks(id)[..], [AckResult::Rejected { reason }] if reason.contains("estimator")));
    s.obs.estimator_ok = Some(true);
    s.airborne();
    s.cmd(CommandKind::Follow);
    s.obs.estimator_ok = Some(false);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Failsafe);
    assert!(!s.m.wants_setpoints(), "no position setpoints on a bad position");
    assert!(s.m.desired_setpoint(&s.obs).is_none());
    assert_eq!(s.m.companion_status(&s.obs), CompanionStatus::Critical);
    s.obs.estimator_ok = Some(true);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Holding);
    assert_eq!(s.m.companion_status(&s.obs), CompanionStatus::Active);
}

/// Defect 9: the first TAKEOFF's ACK was lost; the re-send is answered FAILED (no longer
/// landed) while the vehicle climbs: that is a takeoff, judged by the vehicle's state.
/// Before: the takeoff was reported failed (and the vehicle disarmed) while it climbed.
#[test]
fn takeoff_refused_on_a_resend_but_climbing_is_a_takeoff() {
    let mut s = Sim::new(NetworkLostAction::Land);
    let id = s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    s.obs.vehicle = Some(vehicle(0.0, false, FlightMode::Guided));
    s.ap(AutopilotRequest::SetGuided, Ok(()));
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Guided));
    s.ap(AutopilotRequest::Arm, Ok(()));
    s.ap(
        AutopilotRequest::Takeoff { altitude_m: 8.0 },
        Err(RequestFailure::unknown(
            "MAV_CMD_NAV_TAKEOFF refused: MAV_RESULT_FAILED (answer to a re-send)",
        )),
    );
    assert!(s.acks(id).is_empty(), "not failed on the answer alone");
    assert!(!s.requests().contains(&AutopilotRequest::Disarm));
    s.obs.vehicle = Some(vehicle(1.2, true, FlightMode::Guided));
    s.tick(0.5);
    assert_eq!(s.m.state(), MissionState::TakingOff);
    s.obs.vehicle = Some(vehicle(7.8, true, FlightMode::Guided));
    s.tick(2.0);
    assert_eq!(s.acks(id), vec![AckResult::Completed]);

    // Same answer but the vehicle stays on the ground: failed after the watch window.
    let mut s = Sim::new(NetworkLostAction::Land);
    let id = s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    s.ap(AutopilotRequest::SetGuided, Ok(()));
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Guided));
    s.ap(AutopilotRequest::Arm, Ok(()));
    s.ap(
        AutopilotRequest::Takeoff { altitude_m: 8.0 },
        Err(RequestFailure::unknown("no COMMAND_ACK")),
    );
    s.tick(1.0);
    assert!(s.acks(id).is_empty());
    s.tick(2.5);
    assert!(matches!(&s.acks(id)[..], [AckResult::Failed { .. }]));
    assert_eq!(s.requests(), vec![AutopilotRequest::Disarm]);
}

/// Defect 9 (arm): an arm answered with no ACK but shown armed by the heartbeat proceeds.
#[test]
fn arm_without_an_ack_but_armed_proceeds() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    s.ap(AutopilotRequest::SetGuided, Ok(()));
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Guided));
    s.ap(AutopilotRequest::Arm, Err(RequestFailure::unknown("no COMMAND_ACK")));
    assert_eq!(s.requests(), vec![AutopilotRequest::Takeoff { altitude_m: 8.0 }]);
    assert_eq!(s.m.state(), MissionState::Armed);
}

/// Defect 10: `failsafe.autopilot_link_lost_s` is the link failsafe's time (3 s here):
/// 2 s of silence is not a failsafe, 3.1 s is.
#[test]
fn the_link_failsafe_uses_autopilot_link_lost_s() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    s.obs.autopilot_silence_s = Some(2.0);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Holding);
    s.obs.autopilot_silence_s = Some(3.1);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Failsafe);
    assert!(s.alert_codes().contains(&"failsafe.autopilot_link".to_string()));
}

/// Defect 7: MAV_STATE from the mission: standby on the ground, active in flight, critical
/// in a failsafe.
#[test]
fn companion_status_follows_the_mission() {
    let mut s = Sim::new(NetworkLostAction::Land);
    assert_eq!(s.m.companion_status(&s.obs), CompanionStatus::Standby);
    s.airborne();
    assert_eq!(s.m.companion_status(&s.obs), CompanionStatus::Active);
    s.obs.autopilot_silence_s = Some(5.0);
    s.obs.autopilot_link_ok = false;
    s.tick(0.05);
    assert_eq!(s.m.companion_status(&s.obs), CompanionStatus::Critical);
}

/// Item 3: planners never steer on stale estimates: between `max_person_age_s` and
/// `person_lost_s` the MAV holds where it is; fresh data resumes following.
#[test]
fn a_stale_person_estimate_is_held_on_not_followed() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    s.cmd(CommandKind::Follow);
    let seen = s.obs.now;
    s.obs.person = Some(PersonSnapshot {
        position_enu_m: [8.0, 0.0, 0.0],
        velocity_enu_mps: [1.0, 0.0, 0.0],
        last_update: seen,
    });
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Following);
    // 1.5 s old: too old to steer by (1 s), not lost (3 s).
    s.tick(1.5);
    assert_eq!(s.m.state(), MissionState::Following);
    assert!(s.alert_codes().contains(&"mission.person_stale".to_string()));
    let sp = s.m.desired_setpoint(&s.obs).unwrap();
    assert_eq!(sp.position_enu_m, [0.0, -8.0, 7.7], "holds where it is");
    assert_eq!(sp.velocity_enu_mps, [0.0; 3]);
    // Fresh again.
    s.obs.person.as_mut().unwrap().last_update = s.obs.now;
    s.tick(0.05);
    let sp = s.m.desired_setpoint(&s.obs).unwrap();
    assert_eq!(sp.position_enu_m, [0.0, -8.0, 8.0], "the planner's viewpoint again");
}

/// Up to NAV_TAKEOFF on ArduPilot with its answer lost (the vehicle may be climbing).
fn takeoff_sent_answer_lost(s: &mut Sim) -> u64 {
    let id = s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    s.obs.vehicle = Some(vehicle(0.0, false, FlightMode::Guided));
    s.ap(AutopilotRequest::SetGuided, Ok(()));
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Guided));
    s.ap(AutopilotRequest::Arm, Ok(()));
    assert_eq!(s.m.state(), MissionState::Armed);
    s.ap(
        AutopilotRequest::Takeoff { altitude_m: 8.0 },
        Err(RequestFailure::unknown("no COMMAND_ACK")),
    );
    id
}

/// B2 (flight review): an Abort while a NAV_TAKEOFF's answer is lost (the vehicle may be
/// climbing) lands; it is not a plain disarm (refused in the air) followed by `Idle`.
#[test]
fn abort_during_an_unconfirmed_takeoff_lands_instead_of_disarming() {
    let mut s = Sim::new(NetworkLostAction::Land);
    let takeoff = takeoff_sent_answer_lost(&mut s);
    s.obs.vehicle = Some(vehicle(0.3, true, FlightMode::Guided));
    s.tick(0.2);
    let abort = s.cmd(CommandKind::Abort);
    assert_eq!(s.requests(), vec![AutopilotRequest::Land], "LAND, not DISARM");
    assert_eq!(s.m.state(), MissionState::Landing);
    assert_eq!(s.acks(abort), vec![AckResult::Accepted]);
    assert!(matches!(&s.acks(takeoff)[..], [AckResult::Failed { .. }]));
    // The vehicle lands and disarms: the abort completes.
    s.obs.vehicle = Some(vehicle(0.0, false, FlightMode::Land));
    s.tick(3.5);
    assert_eq!(s.m.state(), MissionState::Landed);
    assert_eq!(s.acks(abort), vec![AckResult::Completed]);
}

/// B2: a disarm refused while the vehicle reports armed (ArduCopter/PX4 refuse it in the
/// air) becomes a LAND; so does a disarm the vehicle keeps ignoring.
#[test]
fn a_refused_disarm_of_an_armed_vehicle_becomes_a_land() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    s.ap(AutopilotRequest::SetGuided, Ok(()));
    s.cmd(CommandKind::Abort);
    assert_eq!(s.requests(), vec![AutopilotRequest::Disarm]);
    assert_eq!(s.m.state(), MissionState::Idle);
    s.obs.vehicle = Some(vehicle(2.0, true, FlightMode::Guided));
    s.ap(
        AutopilotRequest::Disarm,
        Err(RequestFailure::refused("MAV_RESULT_DENIED")),
    );
    assert_eq!(s.requests(), vec![AutopilotRequest::Land]);
    assert_eq!(s.m.state(), MissionState::Landing);
    assert!(s.alert_codes().contains(&"mission.disarm_refused".to_string()));

    // Ignored (no answer) three times while armed: then a LAND too.
    let mut s = Sim::new(NetworkLostAction::Land);
    s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    s.ap(AutopilotRequest::SetGuided, Ok(()));
    s.cmd(CommandKind::Abort);
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Guided));
    // Each disarm's result comes back before the next one goes out (s6).
    let no_ack = || Err(RequestFailure::unknown("no COMMAND_ACK"));
    s.ap(AutopilotRequest::Disarm, no_ack());
    let mut sent = vec![];
    for _ in 0..5 {
        s.tick(1.05);
        let r = s.requests();
        sent.extend(r.iter().copied());
        if r.contains(&AutopilotRequest::Disarm) {
            s.ap(AutopilotRequest::Disarm, no_ack());
        }
    }
    assert_eq!(
        sent,
        vec![
            AutopilotRequest::Disarm,
            AutopilotRequest::Disarm,
            AutopilotRequest::Disarm,
            AutopilotRequest::Land
        ]
    );
    assert_eq!(s.m.state(), MissionState::Landing);
}

/// B2: Land/RTL and the battery and ground-link failsafes act whenever the vehicle is armed
/// and not known landed — also when the mission believes it is `Idle` (a takeoff judged
/// failed while the vehicle climbed). Before: Land/RTL were rejected "not flying" and the
/// failsafes, gated on the mission's own "airborne" belief, were dead.
#[test]
fn land_and_failsafes_act_whenever_the_vehicle_is_armed() {
    let idle_but_flying = || {
        let mut s = Sim::new(NetworkLostAction::Land);
        let id = takeoff_sent_answer_lost(&mut s);
        s.tick(3.5); // no climb seen within the watch window: failed, disarm sent
        assert!(matches!(&s.acks(id)[..], [AckResult::Failed { .. }]));
        assert_eq!(s.m.state(), MissionState::Idle);
        // … but it climbs after all.
        s.obs.vehicle = Some(vehicle(4.0, true, FlightMode::Guided));
        s
    };
    let mut s = idle_but_flying();
    let land = s.cmd(CommandKind::Land);
    assert_eq!(s.acks(land), vec![AckResult::Accepted]);
    assert_eq!(s.requests(), vec![AutopilotRequest::Land]);
    assert_eq!(s.m.state(), MissionState::Landing);

    let mut s = idle_but_flying();
    let rtl = s.cmd(CommandKind::ReturnToLaunch);
    assert_eq!(s.acks(rtl), vec![AckResult::Accepted]);
    assert_eq!(s.requests(), vec![AutopilotRequest::ReturnToLaunch]);

    let mut s = idle_but_flying();
    let mut v = s.obs.vehicle.unwrap();
    v.battery_frac = Some(0.1);
    s.obs.vehicle = Some(v);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Landing);
    assert!(s.requests().contains(&AutopilotRequest::Land));

    let mut s = idle_but_flying();
    s.obs.ground_silence_s = Some(25.0);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Landing);
    assert!(s.requests().contains(&AutopilotRequest::Land));
    assert!(s.alert_codes().contains(&"failsafe.network_land".to_string()));

    // Disarmed on the ground in Idle: still "not flying".
    let mut s = Sim::new(NetworkLostAction::Land);
    let id = s.cmd(CommandKind::Land);
    assert!(matches!(&s.acks(id)[..], [AckResult::Rejected { .. }]));
}

/// B2: a PX4 NAV_TAKEOFF with no clear answer is watched 6 s (spool-up + MPC_TKO_RAMP_T)
/// before the takeoff is failed. Before: 3 s, and a slow PX4 climb was "failed".
#[test]
fn a_px4_takeoff_is_watched_six_seconds_for_its_climb() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.obs.autopilot_family = AutopilotFamily::Px4;
    let id = s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Loiter));
    s.ap(AutopilotRequest::Arm, Ok(()));
    s.ap(
        AutopilotRequest::Takeoff { altitude_m: 8.0 },
        Err(RequestFailure::unknown("no COMMAND_ACK")),
    );
    s.obs.vehicle = Some(vehicle(0.1, true, FlightMode::Auto));
    s.tick(4.5);
    assert!(s.acks(id).is_empty(), "still watched at 4.5 s");
    assert!(!s.requests().contains(&AutopilotRequest::Disarm));
    s.obs.vehicle = Some(vehicle(0.8, true, FlightMode::Auto));
    s.tick(1.0);
    assert_eq!(s.m.state(), MissionState::TakingOff);
    assert!(s.alert_codes().contains(&"mission.judged_by_state".to_string()));
}

/// M1 (flight review): once LAND was obeyed, a pilot's switch to LOITER is a handover (the
/// companion stops ordering LAND); the autopilot's own RTL→LAND is followed.
#[test]
fn a_pilot_mode_switch_after_land_was_obeyed_is_a_handover() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    let id = s.cmd(CommandKind::Land);
    s.ap(AutopilotRequest::Land, Ok(()));
    set_mode(&mut s, FlightMode::Land);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Landing);
    set_mode(&mut s, FlightMode::Loiter);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::PilotControl);
    assert!(matches!(&s.acks(id)[..], [AckResult::Failed { .. }]));
    for _ in 0..10 {
        s.tick(1.0);
        assert!(s.requests().is_empty(), "LAND is not re-sent over the pilot");
    }

    // RTL obeyed, then the autopilot itself lands: still landing, not a handover.
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    s.cmd(CommandKind::ReturnToLaunch);
    s.ap(AutopilotRequest::ReturnToLaunch, Ok(()));
    set_mode(&mut s, FlightMode::Rtl);
    s.tick(0.05);
    set_mode(&mut s, FlightMode::Land);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Landing);
    s.tick(5.0);
    assert!(s.requests().is_empty());
}

/// M3 (flight review): an autopilot-link blip during a battery landing that the vehicle had
/// not yet obeyed keeps the landing: when the link is back the LAND is re-sent. Before: the
/// failsafe erased the order, and the vehicle in GUIDED was held there.
#[test]
fn a_link_blip_during_a_battery_landing_keeps_landing() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    let mut v = s.obs.vehicle.unwrap();
    v.battery_frac = Some(0.1);
    s.obs.vehicle = Some(v);
    s.tick(0.05);
    assert_eq!(s.requests(), vec![AutopilotRequest::Land]);
    s.obs.autopilot_link_ok = false;
    s.obs.autopilot_silence_s = Some(3.5);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Failsafe);
    s.obs.autopilot_link_ok = true;
    s.obs.autopilot_silence_s = Some(0.1);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Landing, "still in GUIDED: landing goes on");
    assert_eq!(s.requests(), vec![AutopilotRequest::Land], "re-sent at once");
    assert!(s.m.wants_setpoints(), "held meanwhile, not left without setpoints");

    // Same with a ground-link (T2) landing and the mode already LAND: no re-send needed.
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    let id = s.cmd(CommandKind::Land);
    s.obs.autopilot_link_ok = false;
    s.obs.autopilot_silence_s = Some(3.5);
    s.tick(0.05);
    assert!(s.acks(id).is_empty(), "the pending Land is not failed by the blip");
    s.obs.autopilot_link_ok = true;
    s.obs.autopilot_silence_s = Some(0.1);
    set_mode(&mut s, FlightMode::Land);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Landing);
    s.obs.vehicle = Some(vehicle(0.0, false, FlightMode::Land));
    s.tick(3.5);
    assert_eq!(s.acks(id), vec![AckResult::Completed]);
}

/// M2 (flight review): PX4 holds in AUTO.LOITER at altitude and OFFBOARD is requested; a
/// pilot switches to POSCTL (also `Loiter`, another raw mode) before it shows: a handover,
/// and no SetGuided is re-sent over the pilot. Before: the request was re-sent after 4 s.
#[test]
fn a_pilot_switch_while_offboard_is_pending_hands_over() {
    use aircap_companion::autopilot::family::px4;
    let mut s = Sim::new(NetworkLostAction::Land);
    s.obs.autopilot_family = AutopilotFamily::Px4;
    s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Loiter));
    s.ap(AutopilotRequest::Arm, Ok(()));
    s.ap(AutopilotRequest::Takeoff { altitude_m: 8.0 }, Ok(()));
    s.obs.vehicle = Some(vehicle(4.0, true, FlightMode::Auto));
    s.tick(2.0);
    // Still in AUTO.TAKEOFF at 95 %: OFFBOARD asked; PX4 then settles in AUTO.LOITER (its own).
    s.obs.vehicle = Some(vehicle(7.8, true, FlightMode::Auto));
    s.tick(2.0);
    assert_eq!(s.requests(), vec![AutopilotRequest::SetGuided]);
    s.obs.vehicle = Some(vehicle(7.8, true, FlightMode::Loiter));
    s.tick(0.5);
    assert_eq!(
        s.m.state(),
        MissionState::Holding,
        "AUTO.TAKEOFF → AUTO.LOITER is PX4's own"
    );
    let mut v = s.obs.vehicle.unwrap();
    v.custom_mode = px4::custom_mode(px4::MAIN_POSCTL, 0);
    s.obs.vehicle = Some(v);
    s.tick(0.1);
    assert_eq!(s.m.state(), MissionState::PilotControl);
    for _ in 0..6 {
        s.tick(1.0);
        assert!(s.requests().is_empty(), "no SetGuided over the pilot's POSCTL");
    }
}

/// M2: the autopilot's own LAND (its failsafe) while our guided request is pending is
/// followed, not answered with another SetGuided.
#[test]
fn an_autopilot_land_while_guided_is_pending_is_followed() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    set_mode(&mut s, FlightMode::Loiter);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::PilotControl);
    s.cmd(CommandKind::Hold);
    assert_eq!(s.requests(), vec![AutopilotRequest::SetGuided]);
    set_mode(&mut s, FlightMode::Land);
    s.tick(0.5);
    assert_eq!(s.m.state(), MissionState::Landing);
    s.tick(5.0);
    assert!(s.requests().is_empty());
}

/// M2: a pilot's mode switch during the climb (ArduPilot GUIDED → LOITER) is a handover; at
/// the takeoff altitude no SetGuided takes the vehicle back. Before: not noticed until
/// `Holding`, which sent SetGuided over the pilot.
#[test]
fn a_pilot_switch_during_the_climb_hands_over() {
    let mut s = Sim::new(NetworkLostAction::Land);
    let id = s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    s.obs.vehicle = Some(vehicle(0.0, false, FlightMode::Guided));
    s.ap(AutopilotRequest::SetGuided, Ok(()));
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Guided));
    s.ap(AutopilotRequest::Arm, Ok(()));
    s.ap(AutopilotRequest::Takeoff { altitude_m: 8.0 }, Ok(()));
    s.obs.vehicle = Some(vehicle(4.0, true, FlightMode::Guided));
    s.tick(1.0);
    assert_eq!(s.m.state(), MissionState::TakingOff);
    s.obs.vehicle = Some(vehicle(4.5, true, FlightMode::Loiter));
    s.tick(0.1);
    assert_eq!(s.m.state(), MissionState::PilotControl);
    assert!(matches!(&s.acks(id)[..], [AckResult::Failed { .. }]));
    s.obs.vehicle = Some(vehicle(7.9, true, FlightMode::Loiter));
    s.tick(1.0);
    assert!(s.requests().is_empty());
}

/// M2: ArduCopter POSHOLD (16) and SMART_RTL (21) are a pilot's position hold and an RTL;
/// BRAKE (17) is not ours.
#[test]
fn arducopter_poshold_brake_and_smart_rtl_are_mapped() {
    use aircap_companion::autopilot::family::{copter, flight_mode};
    let f = AutopilotFamily::ArduPilot;
    assert_eq!(flight_mode(f, copter::POSHOLD), FlightMode::Loiter);
    assert_eq!(flight_mode(f, copter::SMART_RTL), FlightMode::Rtl);
    assert_eq!(flight_mode(f, copter::BRAKE), FlightMode::Other);
    assert_eq!((copter::POSHOLD, copter::BRAKE, copter::SMART_RTL), (16, 17, 21));
}

/// m3 (flight review): PX4 answers OFFBOARD TEMPORARILY_REJECTED (not yet enough
/// setpoints): asked again, not a handover. Before: `PilotControl` at once.
#[test]
fn a_temporarily_rejected_offboard_is_asked_again() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.obs.autopilot_family = AutopilotFamily::Px4;
    s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Loiter));
    s.ap(AutopilotRequest::Arm, Ok(()));
    s.ap(AutopilotRequest::Takeoff { altitude_m: 8.0 }, Ok(()));
    s.obs.vehicle = Some(vehicle(7.8, true, FlightMode::Loiter));
    s.tick(1.0);
    assert_eq!(s.requests(), vec![AutopilotRequest::SetGuided]);
    s.ap(
        AutopilotRequest::SetGuided,
        Err(RequestFailure::transient("MAV_RESULT_TEMPORARILY_REJECTED")),
    );
    assert_eq!(s.m.state(), MissionState::Holding);
    s.tick(4.5);
    assert_eq!(s.requests(), vec![AutopilotRequest::SetGuided], "asked again");
    assert!(s.m.wants_setpoints());
}

/// Review S2 (session 4): Hold during an obeyed LAND. The HEARTBEAT still shows LAND for a
/// while after our SetGuided; that is the mode our request replaces, not the autopilot
/// switching to LAND. Before: the mission "followed the autopilot's LAND" into Landing with no
/// land order while the SetGuided went through — hovering in GUIDED with no setpoints.
#[test]
fn hold_during_an_obeyed_land_waits_for_guided_instead_of_following_the_old_land() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    s.cmd(CommandKind::Land);
    s.ap(AutopilotRequest::Land, Ok(()));
    set_mode(&mut s, FlightMode::Land);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Landing);
    s.cmd(CommandKind::Hold);
    assert_eq!(s.requests(), vec![AutopilotRequest::SetGuided]);
    s.tick(0.5);
    assert_eq!(
        s.m.state(),
        MissionState::Holding,
        "the old LAND in the heartbeat is not followed"
    );
    set_mode(&mut s, FlightMode::Guided);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Holding);
    assert!(
        s.m.wants_setpoints(),
        "holding streams setpoints once GUIDED is confirmed"
    );
    // A real switch to LAND after that (the autopilot's failsafe) is still followed.
    set_mode(&mut s, FlightMode::Land);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Landing);
}

// ---- Session-5 review fixes (docs/flight-review-s4.md): each test failed before its fix. ----

fn landed(s: &mut Sim, l: Option<LandedState>) {
    let mut v = s.obs.vehicle.unwrap();
    v.landed = l;
    s.obs.vehicle = Some(v);
}

fn link_blip(s: &mut Sim, back_in: FlightMode) {
    s.obs.autopilot_link_ok = false;
    s.obs.autopilot_silence_s = Some(3.5);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Failsafe);
    s.obs.autopilot_link_ok = true;
    s.obs.autopilot_silence_s = Some(0.2);
    set_mode(s, back_in);
    s.tick(0.05);
}

/// S3: a LAND the mission *follows* (the autopilot's failsafe, a pilot's switch) is tracked
/// like an ordered one: a later switch to LOITER is a pilot taking over. Before: the mission
/// stayed `Landing` while the pilot flew (battery failsafe skipped, GCS shows "landing").
#[test]
fn s3_a_followed_land_then_a_pilot_switch_is_a_handover() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    s.tick(0.05);
    set_mode(&mut s, FlightMode::Land);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Landing);
    assert!(
        s.requests().is_empty(),
        "the autopilot's LAND is followed, not re-ordered"
    );
    set_mode(&mut s, FlightMode::Loiter);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::PilotControl);
    assert!(s.alert_codes().contains(&"mission.pilot_control".to_string()));
    for _ in 0..5 {
        s.tick(1.0);
        assert!(s.requests().is_empty());
    }
    // The battery failsafe is live again (a pilot flies: said loudly).
    let mut v = s.obs.vehicle.unwrap();
    v.battery_frac = Some(0.1);
    s.obs.vehicle = Some(v);
    s.tick(0.05);
    assert!(s.alert_codes().contains(&"failsafe.battery".to_string()));
}

/// S3: the battery failsafe is skipped only during an obeyed landing. A followed RTL that
/// the pilot then leaves is a handover too.
#[test]
fn s3_a_followed_rtl_then_a_pilot_switch_is_a_handover() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    s.tick(0.05);
    set_mode(&mut s, FlightMode::Rtl);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::ReturningToLaunch);
    set_mode(&mut s, FlightMode::AltHold);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::PilotControl);
}

/// S4: Takeoff is refused while the vehicle is armed unless the autopilot says it is on the
/// ground. Before: accepted in Idle whatever the vehicle did (after a companion restart in
/// flight: SetGuided took the vehicle from the pilot, PX4 climbed `altitude_m` above it).
#[test]
fn s4_takeoff_is_refused_while_armed_unless_known_on_the_ground() {
    for l in [None, Some(LandedState::InAir), Some(LandedState::Landing)] {
        let mut s = Sim::new(NetworkLostAction::Land);
        s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Loiter));
        landed(&mut s, l);
        let id = s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
        assert!(
            matches!(&s.acks(id)[..], [AckResult::Rejected { reason }] if reason.contains("armed")),
            "{l:?}: {:?}",
            s.acks(id)
        );
        assert!(s.requests().is_empty(), "{l:?}");
    }
    let mut s = Sim::new(NetworkLostAction::Land);
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Loiter));
    landed(&mut s, Some(LandedState::OnGround));
    let id = s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    assert_eq!(s.acks(id), vec![AckResult::Accepted], "armed on the ground: fine");
}

/// S4: the first snapshot shows the vehicle armed and in the air (a companion restarted in
/// flight): a pilot (or the autopilot) flies; the mission says so and the failsafes act.
/// Before: `Idle`.
#[test]
fn s4_armed_in_the_air_at_start_is_pilot_control() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.obs.vehicle = Some(vehicle(10.0, true, FlightMode::Loiter));
    landed(&mut s, Some(LandedState::InAir));
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::PilotControl);
    assert!(s.requests().is_empty(), "nothing commanded over the pilot");
    assert!(s.m.may_be_flying(s.obs.vehicle.as_ref()));
    // The operator can engage from here (Hold), never a Takeoff.
    let id = s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    assert!(matches!(&s.acks(id)[..], [AckResult::Rejected { .. }]));
}

/// S4: `may_be_flying` follows the autopilot's landed state: in the air → true even with no
/// climb seen (Idle); on the ground → false (an armed vehicle on the ground in Idle is not
/// flying: no link failsafe, Abort disarms). Before: armed in Idle was always "flying", and
/// IN_AIR without a climb in the takeoff sequence was not.
#[test]
fn s4_landed_state_decides_may_be_flying() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Guided));
    landed(&mut s, Some(LandedState::OnGround));
    s.tick(0.05);
    assert!(!s.m.may_be_flying(s.obs.vehicle.as_ref()));
    // The silence as the daemon shows it: the landed state unknown (cleared at the heartbeat
    // timeout, review s5 N2); the mission's latch keeps ON_GROUND for it.
    landed(&mut s, None);
    s.obs.autopilot_link_ok = false;
    s.obs.autopilot_silence_s = Some(3.5);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Idle, "no link failsafe on the ground");
    s.obs.autopilot_link_ok = true;
    s.obs.autopilot_silence_s = Some(0.2);
    landed(&mut s, Some(LandedState::OnGround));
    s.tick(0.05);
    let id = s.cmd(CommandKind::Abort);
    assert_eq!(s.acks(id), vec![AckResult::Accepted, AckResult::Completed]);
    assert_eq!(s.requests(), vec![AutopilotRequest::Disarm], "on the ground: disarm");
}

/// S4: a vehicle landed but still armed (PX4 COM_DISARM_LAND ≤ 0, a lost disarm) can be
/// disarmed by Abort once the autopilot has said ON_GROUND for ≥ 2 s. Before: Abort only
/// re-sent LAND for ever.
#[test]
fn s4_abort_disarms_a_landed_armed_vehicle_after_two_seconds_on_the_ground() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    let land = s.cmd(CommandKind::Land);
    s.ap(AutopilotRequest::Land, Ok(()));
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Land));
    landed(&mut s, Some(LandedState::OnGround));
    s.tick(0.05);
    s.tick(1.0);
    let early = s.cmd(CommandKind::Abort);
    assert_eq!(s.acks(early), vec![AckResult::Accepted]);
    assert!(
        !s.requests().contains(&AutopilotRequest::Disarm),
        "1 s on the ground: not yet"
    );
    s.tick(1.5);
    let abort = s.cmd(CommandKind::Abort);
    assert_eq!(s.requests(), vec![AutopilotRequest::Disarm]);
    assert!(s.acks(abort).contains(&AckResult::Accepted));
    assert_eq!(s.m.state(), MissionState::Landing);
    s.ap(AutopilotRequest::Disarm, Ok(()));
    s.obs.vehicle = Some(vehicle(0.0, false, FlightMode::Land));
    s.tick(3.5);
    assert_eq!(s.m.state(), MissionState::Landed);
    assert_eq!(s.acks(abort), vec![AckResult::Completed]);
    let _ = land;
}

/// S5: a handover sticks across an autopilot-link loss even when the vehicle comes back in
/// GUIDED (another GCS's "fly here"). Before: `Holding` + `Held`, the companion took it.
#[test]
fn s5_a_handover_sticks_across_a_link_loss_even_in_guided() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    s.cmd(CommandKind::Follow);
    s.tick(0.05);
    set_mode(&mut s, FlightMode::Loiter);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::PilotControl);
    link_blip(&mut s, FlightMode::Guided);
    assert_eq!(s.m.state(), MissionState::PilotControl);
    assert!(!s.m.wants_setpoints());
    assert!(s.requests().is_empty());
    // A LAND chosen meanwhile is followed; disarmed is Landed.
    link_blip(&mut s, FlightMode::Land);
    assert_eq!(s.m.state(), MissionState::Landing);
}

/// S5: LAND obeyed, then a pilot takes over during a link blip: a handover when the link is
/// back, not a LAND re-sent over the pilot. Before: `obeyed` was recomputed from the mode
/// and the LAND went out at once.
#[test]
fn s5_a_pilot_takeover_during_a_link_blip_after_an_obeyed_land_is_a_handover() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    s.cmd(CommandKind::Land);
    s.ap(AutopilotRequest::Land, Ok(()));
    set_mode(&mut s, FlightMode::Land);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Landing);
    link_blip(&mut s, FlightMode::Loiter);
    assert_eq!(s.m.state(), MissionState::PilotControl);
    assert!(s.requests().is_empty(), "no LAND over the pilot");
    s.tick(2.0);
    assert!(s.requests().is_empty());
}

/// s1: the link failsafe interrupting an armed vehicle on the ground (landed state unknown)
/// returns to the ground state, not to Holding (from which Follow was allowed: PX4 OFFBOARD
/// would take off toward the planner's setpoint).
#[test]
fn s1_a_link_loss_on_the_ground_returns_to_the_ground_state() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Guided));
    s.tick(0.05);
    link_blip(&mut s, FlightMode::Guided);
    assert_eq!(s.m.state(), MissionState::Idle);
    let id = s.cmd(CommandKind::Follow);
    assert!(matches!(&s.acks(id)[..], [AckResult::Rejected { .. }]));
    assert!(!s.m.wants_setpoints());
}

/// s2: GUIDED after an obeyed LAND of ours is our own racing SET_MODE or a GCS's, never a
/// pilot's stick: LAND again. Before: `PilotControl`, the vehicle left hovering in GUIDED.
#[test]
fn s2_guided_after_an_obeyed_land_resends_the_land() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    s.cmd(CommandKind::Land);
    s.ap(AutopilotRequest::Land, Ok(()));
    set_mode(&mut s, FlightMode::Land);
    s.tick(0.05);
    set_mode(&mut s, FlightMode::Guided);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Landing);
    assert_eq!(s.requests(), vec![AutopilotRequest::Land]);
}

/// S6: no Takeoff while a disarm is in flight (its confirmation would disarm the new
/// takeoff). Before: accepted at once.
#[test]
fn s6_takeoff_is_refused_while_a_disarm_is_in_flight() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    s.ap(AutopilotRequest::SetGuided, Ok(()));
    s.cmd(CommandKind::Abort);
    assert_eq!(s.requests(), vec![AutopilotRequest::Disarm]);
    s.tick(0.5);
    let id = s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    assert!(
        matches!(&s.acks(id)[..], [AckResult::Rejected { reason }] if reason.contains("disarm")),
        "{:?}",
        s.acks(id)
    );
    s.ap(AutopilotRequest::Disarm, Ok(()));
    let id = s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    assert_eq!(s.acks(id), vec![AckResult::Accepted]);
}

/// s6: the disarm watch waits for the previous disarm's result before sending another (the
/// link confirms each for up to 2.5 s). Before: one per second, piling up on one slot.
#[test]
fn s6_the_disarm_watch_waits_for_the_previous_disarm() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    s.ap(AutopilotRequest::SetGuided, Ok(()));
    s.cmd(CommandKind::Abort);
    assert_eq!(s.requests(), vec![AutopilotRequest::Disarm]);
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Guided));
    for _ in 0..3 {
        s.tick(1.05);
        assert!(s.requests().is_empty(), "the first disarm is still being confirmed");
    }
    s.ap(AutopilotRequest::Disarm, Err(RequestFailure::unknown("no COMMAND_ACK")));
    s.tick(1.05);
    assert_eq!(s.requests(), vec![AutopilotRequest::Disarm]);
}

/// s6: a request cancelled by a newer one (the intent epoch) is no failure: no alert. Before:
/// a Warning `autopilot.request_failed` on every abort.
#[test]
fn s6_a_cancelled_request_raises_no_alert() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    s.cmd(CommandKind::Land);
    s.cmd(CommandKind::Hold);
    s.ap(AutopilotRequest::Land, Err(RequestFailure::superseded("cancelled")));
    assert!(s.alert_codes().is_empty(), "{:?}", s.alert_codes());
    s.ap(
        AutopilotRequest::SetGuided,
        Err(RequestFailure::superseded("cancelled")),
    );
    assert!(s.alert_codes().is_empty(), "{:?}", s.alert_codes());
    assert_eq!(s.m.state(), MissionState::Holding);
}

/// s5: the PX4 takeoff watch window is a config value (a heavy vehicle's longer ramp), and
/// EKF vertical-speed noise on the ground (the autopilot says ON_GROUND) is no climb.
#[test]
fn s5_the_px4_takeoff_window_is_configured_and_vz_noise_on_the_ground_is_no_climb() {
    let mut cfg = settings(NetworkLostAction::Land);
    cfg.mission.px4_takeoff_verify_s = 9.0;
    let mut s = Sim::with_settings(cfg);
    s.obs.autopilot_family = AutopilotFamily::Px4;
    let id = s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Loiter));
    landed(&mut s, Some(LandedState::OnGround));
    s.ap(AutopilotRequest::Arm, Ok(()));
    s.ap(
        AutopilotRequest::Takeoff { altitude_m: 8.0 },
        Err(RequestFailure::unknown("no COMMAND_ACK")),
    );
    let mut v = vehicle(0.1, true, FlightMode::Auto);
    v.velocity_enu_mps = [0.0, 0.0, 0.4];
    v.landed = Some(LandedState::OnGround);
    s.obs.vehicle = Some(v);
    s.tick(0.5);
    assert_eq!(s.m.state(), MissionState::Armed, "0.4 m/s of EKF noise on the ground");
    s.tick(6.5);
    assert!(s.acks(id).is_empty(), "still watched at 7 s (window 9 s)");
    s.tick(2.2);
    assert!(
        matches!(&s.acks(id)[..], [AckResult::Failed { .. }]),
        "{:?}",
        s.acks(id)
    );
}

/// Review gap ("no PX4 abort during AUTO.TAKEOFF"): an Abort while PX4 climbs in
/// AUTO.TAKEOFF lands (never a disarm in the air); the autopilot's LAND is then obeyed.
#[test]
fn a_px4_abort_during_auto_takeoff_lands() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.obs.autopilot_family = AutopilotFamily::Px4;
    s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Loiter));
    s.ap(AutopilotRequest::Arm, Ok(()));
    s.ap(AutopilotRequest::Takeoff { altitude_m: 8.0 }, Ok(()));
    s.obs.vehicle = Some(vehicle(1.5, true, FlightMode::Auto));
    landed(&mut s, Some(LandedState::Takeoff));
    s.tick(0.5);
    assert_eq!(s.m.state(), MissionState::TakingOff);
    let abort = s.cmd(CommandKind::Abort);
    assert_eq!(s.acks(abort), vec![AckResult::Accepted]);
    assert_eq!(
        s.requests(),
        vec![AutopilotRequest::Land],
        "LAND, never DISARM in the air"
    );
    assert_eq!(s.m.state(), MissionState::Landing);
    set_mode(&mut s, FlightMode::Land);
    s.tick(0.5);
    assert!(s.requests().is_empty());
    s.obs.vehicle = Some(vehicle(0.0, false, FlightMode::Land));
    s.tick(3.5);
    assert_eq!(s.m.state(), MissionState::Landed);
    assert_eq!(s.acks(abort), vec![AckResult::Completed]);
}

/// Review N1 (session 5): a low battery during a return the autopilot chose (its own
/// battery RTL, SmartRTL, a pilot's RTL), which the mission follows, alerts but does not
/// replace that RTL with a LAND wherever the vehicle is. Before: NAV_LAND was sent.
#[test]
fn n1_a_low_battery_during_a_followed_rtl_does_not_replace_it_with_a_land() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    s.tick(0.05);
    set_mode(&mut s, FlightMode::Rtl);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::ReturningToLaunch);
    let _ = s.requests();
    let mut v = s.obs.vehicle.unwrap();
    v.battery_frac = Some(0.15);
    s.obs.vehicle = Some(v);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::ReturningToLaunch);
    assert!(s.alert_codes().contains(&"failsafe.battery".to_string()));
    assert!(
        !s.requests().contains(&AutopilotRequest::Land),
        "the followed RTL was replaced by a LAND"
    );
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::ReturningToLaunch);
    assert!(!s.requests().contains(&AutopilotRequest::Land));
}

// ---- Session-6 fixes of review s5 (docs/flight-review-s5.md): each failed before its fix. ----

/// Up to `TakingOff` on ArduPilot (GUIDED), climbing at `z` m.
fn climbing_at(s: &mut Sim, z: f64) -> u64 {
    let id = s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    s.obs.vehicle = Some(vehicle(0.0, false, FlightMode::Guided));
    s.ap(AutopilotRequest::SetGuided, Ok(()));
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Guided));
    s.ap(AutopilotRequest::Arm, Ok(()));
    s.ap(AutopilotRequest::Takeoff { altitude_m: 8.0 }, Ok(()));
    assert_eq!(s.m.state(), MissionState::TakingOff);
    s.obs.vehicle = Some(vehicle(z, true, FlightMode::Guided));
    landed(s, Some(LandedState::Takeoff));
    s.tick(0.5);
    assert_eq!(s.m.state(), MissionState::TakingOff);
    id
}

/// N2: the daemon clears the landed state at the heartbeat timeout (and it is stale after
/// 3 s), so the link failsafe always saw "unknown". The last landed state is latched for the
/// silence: an armed vehicle on the ground does not enter `Failsafe` (Critical). Before: it
/// did (only s1 brought it back to Idle).
#[test]
fn n2_the_last_landed_state_is_latched_through_a_link_silence() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Guided));
    landed(&mut s, Some(LandedState::OnGround));
    s.tick(0.05);
    // What the daemon produces during the silence: the last state, landed unknown.
    landed(&mut s, None);
    s.obs.autopilot_link_ok = false;
    s.obs.autopilot_silence_s = Some(3.5);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Idle, "no link failsafe on the ground");
    assert!(!s.alert_codes().contains(&"failsafe.autopilot_link".to_string()));
    // Back with a fresh landed state: still on the ground, Abort disarms.
    s.obs.autopilot_link_ok = true;
    s.obs.autopilot_silence_s = Some(0.2);
    landed(&mut s, Some(LandedState::OnGround));
    s.tick(0.05);
    let id = s.cmd(CommandKind::Abort);
    assert_eq!(s.acks(id), vec![AckResult::Accepted, AckResult::Completed]);
    assert_eq!(s.requests(), vec![AutopilotRequest::Disarm]);
    // The latch is only for a silence: unknown with the link up is unknown (armed: flying).
    let mut s = Sim::new(NetworkLostAction::Land);
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Guided));
    landed(&mut s, Some(LandedState::OnGround));
    s.tick(0.05);
    landed(&mut s, None);
    s.tick(0.05);
    assert!(s.m.may_be_flying(s.obs.vehicle.as_ref()));
    // A latched IN_AIR keeps the failsafe (it is not "unknown, so maybe landed").
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    landed(&mut s, Some(LandedState::InAir));
    s.tick(0.05);
    landed(&mut s, None);
    s.obs.autopilot_link_ok = false;
    s.obs.autopilot_silence_s = Some(3.5);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Failsafe);
}

/// N4: a link blip during an ArduPilot climb in GUIDED goes back to `TakingOff` and the
/// takeoff completes at altitude. Before: `Holding` at 1 m and the takeoff answered Failed.
#[test]
fn n4_a_link_blip_during_the_climb_resumes_the_takeoff() {
    let mut s = Sim::new(NetworkLostAction::Land);
    let id = climbing_at(&mut s, 1.0);
    link_blip(&mut s, FlightMode::Guided);
    assert_eq!(s.m.state(), MissionState::TakingOff);
    assert!(s.acks(id).is_empty(), "{:?}", s.acks(id));
    assert!(!s.m.wants_setpoints(), "the autopilot climbs by itself");
    s.obs.vehicle = Some(vehicle(7.7, true, FlightMode::Guided));
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Holding);
    assert_eq!(s.acks(id), vec![AckResult::Completed]);
}

/// N4: the same in PX4's AUTO.TAKEOFF: the autopilot's own takeoff mode, not a pilot.
/// Before: `PilotControl`.
#[test]
fn n4_a_link_blip_during_px4_auto_takeoff_resumes_the_takeoff() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.obs.autopilot_family = AutopilotFamily::Px4;
    let id = s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Loiter));
    s.ap(AutopilotRequest::Arm, Ok(()));
    s.ap(AutopilotRequest::Takeoff { altitude_m: 8.0 }, Ok(()));
    s.obs.vehicle = Some(vehicle(2.0, true, FlightMode::Auto));
    landed(&mut s, Some(LandedState::Takeoff));
    s.tick(0.5);
    assert_eq!(s.m.state(), MissionState::TakingOff);
    link_blip(&mut s, FlightMode::Auto);
    assert_eq!(s.m.state(), MissionState::TakingOff);
    assert!(s.acks(id).is_empty(), "{:?}", s.acks(id));
    s.obs.vehicle = Some(vehicle(7.7, true, FlightMode::Loiter));
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Holding);
    assert_eq!(s.acks(id), vec![AckResult::Completed]);
}

/// N4: a blip in `Armed` after NAV_TAKEOFF went out (its ACK lost) while the vehicle climbs
/// (no landed state): `TakingOff`, not `Idle` (where Hold/Follow are refused).
#[test]
fn n4_a_link_blip_after_nav_takeoff_while_climbing_is_a_takeoff() {
    let mut s = Sim::new(NetworkLostAction::Land);
    let id = takeoff_sent_answer_lost(&mut s);
    s.obs.vehicle = Some(vehicle(1.5, true, FlightMode::Guided));
    link_blip(&mut s, FlightMode::Guided);
    assert_eq!(s.m.state(), MissionState::TakingOff);
    s.obs.vehicle = Some(vehicle(7.7, true, FlightMode::Guided));
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Holding);
    assert_eq!(s.acks(id), vec![AckResult::Completed]);
    // A blip on the ground in the same step (no climb, ON_GROUND) still ends on the ground.
    let mut s = Sim::new(NetworkLostAction::Land);
    let id = takeoff_sent_answer_lost(&mut s);
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Loiter));
    link_blip(&mut s, FlightMode::Loiter);
    assert_ne!(s.m.state(), MissionState::TakingOff);
    assert!(
        matches!(&s.acks(id)[..], [AckResult::Failed { .. }]),
        "{:?}",
        s.acks(id)
    );
}

/// Review s6 M1: after a blip in `Armed` (NAV_TAKEOFF sent, its answer lost), a climb in a
/// pilot's mode (LOITER here; PX4 POSCTL alike) is the pilot's, not our takeoff: the mission
/// hands over and never sends GUIDED over the pilot. Before: the climb was resumed as our
/// takeoff with the pilot's mode taken for the takeoff's own, answered Completed at altitude,
/// then `Holding` sent SetGuided.
#[test]
fn s6_m1_a_climb_in_a_pilots_mode_after_a_blip_is_not_our_takeoff() {
    let mut s = Sim::new(NetworkLostAction::Land);
    let id = takeoff_sent_answer_lost(&mut s);
    s.obs.vehicle = Some(vehicle(1.5, true, FlightMode::Loiter));
    link_blip(&mut s, FlightMode::Loiter);
    assert_eq!(s.m.state(), MissionState::PilotControl);
    assert!(
        matches!(&s.acks(id)[..], [AckResult::Failed { .. }]),
        "{:?}",
        s.acks(id)
    );
    s.obs.vehicle = Some(vehicle(7.7, true, FlightMode::Loiter));
    for _ in 0..40 {
        s.tick(0.05);
        assert!(
            !s.requests().iter().any(|r| matches!(r, AutopilotRequest::SetGuided)),
            "GUIDED taken from the pilot: {:?}",
            s.requests()
        );
    }
    assert_eq!(s.m.state(), MissionState::PilotControl);
}

/// N5: a pilot lands in a position mode (PX4 COM_DISARM_LAND ≤ 0: it stays armed); the
/// mission is `PilotControl`. Abort disarms once the autopilot has said ON_GROUND for ≥ 2 s,
/// as in Landing. Before: Abort sent LAND; a second Abort was needed.
#[test]
fn n5_abort_disarms_after_two_seconds_on_the_ground_in_any_airborne_state() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    set_mode(&mut s, FlightMode::Loiter);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::PilotControl);
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Loiter));
    landed(&mut s, Some(LandedState::OnGround));
    s.tick(0.05);
    s.tick(2.1);
    let abort = s.cmd(CommandKind::Abort);
    assert_eq!(s.requests(), vec![AutopilotRequest::Disarm], "on the ground ≥ 2 s");
    assert_eq!(s.acks(abort), vec![AckResult::Accepted]);
    s.ap(AutopilotRequest::Disarm, Ok(()));
    s.obs.vehicle = Some(vehicle(0.0, false, FlightMode::Loiter));
    s.tick(3.5);
    assert_eq!(s.m.state(), MissionState::Landed);
    assert_eq!(s.acks(abort), vec![AckResult::Completed]);
    // Less than 2 s on the ground (a bounce, the land detector's first reading): LAND.
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    set_mode(&mut s, FlightMode::Loiter);
    s.tick(0.05);
    landed(&mut s, Some(LandedState::OnGround));
    s.tick(0.5);
    s.cmd(CommandKind::Abort);
    assert_eq!(s.requests(), vec![AutopilotRequest::Land]);
}

/// N6: the S4 Abort disarm cancels an awaiting LAND (one intent epoch). The cancelled result
/// clears the order's wait; a refused disarm fails the Abort loudly and the LAND is asked
/// again. Before: `awaiting` stayed set (LAND never re-sent), no alert, the Abort pending.
#[test]
fn n6_a_land_cancelled_by_the_abort_disarm_is_asked_again_and_the_abort_answered() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    s.cmd(CommandKind::Land);
    assert_eq!(s.requests(), vec![AutopilotRequest::Land]);
    // It came down in GUIDED (the LAND's answer still out), armed, on the ground.
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Guided));
    landed(&mut s, Some(LandedState::OnGround));
    s.tick(0.05);
    s.tick(2.1);
    let abort = s.cmd(CommandKind::Abort);
    assert_eq!(s.requests(), vec![AutopilotRequest::Disarm]);
    s.ap(AutopilotRequest::Land, Err(RequestFailure::superseded("cancelled")));
    s.tick(1.5);
    assert!(s.requests().is_empty(), "no LAND over the disarm in flight");
    s.ap(AutopilotRequest::Disarm, Err(RequestFailure::refused("DENIED")));
    assert!(
        s.alert_codes().contains(&"mission.disarm_refused".to_string()),
        "{:?}",
        s.alert_codes()
    );
    assert!(
        matches!(&s.acks(abort)[..], [AckResult::Failed { .. }]),
        "{:?}",
        s.acks(abort)
    );
    assert_eq!(s.m.state(), MissionState::Landing);
    s.tick(1.1);
    assert_eq!(s.requests(), vec![AutopilotRequest::Land], "the landing goes on");
}

/// N6 (guard for the fix): an older LAND's cancelled result does not free the newer LAND's
/// wait (results are matched per order, by count): no second re-send while one is out.
#[test]
fn n6_an_older_cancelled_land_result_does_not_free_the_newer_one() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    s.cmd(CommandKind::Land);
    link_blip(&mut s, FlightMode::Guided);
    assert_eq!(s.m.state(), MissionState::Landing);
    assert_eq!(
        s.requests(),
        vec![AutopilotRequest::Land],
        "re-sent when the link is back"
    );
    s.ap(AutopilotRequest::Land, Err(RequestFailure::superseded("cancelled")));
    s.tick(1.1);
    assert!(s.requests().is_empty(), "the newer LAND is still out");
    s.ap(AutopilotRequest::Land, Err(RequestFailure::refused("DENIED")));
    s.tick(1.1);
    assert_eq!(s.requests(), vec![AutopilotRequest::Land]);
}

/// N7: GUIDED after our obeyed LAND is re-sent at most twice in 30 s; a third time is
/// someone else (another GCS, a pilot's FLTMODE switch set to GUIDED): `PilotControl` and a
/// Critical alert. Before: LAND re-sent without end.
#[test]
fn n7_guided_after_our_land_is_fought_at_most_twice() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    s.cmd(CommandKind::Land);
    s.ap(AutopilotRequest::Land, Ok(()));
    set_mode(&mut s, FlightMode::Land);
    s.tick(0.05);
    for k in 0..2 {
        set_mode(&mut s, FlightMode::Guided);
        s.tick(2.0);
        assert_eq!(s.requests(), vec![AutopilotRequest::Land], "re-send {k}");
        s.ap(AutopilotRequest::Land, Ok(()));
        set_mode(&mut s, FlightMode::Land);
        s.tick(2.0);
    }
    set_mode(&mut s, FlightMode::Guided);
    s.tick(2.0);
    assert_eq!(s.m.state(), MissionState::PilotControl);
    assert!(s.requests().is_empty());
    assert!(
        s.alert_codes().contains(&"mission.land_contested".to_string()),
        "{:?}",
        s.alert_codes()
    );
    for _ in 0..5 {
        s.tick(1.0);
        assert!(s.requests().is_empty());
    }
}

/// N9: Hold during a landing the autopilot chose (its radio/battery failsafe LAND, which
/// will not re-trigger) is allowed, as ArduPilot and PX4 let a GCS mode change override their
/// failsafe action, but said as Critical. Before: accepted silently.
#[test]
fn n9_hold_over_an_autopilot_chosen_landing_is_critical() {
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    s.tick(0.05);
    set_mode(&mut s, FlightMode::Land);
    s.tick(0.05);
    assert_eq!(s.m.state(), MissionState::Landing);
    let id = s.cmd(CommandKind::Hold);
    assert_eq!(s.acks(id), vec![AckResult::Accepted, AckResult::Completed]);
    assert_eq!(s.m.state(), MissionState::Holding);
    let critical: Vec<_> = s
        .out
        .iter()
        .filter_map(|o| match o {
            MissionOutput::Alert(a) if a.severity == aircap_protocol::Severity::Critical => Some(a.code.clone()),
            _ => None,
        })
        .collect();
    assert_eq!(critical, vec!["mission.autopilot_landing_stopped".to_string()]);
    // Hold over our own landing: the operator's own order, no such alert.
    let mut s = Sim::new(NetworkLostAction::Land);
    s.airborne();
    s.cmd(CommandKind::Land);
    s.cmd(CommandKind::Hold);
    assert!(
        !s.alert_codes()
            .contains(&"mission.autopilot_landing_stopped".to_string())
    );
}

/// Review s5 gap (`machine.rs` "ON_GROUND after NAV_TAKEOFF"): once a NAV_TAKEOFF went out,
/// ON_GROUND does not clear `may_be_flying` (the 1 Hz landed state lags a lift-off): an
/// Abort lands. Before it went out, armed ON_GROUND is on the ground: Abort disarms.
#[test]
fn gap_on_ground_after_nav_takeoff_may_still_be_flying() {
    let mut s = Sim::new(NetworkLostAction::Land);
    takeoff_sent_answer_lost(&mut s);
    landed(&mut s, Some(LandedState::OnGround));
    s.tick(0.05);
    assert!(s.m.may_be_flying(s.obs.vehicle.as_ref()));
    s.cmd(CommandKind::Abort);
    assert_eq!(s.requests(), vec![AutopilotRequest::Land]);
    let mut s = Sim::new(NetworkLostAction::Land);
    s.cmd(CommandKind::Takeoff { altitude_m: 8.0 });
    s.obs.vehicle = Some(vehicle(0.0, false, FlightMode::Guided));
    s.ap(AutopilotRequest::SetGuided, Ok(()));
    s.obs.vehicle = Some(vehicle(0.0, true, FlightMode::Guided));
    landed(&mut s, Some(LandedState::OnGround));
    s.tick(0.05);
    assert!(!s.m.may_be_flying(s.obs.vehicle.as_ref()));
    s.cmd(CommandKind::Abort);
    assert_eq!(s.requests(), vec![AutopilotRequest::Disarm]);
}
