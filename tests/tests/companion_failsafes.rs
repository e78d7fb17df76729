//! Each companion failsafe triggered in real processes (`aircap-hil` + `aircap-companion` +
//! `aircap-gcs`, all over loopback sockets) and its behaviour asserted:
//! - autopilot link lost (hil `link_drop` fault) → Failsafe (the autopilot holds by itself),
//!   then Holding under our control again once the link is back;
//! - ground station lost (its heartbeats stop; teammates do not count as the ground station
//!   — their heartbeats are watched apart) → Holding after T₁, landing after T₂;
//! - person lost (the estimate stops) → Searching: holds where it was and turns;
//! - low battery (a small pack in the scenario) → landing;
//! - a teammate's states and heartbeats over the real Zenoh keys: heard → no hold; silent →
//!   the safety layer holds (alert `safety.teammate_silent`); heard again → steering resumes
//!   (review s8 m-d: the daemon's wiring of receipt, heard_at and the mission hysteresis).
//!
//! The hil runs without rendering and with a 1 s GPS fix delay to keep the suite short.

mod companion_support;

use std::time::{Duration, Instant};

use aircap_protocol::MissionState;
use companion_support::{CompanionEdits, Rig, angle_diff_rad, scenario_file, yaw_ned_rad};

fn airborne_above(rig: &Rig, min_up_m: f64) -> bool {
    rig.position().is_some_and(|p| p[2] > min_up_m)
}

#[test]
fn autopilot_link_drop_goes_failsafe_then_holds_again() {
    let dir = tempfile::tempdir().unwrap();
    // The drop starts 30 s after the hil starts: after the takeoff (≈ 10–15 s in).
    let scenario = scenario_file(
        dir.path(),
        &[],
        "\n[[fault]]\nkind = \"link_drop\"\nmav = 1\nstart_s = 30.0\nduration_s = 8.0\n",
    );
    let t0 = Instant::now();
    let rig = Rig::start(Some(&scenario), dir, CompanionEdits { replace: &[] });
    rig.take_off_8m();
    assert!(
        t0.elapsed().as_secs_f64() < 28.0,
        "takeoff took too long for the scheduled drop ({:.1} s)",
        t0.elapsed().as_secs_f64()
    );
    rig.wait_until("Failsafe on link loss", 30.0, |s| {
        s.mission_now() == Some(MissionState::Failsafe) && s.has_alert("failsafe.autopilot_link")
    });
    // The stale link shows in the shared state, and the autopilot keeps the copter up.
    {
        let s = rig.seen.lock().unwrap();
        assert!(s.state.as_ref().is_some_and(|v| v.position_enu_m[2] > 5.0));
    }
    rig.wait_until("Holding once the link is back", 30.0, |s| {
        s.mission_now() == Some(MissionState::Holding) && s.has_alert("failsafe.autopilot_link_restored")
    });
    // Fresh states again, still flying near 8 m.
    std::thread::sleep(Duration::from_secs(2));
    assert!(airborne_above(&rig, 6.0), "{:?}", rig.position());
    // Under our control again: a goto is accepted and flown.
    rig.command_ok(&["goto", "2", "-8", "8", "--wait", "completed", "--timeout-s", "30"]);
    rig.command_ok(&["land", "--wait", "completed", "--timeout-s", "60"]);
    rig.wait_until("landed", 15.0, Rig::landed_and_disarmed);
}

#[test]
fn network_lost_holds_then_lands() {
    let dir = tempfile::tempdir().unwrap();
    let rig = Rig::start(
        None,
        dir,
        CompanionEdits {
            replace: &[
                ("network_hold_s = 5.0", "network_hold_s = 3.0"),
                ("network_land_s = 20.0", "network_land_s = 10.0"),
            ],
        },
    );
    rig.take_off_8m();
    // Follow (no person: search at the viewpoint), then the ground goes silent.
    rig.command_ok(&["follow"]);
    rig.wait_until("Searching", 5.0, |s| s.mission_now() == Some(MissionState::Searching));
    rig.ground_alive.store(false, std::sync::atomic::Ordering::Relaxed);
    let silent = Instant::now();
    rig.wait_until("Holding after T1", 10.0, |s| {
        s.mission_now() == Some(MissionState::Holding) && s.has_alert("failsafe.network_hold")
    });
    let t1 = silent.elapsed().as_secs_f64();
    assert!(airborne_above(&rig, 6.0));
    rig.wait_until("Landing after T2", 15.0, |s| {
        s.mission_now() == Some(MissionState::Landing) && s.has_alert("failsafe.network_land")
    });
    let t2 = silent.elapsed().as_secs_f64();
    eprintln!("network silent: hold after {t1:.1} s (T1 = 3), land after {t2:.1} s (T2 = 10)");
    assert!(t1 >= 2.5, "held too early ({t1:.1} s)");
    assert!(t2 >= 9.5 && t2 > t1, "landed too early ({t2:.1} s)");
    rig.wait_until("landed and disarmed", 30.0, Rig::landed_and_disarmed);
}

