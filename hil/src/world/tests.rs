//! Lock-step flight tests of the world core (no MAVLink, no threads).

use super::*;
use crate::scenario::{FaultConfig, FaultKind};
use vehicle::modes::CopterMode;

fn world_with(f: impl FnOnce(&mut Scenario)) -> World {
    let mut s = Scenario::default_scenario();
    s.wind.gust_sigma_mps = 0.3;
    f(&mut s);
    World::new(&s, BodyModel::embedded_default(), Path::new("/nonexistent")).unwrap()
}

fn local_ned(w: &mut World, i: usize) -> Vector3<f64> {
    let p = w.report(i).estimate.position_enu_m;
    w.local_ned_of(i, &p).unwrap()
}

fn texts(w: &mut World, i: usize) -> Vec<String> {
    w.drain_texts(i).into_iter().map(|t| t.text).collect()
}

/// Arm (after the fix), GUIDED, take off to `alt`.
fn take_off(w: &mut World, i: usize, alt: f64) {
    w.advance(4.0);
    assert_eq!(
        w.command(i, Command::SetMode(CopterMode::Guided)),
        CommandResult::Accepted
    );
    assert_eq!(w.command(i, Command::Arm), CommandResult::Accepted);
    assert_eq!(
        w.command(i, Command::Takeoff { altitude_m: alt }),
        CommandResult::Accepted
    );
    w.advance(12.0);
}

#[test]
fn arming_is_refused_until_the_gps_has_a_fix() {
    let mut w = world_with(|s| s.gps.fix_after_s = 5.0);
    w.advance(0.5);
    assert_eq!(w.command(0, Command::Arm), CommandResult::Failed);
    assert!(texts(&mut w, 0).iter().any(|t| t.contains("3D Fix")));
    assert!(!w.report(0).position_valid, "no position before the EKF origin is set");
    w.advance(5.0);
    assert!(w.report(0).position_valid);
    assert_eq!(w.command(0, Command::Arm), CommandResult::Accepted);
    assert!(w.report(0).armed);
}

#[test]
fn takeoff_requires_guided_and_armed() {
    let mut w = world_with(|_| {});
    w.advance(4.0);
    assert_eq!(
        w.command(0, Command::Takeoff { altitude_m: 8.0 }),
        CommandResult::Failed
    );
    assert_eq!(
        w.command(0, Command::SetMode(CopterMode::Land)),
        CommandResult::Accepted
    );
    assert_eq!(w.command(0, Command::Arm), CommandResult::Failed, "LAND is not armable");
}

#[test]
fn takes_off_flies_to_a_local_point_and_lands() {
    let mut w = world_with(|_| {});
    take_off(&mut w, 0, 8.0);
    let ned = local_ned(&mut w, 0);
    assert!((ned.z + 8.0).abs() < 0.5, "reported altitude {ned:?}");
    assert!(!w.report(0).landed);
    // Fly 10 m north, 5 m east of the EKF origin at 8 m.
    let target = Vector3::new(10.0, 5.0, -8.0);
    let req = SetpointRequest {
        position: Some(SetpointPosition::LocalNed(target)),
        velocity_mps: None,
        accel_mps2: None,
        vector_frame: VectorFrame::Ned,
        yaw: YawTarget::Heading(std::f64::consts::FRAC_PI_2),
    };
    w.setpoint(0, &req).unwrap();
    w.advance(12.0);
    let ned = local_ned(&mut w, 0);
    assert!((ned - target).norm() < 0.5, "reported {ned:?} vs target {target:?}");
    let yaw = w.report(0).estimate.yaw_rad;
    assert!((yaw - std::f64::consts::FRAC_PI_2).abs() < 0.1, "yaw {yaw}");
    // The truth differs from the estimate by the GPS bias, but not by much.
    let truth = w.truth_state(0).position_enu_m;
    let est = w.report(0).estimate.position_enu_m;
    assert!((truth - est).norm() < 4.0);
    assert_eq!(w.command(0, Command::Land), CommandResult::Accepted);
    w.advance(25.0);
    let r = w.report(0);
    assert!(r.landed && !r.armed, "landed and disarmed after LAND");
    assert!(w.truth_state(0).on_ground);
}

