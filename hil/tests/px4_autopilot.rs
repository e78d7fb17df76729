//! The PX4 personality of the hil autopilot, lock-step and pure (no sockets): its state machine
//! through `World::command`/`World::setpoint`, and its MAVLink face through
//! `mavlink::handle_inbound` (custom modes, ACKs, NAV_TAKEOFF's AMSL altitude, HEARTBEAT,
//! default streams). The same over real UDP: tests/px4_loopback.rs.

// PX4 honours the legacy SET_MODE, and so does the hil: tested as such.
#![allow(deprecated)]

use std::path::Path;

use aircap_body::BodyModel;
use aircap_hil::mavlink::{LinkState, due_telemetry, handle_inbound, streams};
use aircap_hil::scenario::Scenario;
use aircap_hil::world::vehicle::autopilot::{Command, CommandResult, Personality, SetpointRejection, YawTarget};
use aircap_hil::world::vehicle::px4::{Px4Mode, SUB_AUTO_LAND};
use aircap_hil::world::{SetpointPosition, SetpointRequest, VectorFrame, World};
use mavlink::Message;
use mavlink::dialects::ardupilotmega as ap;
use nalgebra::Vector3;

fn px4_world() -> World {
    let mut s = Scenario::default_scenario();
    for m in &mut s.mavs {
        m.autopilot = Personality::Px4;
    }
    World::new(&s, BodyModel::embedded_default(), Path::new("/nonexistent")).unwrap()
}

fn mode(w: &World) -> Px4Mode {
    w.report(0).px4_mode.expect("a PX4 MAV reports its PX4 mode")
}

fn texts(w: &mut World) -> Vec<String> {
    w.drain_texts(0).into_iter().map(|t| t.text).collect()
}

/// A local-NED position setpoint `alt` m above the EKF origin, where the MAV is.
fn hold_setpoint(w: &mut World, alt: f64) -> SetpointRequest {
    let p = w.report(0).estimate.position_enu_m;
    let ned = w.local_ned_of(0, &p).unwrap();
    SetpointRequest {
        position: Some(SetpointPosition::LocalNed(Vector3::new(ned.x, ned.y, -alt))),
        velocity_mps: None,
        accel_mps2: None,
        vector_frame: VectorFrame::Ned,
        yaw: YawTarget::Hold,
    }
}

/// Streams setpoints at `rate_hz` for `seconds`, stepping the world in between.
fn stream(w: &mut World, rate_hz: f64, seconds: f64, alt: f64) -> Vec<Result<(), SetpointRejection>> {
    let mut out = vec![];
    let end = w.elapsed_s() + seconds;
    while w.elapsed_s() < end - 1e-9 {
        let sp = hold_setpoint(w, alt);
        out.push(w.setpoint(0, &sp));
        w.advance(1.0 / rate_hz);
    }
    out
}