#[test]
fn person_lost_holds_and_turns_to_search() {
    let dir = tempfile::tempdir().unwrap();
    let rig = Rig::start(None, dir, CompanionEdits { replace: &[] });
    rig.take_off_8m();
    *rig.person_enu_m.lock().unwrap() = Some([0.0, 0.0, 0.0]);
    rig.command_ok(&["follow"]);
    rig.wait_until("Following", 10.0, |s| s.mission_now() == Some(MissionState::Following));
    *rig.person_enu_m.lock().unwrap() = None;
    rig.wait_until("Searching after T3", 10.0, |s| {
        s.mission_now() == Some(MissionState::Searching) && s.has_alert("failsafe.person_lost")
    });
    let (p0, yaw0) = {
        let s = rig.seen.lock().unwrap();
        let v = s.state.as_ref().unwrap();
        (v.position_enu_m, yaw_ned_rad(v).unwrap())
    };
    // Turning at the search rate (20°/s): after 2 s the heading has moved well over 15°.
    std::thread::sleep(Duration::from_secs(2));
    let s = rig.seen.lock().unwrap();
    let v = s.state.as_ref().unwrap();
    let turned = angle_diff_rad(yaw_ned_rad(v).unwrap(), yaw0).abs().to_degrees();
    let moved = companion_support::distance_m(&v.position_enu_m, &p0);
    eprintln!("searching: turned {turned:.1}° and moved {moved:.2} m in 2 s");
    assert!(turned > 15.0, "turned only {turned:.1}°");
    assert!(moved < 2.0, "should hold where the person was lost, moved {moved:.2} m");
    drop(s);
    rig.command_ok(&["land", "--wait", "completed", "--timeout-s", "60"]);
}

#[test]
fn low_battery_lands() {
    let dir = tempfile::tempdir().unwrap();
    // A 400 mAh pack, landing at half of it: ≈ 200 mAh at ≈ 20 A hover ≈ 35 s after takeoff.
    let scenario = scenario_file(
        dir.path(),
        &[("battery_capacity_mah = 5000.0", "battery_capacity_mah = 400.0")],
        "",
    );
    let rig = Rig::start(
        Some(&scenario),
        dir,
        CompanionEdits {
            replace: &[("battery_land_frac = 0.2", "battery_land_frac = 0.5")],
        },
    );
    rig.take_off_8m();
    rig.wait_until("Landing on low battery", 60.0, |s| {
        s.mission_now() == Some(MissionState::Landing) && s.has_alert("failsafe.battery")
    });
    {
        let s = rig.seen.lock().unwrap();
        let frac = s.state.as_ref().and_then(|v| v.battery.remaining_frac).unwrap();
        assert!(frac <= 0.5 && frac > 0.3, "landing started at {frac:.2} of the pack");
    }
    rig.wait_until("landed and disarmed", 40.0, Rig::landed_and_disarmed);
    // It stays down (the failsafe does not re-arm or climb by itself).
    std::thread::sleep(Duration::from_secs(1));
    assert!(rig.position().is_some_and(|p| p[2] < 1.5), "{:?}", rig.position());
}

#[test]
fn a_silent_teammate_holds_the_companion_and_a_live_one_does_not() {
    let dir = tempfile::tempdir().unwrap();
    let rig = Rig::start(None, dir, CompanionEdits { replace: &[] });
    rig.take_off_8m();
    // MAV 2 hovering 20 m away, heard: a goto is flown with no hold.
    *rig.teammate_enu_m.lock().unwrap() = Some([-20.0, 10.0, 8.0]);
    std::thread::sleep(Duration::from_secs(2));
    rig.command_ok(&["goto", "4", "-8", "8", "--wait", "completed", "--timeout-s", "30"]);
    {
        let s = rig.seen.lock().unwrap();
        assert!(
            !s.has_alert("safety.teammate_silent"),
            "held for a live teammate: {:?}",
            s.alert_codes
        );
    }
    // MAV 2 falls silent: the companion holds (teammate_stale_s = 1 s) and says so.
    *rig.teammate_enu_m.lock().unwrap() = None;
    let silent = Instant::now();
    rig.wait_until("the hold on the silent teammate", 10.0, |s| {
        s.has_alert("safety.teammate_silent")
    });
    let held_after_s = silent.elapsed().as_secs_f64();
    // Holding: a goto is accepted but the vehicle stays where it is.
    let p0 = rig.position().unwrap();
    rig.command_ok(&["goto", "12", "-8", "8"]);
    std::thread::sleep(Duration::from_secs(3));
    let moved = companion_support::distance_m(&rig.position().unwrap(), &p0);
    eprintln!("teammate silent: hold alert after {held_after_s:.1} s; moved {moved:.2} m in 3 s while holding");
    // Flown, the goto would cover > 3 m in 3 s; the hold leaves the brake's residual only.
    assert!(moved < 2.0, "moved {moved:.2} m while holding for a silent teammate");
    // Heard again: steering resumes, and the goto is flown.
    *rig.teammate_enu_m.lock().unwrap() = Some([-20.0, 10.0, 8.0]);
    rig.wait_until("steering resumed", 10.0, |s| s.has_alert("safety.teammate_heard"));
    rig.wait_until("the goto flown", 20.0, |s| {
        s.state
            .as_ref()
            .is_some_and(|v| (v.position_enu_m[0] - 12.0).abs() < 1.0)
    });
    rig.command_ok(&["land", "--wait", "completed", "--timeout-s", "60"]);
}
