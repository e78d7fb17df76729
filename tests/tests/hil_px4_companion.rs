//! The companion's PX4 path as real processes: `aircap-hil` with MAV 1 a PX4
//! (`autopilot = "px4"`: PX4 modes, OFFBOARD only after ≥ 1 s of ≥ 2 Hz setpoints, the
//! offboard-loss failsafe, AMSL NAV_TAKEOFF, PX4's ACKs and default streams), one
//! `aircap-companion` from the example config, `aircap-gcs`: take off to 8 m, follow the person
//! (the companion must pre-stream and enter OFFBOARD), land. The same flight as the ArduPilot
//! path's tests.
//!
//! Expected to fail until issue 14's defect 1 is fixed (branch `flight`): the companion resets
//! its setpoint stream every tick while the mission is not steering, so PX4 refuses OFFBOARD.

mod companion_support;

use aircap_protocol::MissionState;
use companion_support::{CompanionEdits, Rig, scenario_file};

#[test]
fn px4_mav_takes_off_follows_and_lands() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = scenario_file(
        dir.path(),
        &[("[[mav]]\nid = 1\n", "[[mav]]\nid = 1\nautopilot = \"px4\"\n")],
        "",
    );
    let rig = Rig::start(Some(&scenario), dir, CompanionEdits { replace: &[] });
    // PX4 takes off in AUTO_TAKEOFF to the AMSL altitude the companion computes, then holds.
    rig.take_off_8m();
    *rig.person_enu_m.lock().unwrap() = Some([0.0, 0.0, 0.0]);
    rig.command_ok(&["follow"]);
    // Following means the companion's setpoints fly: PX4 accepted OFFBOARD after its pre-stream.
    rig.wait_until("Following in OFFBOARD", 20.0, |s| {
        s.mission_now() == Some(MissionState::Following)
            && s.state
                .as_ref()
                .is_some_and(|v| v.autopilot.mode == aircap_protocol::FlightMode::Guided)
    });
    std::thread::sleep(std::time::Duration::from_secs(5));
    let p = rig.position().expect("a position");
    assert!((6.0..=10.0).contains(&p[2]), "following at {:.1} m up", p[2]);
    rig.command_ok(&["land"]);
    rig.wait_until("landed and disarmed", 60.0, Rig::landed_and_disarmed);
}