#[test]
fn offboard_needs_one_second_of_two_hertz_setpoints_then_fails_safe_when_they_stop() {
    let mut w = px4_world();
    w.advance(4.0);
    assert_eq!(mode(&w), Px4Mode::Manual);
    // No stream: OFFBOARD refused, as PX4 refuses it, with its message.
    assert_eq!(
        w.command(0, Command::SetPx4Mode(Px4Mode::Offboard)),
        CommandResult::TemporarilyRejected
    );
    assert!(
        texts(&mut w)
            .iter()
            .any(|t| t.contains("Offboard is currently not available"))
    );
    // Arm in Hold, take off (the MAVSDK order), then stream.
    assert_eq!(
        w.command(0, Command::SetPx4Mode(Px4Mode::AutoLoiter)),
        CommandResult::Accepted
    );
    assert_eq!(w.command(0, Command::Arm), CommandResult::Accepted);
    assert_eq!(
        w.command(0, Command::Takeoff { altitude_m: 8.0 }),
        CommandResult::Accepted
    );
    assert_eq!(mode(&w), Px4Mode::AutoTakeoff);
    w.advance(15.0);
    assert_eq!(mode(&w), Px4Mode::AutoLoiter, "AUTO_TAKEOFF ends in Hold");
    let z = w.report(0).estimate.position_enu_m.z - w.report(0).home_enu_m.unwrap().z;
    assert!((z - 8.0).abs() < 0.8, "took off to {z} m");
    // Setpoints outside OFFBOARD are not flown (but count for the signal).
    let r = stream(&mut w, 1.0, 3.0, 8.0);
    assert!(r.iter().all(|r| *r == Err(SetpointRejection::NotGuided)));
    // 1 Hz is too slow.
    assert_eq!(
        w.command(0, Command::SetPx4Mode(Px4Mode::Offboard)),
        CommandResult::TemporarilyRejected
    );
    // 10 Hz for 0.8 s: still too short.
    stream(&mut w, 10.0, 0.8, 8.0);
    assert_eq!(
        w.command(0, Command::SetPx4Mode(Px4Mode::Offboard)),
        CommandResult::TemporarilyRejected
    );
    // 1.2 s at 10 Hz: accepted.
    stream(&mut w, 10.0, 0.4, 8.0);
    assert_eq!(
        w.command(0, Command::SetPx4Mode(Px4Mode::Offboard)),
        CommandResult::Accepted
    );
    assert_eq!(mode(&w), Px4Mode::Offboard);
    // Flown in OFFBOARD: climb to 12 m.
    let r = stream(&mut w, 10.0, 8.0, 12.0);
    assert!(r.iter().all(|r| r.is_ok()), "{r:?}");
    let z = w.report(0).estimate.position_enu_m.z - w.report(0).home_enu_m.unwrap().z;
    assert!((z - 12.0).abs() < 1.0, "OFFBOARD setpoint flown: {z} m");
    texts(&mut w);
    // The stream stops: within COM_OF_LOSS_T (1 s) it stays, after it the failsafe holds.
    w.advance(0.8);
    assert_eq!(mode(&w), Px4Mode::Offboard);
    let ev = w.advance(0.4);
    assert_eq!(mode(&w), Px4Mode::AutoLoiter, "offboard-loss failsafe: Hold");
    assert!(
        ev.texts
            .iter()
            .any(|(i, t)| *i == 0 && t.text.contains("offboard signal lost")),
        "{:?}",
        ev.texts
    );
    assert!(w.report(0).armed, "Hold, not disarm");
    let z_hold = w.report(0).estimate.position_enu_m.z;
    w.advance(5.0);
    assert!(
        (w.report(0).estimate.position_enu_m.z - z_hold).abs() < 1.0,
        "holds altitude"
    );
}

#[test]
fn takeoff_land_rtl_and_arming_follow_px4() {
    let mut w = px4_world();
    w.advance(4.0);
    // Takeoff while disarmed: refused (temporarily: arming fixes it).
    assert_eq!(
        w.command(0, Command::Takeoff { altitude_m: 5.0 }),
        CommandResult::TemporarilyRejected
    );
    // PX4 takes off from any armable mode (no GUIDED needed), and NaN = MIS_TAKEOFF_ALT (2.5 m).
    assert_eq!(w.command(0, Command::Arm), CommandResult::Accepted);
    assert_eq!(
        w.command(0, Command::Takeoff { altitude_m: f64::NAN }),
        CommandResult::Accepted
    );
    w.advance(10.0);
    let home_z = w.report(0).home_enu_m.unwrap().z;
    let z = w.report(0).estimate.position_enu_m.z - home_z;
    assert!((z - 2.5).abs() < 0.5, "default takeoff altitude: {z} m");
    assert_eq!(mode(&w), Px4Mode::AutoLoiter);
    // Disarm in flight: refused unless forced.
    assert_eq!(
        w.command(0, Command::Disarm { force: false }),
        CommandResult::TemporarilyRejected
    );
    // RTL: climbs/returns and lands at home, then disarms itself.
    assert_eq!(w.command(0, Command::ReturnToLaunch), CommandResult::Accepted);
    assert_eq!(mode(&w), Px4Mode::AutoRtl);
    // Arming is refused in RTL/LAND (nothing to do while armed; the rule is checked on a second MAV).
    w.advance(90.0);
    assert!(!w.report(0).armed, "RTL ends landed and disarmed");
    // LAND on MAV 2 after its own takeoff; auto-disarm after landing (COM_DISARM_LAND).
    assert_eq!(w.command(1, Command::Arm), CommandResult::Accepted);
    assert_eq!(
        w.command(1, Command::Takeoff { altitude_m: 4.0 }),
        CommandResult::Accepted
    );
    w.advance(10.0);
    assert_eq!(w.command(1, Command::Land), CommandResult::Accepted);
    assert_eq!(w.report(1).px4_mode, Some(Px4Mode::AutoLand));
    assert_eq!(
        w.command(1, Command::Arm),
        CommandResult::Accepted,
        "already armed: accepted"
    );
    w.advance(20.0);
    assert!(!w.report(1).armed);
    assert!(w.report(1).landed);
    assert_eq!(
        w.command(1, Command::Arm),
        CommandResult::TemporarilyRejected,
        "PX4 does not arm in AUTO_LAND"
    );
    // ArduPilot's mode numbers are not PX4's: SET_MODE via the ArduPilot path maps by behaviour.
    assert_eq!(
        w.command(
            1,
            Command::SetMode(aircap_hil::world::vehicle::modes::CopterMode::Loiter)
        ),
        CommandResult::Accepted
    );
    assert_eq!(w.report(1).px4_mode, Some(Px4Mode::AutoLoiter));
}

