use super::*;
use crate::scenario::Scenario;
use aircap_body::BodyModel;
use std::path::Path;

fn world() -> World {
    World::new(
        &Scenario::default_scenario(),
        BodyModel::embedded_default(),
        Path::new("/x"),
    )
    .unwrap()
}

fn cmd_long(command: MavCmd, p: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(ap::COMMAND_LONG_DATA {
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

fn ack_of(out: &[MavMessage]) -> Option<(MavCmd, MavResult)> {
    out.iter().find_map(|m| match m {
        MavMessage::COMMAND_ACK(a) => Some((a.command, a.result)),
        _ => None,
    })
}

fn run(w: &mut World, link: &mut LinkState, seconds: f64) -> Vec<MavMessage> {
    let mut out = Vec::new();
    let end = w.elapsed_s() + seconds;
    while w.elapsed_s() < end {
        w.step();
        out.extend(due_telemetry(w, link));
    }
    out
}

#[test]
fn sends_only_heartbeats_until_streams_are_requested() {
    let mut w = world();
    let mut link = LinkState::new(&w, 0);
    let out = run(&mut w, &mut link, 5.0);
    assert!(!out.is_empty());
    assert!(
        out.iter().all(|m| matches!(m, MavMessage::HEARTBEAT(_))),
        "only heartbeats"
    );
    if let MavMessage::HEARTBEAT(h) = &out[0] {
        assert_eq!(h.mavtype, ap::MavType::MAV_TYPE_QUADROTOR);
        assert_eq!(h.autopilot, ap::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA);
        assert_eq!(h.custom_mode, 0);
    }
    let r = handle_inbound(
        &mut w,
        &mut link,
        &cmd_long(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [33.0, 20_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    assert_eq!(
        ack_of(&r),
        Some((MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, MavResult::MAV_RESULT_ACCEPTED))
    );
    let out = run(&mut w, &mut link, 1.0);
    let n = out
        .iter()
        .filter(|m| matches!(m, MavMessage::GLOBAL_POSITION_INT(_)))
        .count();
    assert!((49..=51).contains(&n), "50 Hz: {n}");
}

#[test]
fn arming_before_the_fix_fails_with_a_statustext_then_succeeds() {
    let mut w = world();
    let mut link = LinkState::new(&w, 0);
    let r = handle_inbound(
        &mut w,
        &mut link,
        &cmd_long(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    assert_eq!(
        ack_of(&r),
        Some((MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, MavResult::MAV_RESULT_FAILED))
    );
    assert!(
        r.iter()
            .any(|m| matches!(m, MavMessage::STATUSTEXT(t) if t.text.to_str().unwrap_or("").contains("3D Fix")))
    );
    run(&mut w, &mut link, 4.0);
    let r = handle_inbound(
        &mut w,
        &mut link,
        &cmd_long(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
    );
    assert_eq!(ack_of(&r).unwrap().1, MavResult::MAV_RESULT_ACCEPTED);
    let r = handle_inbound(
        &mut w,
        &mut link,
        &cmd_long(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    assert_eq!(ack_of(&r).unwrap().1, MavResult::MAV_RESULT_ACCEPTED);
    assert!(w.report(0).armed && w.report(0).mode == CopterMode::Guided);
}

#[test]
fn unsupported_and_bad_requests_get_the_right_results() {
    let mut w = world();
    let mut link = LinkState::new(&w, 0);
    let r = handle_inbound(&mut w, &mut link, &cmd_long(MavCmd::MAV_CMD_DO_SET_SERVO, [1.0; 7]));
    assert_eq!(ack_of(&r).unwrap().1, MavResult::MAV_RESULT_UNSUPPORTED);
    let r = handle_inbound(
        &mut w,
        &mut link,
        &cmd_long(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
    );
    assert_eq!(
        ack_of(&r).unwrap().1,
        MavResult::MAV_RESULT_FAILED,
        "AUTO is not flown here"
    );
    let r = handle_inbound(
        &mut w,
        &mut link,
        &cmd_long(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [9999.0, 1000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    assert_eq!(ack_of(&r).unwrap().1, MavResult::MAV_RESULT_UNSUPPORTED);
    // A command for another system is ignored entirely.
    let mut other = cmd_long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0; 7]);
    if let MavMessage::COMMAND_LONG(c) = &mut other {
        c.target_system = 9;
    }
    assert!(handle_inbound(&mut w, &mut link, &other).is_empty());
}

fn local(mask: u16, frame: MavFrame) -> ap::SET_POSITION_TARGET_LOCAL_NED_DATA {
    ap::SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms: 0,
        x: 1.0,
        y: 2.0,
        z: -3.0,
        vx: 0.5,
        vy: 0.0,
        vz: 0.0,
        afx: 0.0,
        afy: 0.0,
        afz: 0.0,
        yaw: 1.0,
        yaw_rate: 0.2,
        type_mask: PositionTargetTypemask::from_bits_truncate(mask),
        target_system: 1,
        target_component: 1,
        coordinate_frame: frame,
    }
}

#[test]
fn type_masks_select_fields_like_ardupilot() {
    // ArduPilot's documented masks: position 0x0DF8, velocity 0x0DC7, pos+vel 0x0DC0, pos+vel+acc 0x0C00.
    let r = local_setpoint(&local(0x0DF8, MavFrame::MAV_FRAME_LOCAL_NED)).unwrap();
    assert!(r.position.is_some() && r.velocity_mps.is_none() && r.accel_mps2.is_none());
    assert_eq!(r.yaw, YawTarget::Hold);
    let r = local_setpoint(&local(0x0DC7, MavFrame::MAV_FRAME_LOCAL_NED)).unwrap();
    assert!(r.position.is_none() && r.velocity_mps.is_some());
    let r = local_setpoint(&local(0x0DC0, MavFrame::MAV_FRAME_LOCAL_NED)).unwrap();
    assert!(r.position.is_some() && r.velocity_mps.is_some() && r.accel_mps2.is_none());
    let r = local_setpoint(&local(0x0C00, MavFrame::MAV_FRAME_LOCAL_NED)).unwrap();
    assert!(r.accel_mps2.is_some());
    // Yaw bits: 0x09FF uses yaw, 0x05FF uses the yaw rate.
    assert_eq!(
        local_setpoint(&local(0x09F8, MavFrame::MAV_FRAME_LOCAL_NED))
            .unwrap()
            .yaw,
        YawTarget::Heading(1.0)
    );
    assert!(
        matches!(local_setpoint(&local(0x05F8, MavFrame::MAV_FRAME_LOCAL_NED)).unwrap().yaw, YawTarget::Rate(r) if (r - 0.2).abs() < 1e-6)
    );
    // One ignored axis ignores the whole group.
    assert!(
        local_setpoint(&local(0x0DF9, MavFrame::MAV_FRAME_LOCAL_NED))
            .unwrap()
            .position
            .is_none()
    );
    assert!(local_setpoint(&local(0x0DF8, MavFrame::MAV_FRAME_MISSION)).is_none());
    let mut nan = local(0x0DF8, MavFrame::MAV_FRAME_LOCAL_NED);
    nan.x = f32::NAN;
    assert!(local_setpoint(&nan).is_none());
    assert!(matches!(
        local_setpoint(&local(0x0DF8, MavFrame::MAV_FRAME_BODY_OFFSET_NED))
            .unwrap()
            .position,
        Some(SetpointPosition::BodyOffset(_))
    ));
}

#[test]
fn full_flight_over_mavlink_messages() {
    let mut w = world();
    let mut link = LinkState::new(&w, 0);
    run(&mut w, &mut link, 4.0);
    for (id, us) in [(32.0, 20_000.0), (242.0, 1_000_000.0)] {
        handle_inbound(
            &mut w,
            &mut link,
            &cmd_long(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, [id, us, 0.0, 0.0, 0.0, 0.0, 0.0]),
        );
    }
    handle_inbound(
        &mut w,
        &mut link,
        &cmd_long(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
    );
    handle_inbound(
        &mut w,
        &mut link,
        &cmd_long(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    let r = handle_inbound(
        &mut w,
        &mut link,
        &cmd_long(MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 8.0]),
    );
    assert_eq!(ack_of(&r).unwrap().1, MavResult::MAV_RESULT_ACCEPTED);
    let early = run(&mut w, &mut link, 10.0);
    assert!(
        early.iter().any(|m| matches!(m, MavMessage::GPS_GLOBAL_ORIGIN(_))),
        "origin announced once a peer talked"
    );
    handle_inbound(
        &mut w,
        &mut link,
        &MavMessage::SET_POSITION_TARGET_LOCAL_NED(local(0x0DF8, MavFrame::MAV_FRAME_LOCAL_NED)),
    );
    let out = run(&mut w, &mut link, 8.0);
    let last = out
        .iter()
        .rev()
        .find_map(|m| match m {
            MavMessage::LOCAL_POSITION_NED(p) => Some(p.clone()),
            _ => None,
        })
        .unwrap();
    assert!(
        (last.x - 1.0).abs() < 0.4 && (last.y - 2.0).abs() < 0.4 && (last.z + 3.0).abs() < 0.4,
        "{last:?}"
    );
    assert!(out.iter().any(|m| matches!(m, MavMessage::HOME_POSITION(_))));
    assert_eq!(link.rejected_setpoints, 0);
}

/// Review S4 (flight-review-s4.md): both personalities send EXTENDED_SYS_STATE (ArduCopter
/// once asked, PX4 in its default set at 1 Hz) with the landed state: ON_GROUND before the
/// takeoff, IN_AIR after it. Before: not streamable at all.
#[test]
fn extended_sys_state_reports_the_landed_state_for_both_personalities() {
    use crate::world::vehicle::autopilot::Personality;
    for personality in [Personality::ArduPilot, Personality::Px4] {
        let mut scenario = Scenario::default_scenario();
        for m in &mut scenario.mavs {
            m.autopilot = personality;
        }
        let mut w = World::new(&scenario, BodyModel::embedded_default(), Path::new("/x")).unwrap();
        let mut link = LinkState::new(&w, 0);
        let r = handle_inbound(
            &mut w,
            &mut link,
            &cmd_long(
                MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                [245.0, 1_000_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
        );
        assert_eq!(ack_of(&r).unwrap().1, MavResult::MAV_RESULT_ACCEPTED, "{personality:?}");
        let landed = |out: &[MavMessage]| {
            out.iter()
                .filter_map(|m| match m {
                    MavMessage::EXTENDED_SYS_STATE(e) => Some(e.landed_state),
                    _ => None,
                })
                .collect::<Vec<_>>()
        };
        let out = run(&mut w, &mut link, 3.0);
        let l = landed(&out);
        assert!((2..=4).contains(&l.len()), "{personality:?}: 1 Hz, got {}", l.len());
        assert!(
            l.iter().all(|s| *s == ap::MavLandedState::MAV_LANDED_STATE_ON_GROUND),
            "{personality:?}: {l:?}"
        );
        run(&mut w, &mut link, 2.0); // a 3D fix
        // 10 Hz from here, to see the detector's lag (review s5: real autopilots stay
        // ON_GROUND through spool-up after NAV_TAKEOFF and report TAKEOFF in the climb).
        let r = handle_inbound(
            &mut w,
            &mut link,
            &cmd_long(
                MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                [245.0, 100_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
        );
        assert_eq!(ack_of(&r).unwrap().1, MavResult::MAV_RESULT_ACCEPTED, "{personality:?}");
        let mut cmds = vec![];
        if personality == Personality::ArduPilot {
            cmds.push((MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
        }
        cmds.push((
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ));
        cmds.push((MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 8.0]));
        for (c, p) in cmds {
            let r = handle_inbound(&mut w, &mut link, &cmd_long(c, p));
            assert_eq!(
                ack_of(&r).unwrap().1,
                MavResult::MAV_RESULT_ACCEPTED,
                "{personality:?} {c:?}"
            );
        }
        use ap::MavLandedState::*;
        let spool = run(&mut w, &mut link, 0.4);
        let l = landed(&spool);
        assert!(
            !l.is_empty() && l.iter().all(|s| *s == MAV_LANDED_STATE_ON_GROUND),
            "{personality:?}: spool-up {l:?}"
        );
        let l = landed(&run(&mut w, &mut link, 20.0));
        let first_takeoff = l.iter().position(|s| *s == MAV_LANDED_STATE_TAKEOFF);
        let first_in_air = l.iter().position(|s| *s == MAV_LANDED_STATE_IN_AIR);
        assert!(
            first_takeoff.is_some() && first_takeoff < first_in_air,
            "{personality:?}: TAKEOFF during the climb, then IN_AIR: {l:?}"
        );
        assert_eq!(l.last(), Some(&MAV_LANDED_STATE_IN_AIR), "{personality:?}");
    }
}
