//! The companion's PX4 path in real processes: `aircap-hil` with MAV 1 as PX4 (its custom
//! modes, OFFBOARD gate, AUTO.TAKEOFF/LAND, and the land detector's ON_GROUND through
//! spool-up then TAKEOFF), `aircap-companion`, `aircap-gcs`. Take off (MAVSDK's order: arm,
//! NAV_TAKEOFF, climb, hold with setpoints, then OFFBOARD), fly a goto under our control,
//! land. The ArduPilot path is `companion_hil` / `companion_failsafes`.

mod companion_support;

use aircap_protocol::{FlightMode, MissionState};
use companion_support::{CompanionEdits, Rig, scenario_file};

#[test]
fn px4_takeoff_offboard_goto_land() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = scenario_file(
        dir.path(),
        &[(
            "[[mav]]\nid = 1\nstart_enu_m = [0.0, -8.0]\nyaw_deg = 0.0\n",
            "[[mav]]\nid = 1\nstart_enu_m = [0.0, -8.0]\nyaw_deg = 0.0\nautopilot = \"px4\"\n",
        )],
        "",
    );
    let rig = Rig::start(Some(&scenario), dir, CompanionEdits { replace: &[] });
    rig.take_off_8m();
    rig.wait_until("OFFBOARD under our control", 20.0, |s| {
        s.mission_now() == Some(MissionState::Holding)
            && s.state.as_ref().is_some_and(|v| v.autopilot.mode == FlightMode::Guided)
    });
    assert!(rig.position().is_some_and(|p| p[2] > 6.0), "{:?}", rig.position());
    rig.command_ok(&["goto", "2", "-8", "8", "--wait", "completed", "--timeout-s", "30"]);
    rig.command_ok(&["land", "--wait", "completed", "--timeout-s", "60"]);
    rig.wait_until("landed", 15.0, Rig::landed_and_disarmed);
    let s = rig.seen.lock().unwrap();
    assert!(!s.has_alert("failsafe.autopilot_link"), "{:?}", s.alert_codes);
}