#[test]
fn an_ardupilot_mav_refuses_px4_modes() {
    let s = Scenario::default_scenario();
    let mut w = World::new(&s, BodyModel::embedded_default(), Path::new("/nonexistent")).unwrap();
    w.advance(4.0);
    assert_eq!(w.report(0).px4_mode, None);
    assert_eq!(
        w.command(0, Command::SetPx4Mode(Px4Mode::Offboard)),
        CommandResult::Unsupported
    );
}

// MAVLink face (pure) ------------------------------------------------------------------------

fn cmd_long(command: ap::MavCmd, p: [f32; 7]) -> ap::MavMessage {
    ap::MavMessage::COMMAND_LONG(ap::COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command,
        target_system: 1,
        target_component: 1,
        confirmation: 0,
    })
}

fn ack_of(out: &[ap::MavMessage]) -> Option<(ap::MavCmd, ap::MavResult)> {
    out.iter().find_map(|m| match m {
        ap::MavMessage::COMMAND_ACK(a) => Some((a.command, a.result)),
        _ => None,
    })
}

fn run(w: &mut World, link: &mut LinkState, seconds: f64) -> Vec<ap::MavMessage> {
    let mut out = Vec::new();
    let end = w.elapsed_s() + seconds;
    while w.elapsed_s() < end {
        w.step();
        out.extend(due_telemetry(w, link));
    }
    out
}

