//! Real processes: `aircap-hil` (hub + autopilots), `aircap-companion` for MAV 1 and the
//! `aircap-gcs` operator CLI, the CLI attached to the hub only (client → router → router).
//! Take off to 8 m, fly a square with `cmd goto`, checking the reported position reaches each
//! corner, then land.

mod companion_support;

use aircap_protocol::MissionState;
use companion_support::{CompanionEdits, Rig, angle_diff_rad, distance_m, yaw_ned_rad};

/// The autopilot's estimate must settle this close to each corner (the companion completes a
/// goto at 1 m; GPS noise moves the estimate a little after that).
const CORNER_TOLERANCE_M: f64 = 1.5;

#[test]
fn takeoff_fly_a_square_land_against_hil() {
    let rig = Rig::start(None, tempfile::tempdir().unwrap(), CompanionEdits { replace: &[] });
    rig.take_off_8m();

    // MAV 1 starts at (0, −8); a 12 m square about it, at 8 m, each corner facing along the
    // next leg (NED yaw: 90° = east, 0° = north, 270° = west, 180° = south).
    let corners: [([f64; 3], f64); 4] = [
        ([-6.0, -14.0, 8.0], 90.0),
        ([6.0, -14.0, 8.0], 0.0),
        ([6.0, -2.0, 8.0], 270.0),
        ([-6.0, -2.0, 8.0], 180.0),
    ];
    for (c, yaw_deg) in corners {
        let (e, n, u, y) = (
            c[0].to_string(),
            c[1].to_string(),
            c[2].to_string(),
            yaw_deg.to_string(),
        );
        rig.command_ok(&[
            "goto",
            &e,
            &n,
            &u,
            "--yaw-deg",
            &y,
            "--wait",
            "completed",
            "--timeout-s",
            "40",
        ]);
        // Let it settle, then check the reported position and heading.
        std::thread::sleep(std::time::Duration::from_secs(2));
        let s = rig.seen.lock().unwrap();
        let v = s.state.as_ref().expect("vehicle state");
        let d = distance_m(&v.position_enu_m, &c);
        eprintln!("corner {c:?}: reported {:?}, {d:.2} m off", v.position_enu_m);
        assert!(
            d <= CORNER_TOLERANCE_M,
            "corner {c:?}: reported {:?} ({d:.2} m off)",
            v.position_enu_m
        );
        let yaw = yaw_ned_rad(v).expect("finite attitude");
        let dy = angle_diff_rad(yaw, yaw_deg.to_radians()).abs().to_degrees();
        assert!(
            dy < 10.0,
            "corner {c:?}: heading {:.1}°, wanted {yaw_deg}°",
            yaw.to_degrees()
        );
        assert_eq!(s.mission_now(), Some(MissionState::Holding));
    }

    // A goto outside the geofence (cylinder of 40 m) is refused, and nothing moves.
    let out = rig.gcs(&["cmd", "goto", "60", "0", "8", "--mav", "1"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("geofence"));

    rig.command_ok(&["land", "--wait", "completed", "--timeout-s", "60"]);
    rig.wait_until("landed and disarmed", 15.0, Rig::landed_and_disarmed);
    assert!(
        rig.seen.lock().unwrap().max_up_m < 9.5,
        "no overshoot above the commanded 8 m"
    );
}