#[test]
fn velocity_setpoints_time_out_and_the_copter_holds() {
    let mut w = world_with(|s| s.wind.mean_enu_mps = [0.0, 0.0, 0.0]);
    take_off(&mut w, 0, 8.0);
    let req = SetpointRequest {
        position: None,
        velocity_mps: Some(Vector3::new(2.0, 0.0, 0.0)),
        accel_mps2: None,
        vector_frame: VectorFrame::Ned,
        yaw: YawTarget::Hold,
    };
    w.setpoint(0, &req).unwrap();
    w.advance(2.5);
    let v = w.report(0).estimate.velocity_enu_mps;
    assert!(v.y > 1.5, "flying north at 2 m/s: {v:?}");
    // No more setpoints: after the 3 s timeout it stops and holds.
    w.advance(6.0);
    let p1 = w.report(0).estimate.position_enu_m;
    w.advance(3.0);
    let p2 = w.report(0).estimate.position_enu_m;
    assert!((p2 - p1).xy().norm() < 0.5, "holding: moved {:?}", p2 - p1);
}

#[test]
fn type_mask_semantics_body_frame_velocity() {
    let mut w = world_with(|s| {
        s.wind.mean_enu_mps = [0.0, 0.0, 0.0];
        s.mavs[0].yaw_deg = 90.0;
    });
    take_off(&mut w, 0, 8.0);
    // Forward in body axes with the nose east = east.
    let req = SetpointRequest {
        position: None,
        velocity_mps: Some(Vector3::new(2.0, 0.0, 0.0)),
        accel_mps2: None,
        vector_frame: VectorFrame::Body,
        yaw: YawTarget::Hold,
    };
    w.setpoint(0, &req).unwrap();
    w.advance(2.0);
    let v = w.report(0).estimate.velocity_enu_mps;
    assert!(v.x > 1.5 && v.y.abs() < 0.5, "{v:?}");
}

#[test]
fn an_idle_armed_copter_disarms_after_ten_seconds() {
    let mut w = world_with(|_| {});
    w.advance(4.0);
    w.command(0, Command::SetMode(CopterMode::Guided));
    assert_eq!(w.command(0, Command::Arm), CommandResult::Accepted);
    w.advance(9.0);
    assert!(w.report(0).armed);
    w.advance(2.0);
    assert!(!w.report(0).armed);
}

#[test]
fn rtl_returns_home_and_lands() {
    let mut w = world_with(|_| {});
    take_off(&mut w, 1, 8.0);
    let home = w.report(1).home_enu_m.unwrap();
    let req = SetpointRequest {
        position: Some(SetpointPosition::OffsetNed(Vector3::new(15.0, 0.0, 0.0))),
        velocity_mps: None,
        accel_mps2: None,
        vector_frame: VectorFrame::Ned,
        yaw: YawTarget::Hold,
    };
    w.setpoint(1, &req).unwrap();
    w.advance(10.0);
    assert!((w.report(1).estimate.position_enu_m - home).xy().norm() > 12.0);
    assert_eq!(w.command(1, Command::ReturnToLaunch), CommandResult::Accepted);
    w.advance(60.0);
    let r = w.report(1);
    assert!((r.estimate.position_enu_m - home).xy().norm() < 1.5, "back home");
    assert!(r.landed && !r.armed);
}

#[test]
fn gps_loss_in_flight_triggers_the_ekf_failsafe_land() {
    let mut w = world_with(|s| {
        s.faults.push(FaultConfig {
            kind: FaultKind::GpsLoss,
            mav: Some(1),
            start_s: 20.0,
            duration_s: 100.0,
            vector: [0.0; 3],
            probability: 0.0,
        })
    });
    take_off(&mut w, 0, 8.0);
    assert_eq!(w.report(0).mode, CopterMode::Guided);
    let ev = w.advance(6.0);
    assert_eq!(w.report(0).mode, CopterMode::Land);
    assert!(ev.texts.iter().any(|(i, t)| *i == 0 && t.text.contains("EKF Failsafe")));
    assert!(!w.report(0).gps.unwrap().fix_3d);
}