#[test]
fn px4_heartbeat_modes_acks_and_default_streams() {
    let mut w = px4_world();
    let mut link = LinkState::new(&w, 0);
    let out = run(&mut w, &mut link, 5.0);
    // PX4 streams its default set unasked (ArduPilot: only HEARTBEAT).
    for id in [
        streams::HEARTBEAT,
        streams::SYS_STATUS,
        streams::ATTITUDE,
        streams::GLOBAL_POSITION_INT,
        streams::LOCAL_POSITION_NED,
        streams::GPS_RAW_INT,
    ] {
        assert!(
            out.iter().any(|m| m.message_id() == id),
            "message {id} not streamed by default"
        );
    }
    let globals = out
        .iter()
        .filter(|m| matches!(m, ap::MavMessage::GLOBAL_POSITION_INT(_)))
        .count();
    assert!(
        globals >= 50,
        "GLOBAL_POSITION_INT at ~50 Hz once the fix is there: {globals} in 5 s"
    );
    let hb = out
        .iter()
        .rev()
        .find_map(|m| match m {
            ap::MavMessage::HEARTBEAT(h) => Some(h.clone()),
            _ => None,
        })
        .unwrap();
    assert_eq!(hb.autopilot, ap::MavAutopilot::MAV_AUTOPILOT_PX4);
    assert_eq!(hb.custom_mode, Px4Mode::Manual.custom_mode());
    assert!(
        hb.base_mode
            .contains(ap::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
    );
    assert!(!hb.base_mode.contains(ap::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));

    let custom = ap::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32;
    // DO_SET_MODE with PX4's (main, sub): OFFBOARD refused without the stream…
    let r = handle_inbound(
        &mut w,
        &mut link,
        &cmd_long(ap::MavCmd::MAV_CMD_DO_SET_MODE, [custom, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
    );
    assert_eq!(
        ack_of(&r),
        Some((
            ap::MavCmd::MAV_CMD_DO_SET_MODE,
            ap::MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        ))
    );
    assert!(
        r.iter().any(|m| matches!(m, ap::MavMessage::STATUSTEXT(_))),
        "the refusal is explained"
    );
    // …AUTO_LOITER (4/3) accepted; AUTO_MISSION (4/4) not simulated.
    let r = handle_inbound(
        &mut w,
        &mut link,
        &cmd_long(ap::MavCmd::MAV_CMD_DO_SET_MODE, [custom, 4.0, 3.0, 0.0, 0.0, 0.0, 0.0]),
    );
    assert_eq!(ack_of(&r).unwrap().1, ap::MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(mode(&w), Px4Mode::AutoLoiter);
    let r = handle_inbound(
        &mut w,
        &mut link,
        &cmd_long(ap::MavCmd::MAV_CMD_DO_SET_MODE, [custom, 4.0, 4.0, 0.0, 0.0, 0.0, 0.0]),
    );
    assert_eq!(ack_of(&r).unwrap().1, ap::MavResult::MAV_RESULT_UNSUPPORTED);
    // Arm, then NAV_TAKEOFF with PX4's AMSL altitude: home AMSL + 6 m.
    let r = handle_inbound(
        &mut w,
        &mut link,
        &cmd_long(
            ap::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    assert_eq!(ack_of(&r).unwrap().1, ap::MavResult::MAV_RESULT_ACCEPTED);
    let home_amsl = w.home_geodetic(0).unwrap().alt_m;
    let r = handle_inbound(
        &mut w,
        &mut link,
        &cmd_long(
            ap::MavCmd::MAV_CMD_NAV_TAKEOFF,
            [0.0, 0.0, 0.0, f32::NAN, f32::NAN, f32::NAN, (home_amsl + 6.0) as f32],
        ),
    );
    assert_eq!(
        ack_of(&r),
        Some((ap::MavCmd::MAV_CMD_NAV_TAKEOFF, ap::MavResult::MAV_RESULT_ACCEPTED))
    );
    let out = run(&mut w, &mut link, 12.0);
    let z = w.report(0).estimate.position_enu_m.z - w.report(0).home_enu_m.unwrap().z;
    assert!(
        (z - 6.0).abs() < 0.6,
        "AMSL takeoff altitude honoured: {z} m above home"
    );
    let hb = out
        .iter()
        .rev()
        .find_map(|m| match m {
            ap::MavMessage::HEARTBEAT(h) => Some(h.clone()),
            _ => None,
        })
        .unwrap();
    assert_eq!(hb.custom_mode, Px4Mode::AutoLoiter.custom_mode());
    assert!(hb.base_mode.contains(ap::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
    assert!(hb.base_mode.contains(ap::MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED));
    // SET_MODE with PX4's custom_mode (AUTO_LAND) is acked as DO_SET_MODE.
    let r = handle_inbound(
        &mut w,
        &mut link,
        &ap::MavMessage::SET_MODE(ap::SET_MODE_DATA {
            custom_mode: (4 << 16) | (SUB_AUTO_LAND << 24),
            target_system: 1,
            base_mode: ap::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        }),
    );
    assert_eq!(
        ack_of(&r),
        Some((ap::MavCmd::MAV_CMD_DO_SET_MODE, ap::MavResult::MAV_RESULT_ACCEPTED))
    );
    assert_eq!(mode(&w), Px4Mode::AutoLand);
}