#[test]
fn vehicle_failure_forces_land_and_refuses_other_modes() {
    let mut w = world_with(|s| {
        s.faults.push(FaultConfig {
            kind: FaultKind::VehicleFailure,
            mav: Some(3),
            start_s: 18.0,
            duration_s: 0.0,
            vector: [0.0; 3],
            probability: 0.0,
        })
    });
    take_off(&mut w, 2, 8.0);
    w.advance(3.0);
    assert_eq!(w.report(2).mode, CopterMode::Land);
    assert_eq!(
        w.command(2, Command::SetMode(CopterMode::Guided)),
        CommandResult::Failed
    );
    w.advance(25.0);
    assert!(!w.report(2).armed && w.truth_state(2).on_ground);
}

#[test]
fn a_gps_glitch_moves_the_estimate_and_the_copter_follows_it() {
    let mut w = world_with(|s| {
        s.wind.mean_enu_mps = [0.0, 0.0, 0.0];
        s.faults.push(FaultConfig {
            kind: FaultKind::GpsGlitch,
            mav: Some(1),
            start_s: 20.0,
            duration_s: 10.0,
            vector: [4.0, 0.0, 0.0],
            probability: 0.0,
        })
    });
    take_off(&mut w, 0, 8.0);
    let before = w.truth_state(0).position_enu_m;
    w.advance(12.0);
    let during = w.truth_state(0).position_enu_m;
    // The autopilot believes it moved east and corrects west: the truth moves ~4 m west.
    assert!(before.x - during.x > 3.0, "{before:?} → {during:?}");
}

#[test]
fn cameras_trigger_at_their_rate_with_true_poses_and_a_person() {
    let mut w = world_with(|_| {});
    let ev = w.advance(2.0);
    for i in 0..3 {
        let n = ev.captures.iter().filter(|c| c.mav_index == i).count();
        assert!((69..=71).contains(&n), "camera {i}: {n} frames in 2 s");
    }
    let c = &ev.captures[0];
    assert_eq!(c.person_joints_enu_m.len(), 24);
    assert_eq!(
        c.posed_person().joints_enu_m,
        *c.person_joints_enu_m,
        "lazy posing matches the joints"
    );
    // Unsynchronised: the first stamps differ.
    let firsts: Vec<_> = (0..3)
        .map(|i| ev.captures.iter().find(|c| c.mav_index == i).unwrap().stamp)
        .collect();
    assert!(firsts[0] != firsts[1] && firsts[1] != firsts[2]);
}

/// ArduCopter armed in GUIDED on the ground stays on the ground until NAV_TAKEOFF: position
/// targets (here the hold point, with the estimate drifting under it) do not lift it. Before:
/// the hold controller lifted it a few centimetres when the estimate sank below the hold point,
/// the landed flag cleared, and the NAV_TAKEOFF that followed was refused (seen as a flaky
/// "MAV_CMD_NAV_TAKEOFF refused" in the offline job's end-to-end test).
#[test]
fn armed_in_guided_on_the_ground_waits_for_the_takeoff_command() {
    let mut w = world_with(|s| s.gps.fix_after_s = 1.0);
    w.advance(2.0);
    let n = w.num_mavs();
    for i in 0..n {
        assert_eq!(
            w.command(i, Command::SetMode(CopterMode::Guided)),
            CommandResult::Accepted
        );
        assert_eq!(w.command(i, Command::Arm), CommandResult::Accepted);
    }
    // 6 s: less than the idle-disarm time on the ground (IDLE_DISARM_S).
    for _ in 0..24 {
        w.advance(0.25);
        for i in 0..n {
            assert!(w.report(i).armed, "mav index {i} disarmed while waiting");
        }
    }
    for i in 0..n {
        assert_eq!(
            w.command(i, Command::Takeoff { altitude_m: 8.0 }),
            CommandResult::Accepted,
            "mav index {i}: {:?}",
            texts(&mut w, i)
        );
    }
}
