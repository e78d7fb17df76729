//! Example configs parse and validate; bad configs fail naming the field.

use std::path::Path;

use aircap_companion::config::{CompanionConfig, ConfigError};

fn config_dir() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/config"))
}

fn hil1() -> String {
    std::fs::read_to_string(config_dir().join("hil-mav1.toml")).unwrap()
}

#[test]
fn every_example_config_is_valid() {
    let mut n = 0;
    for e in std::fs::read_dir(config_dir()).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            CompanionConfig::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            n += 1;
        }
    }
    assert!(n >= 4, "expected the three hil configs and a field config, found {n}");
    let c = CompanionConfig::load(&config_dir().join("hil-mav2.toml")).unwrap();
    assert_eq!(c.mav_id, 2);
    assert_eq!(c.autopilot.endpoint, "udpout:127.0.0.1:14560");
    assert!(!c.zenoh.multicast_scouting);
}

fn invalid_field(text: &str) -> String {
    match CompanionConfig::from_toml_str(text) {
        Err(ConfigError::Invalid { field, .. }) => field,
        other => panic!("expected an Invalid error, got {other:?}"),
    }
}

#[test]
fn invalid_values_name_their_field() {
    let base = hil1();
    let cases = [
        ("fleet = \"aircap\"", "fleet = \"a/b\"", "fleet"),
        ("lat_deg = 47.397742", "lat_deg = 97.0", "origin.lat_deg"),
        (
            "endpoint = \"udpout:127.0.0.1:14550\"",
            "endpoint = \"carrier-pigeon:1\"",
            "autopilot.endpoint",
        ),
        (
            "setpoint_rate_hz = 20.0",
            "setpoint_rate_hz = 5.0",
            "autopilot.setpoint_rate_hz",
        ),
        (
            "position_rate_hz = 100.0",
            "position_rate_hz = 10.0",
            "autopilot.position_rate_hz",
        ),
        ("min_altitude_m = 2.0", "min_altitude_m = 25.0", "limits.min_altitude_m"),
        ("radius_m = 40.0", "radius_m = -1.0", "limits.geofence.radius_m"),
        (
            "network_land_s = 20.0",
            "network_land_s = 1.0",
            "failsafe.network_land_s",
        ),
        (
            "battery_land_frac = 0.2",
            "battery_land_frac = 1.5",
            "failsafe.battery_land_frac",
        ),
        (
            "viewpoint_enu_m = [0.0, -8.0, 8.0]",
            "viewpoint_enu_m = [100.0, 0.0, 8.0]",
            "mission.viewpoint_enu_m",
        ),
        (
            "flush_interval_s = 0.5",
            "flush_interval_s = 3.0",
            "recording.flush_interval_s",
        ),
        (
            "pitch_down_deg = 45.0",
            "pitch_down_deg = 120.0",
            "camera.mount.pitch_down_deg",
        ),
        (
            "source = { kind = \"hil\" }",
            "source = { kind = \"v4l2\", device = \"/dev/video0\", width_px = 1280, height_px = 480, fps = 30.0 }",
            "camera.source.width_px",
        ),
        ("[formation]\n", "[formation]\ndt_s = -0.1\n", "formation.dt_s"),
        (
            "[formation]\n",
            "[formation]\nperson_keepout_m = 9.0\n",
            "formation.person_keepout_m",
        ),
    ];
    for (from, to, field) in cases {
        assert!(base.contains(from), "fixture lacks {from:?}");
        assert_eq!(invalid_field(&base.replacen(from, to, 1)), field, "{to}");
    }
}

#[test]
fn unknown_and_missing_fields_are_parse_errors_that_say_which() {
    let base = hil1();
    let unknown = base.replacen(
        "heartbeat_timeout_s = 3.0",
        "heartbeat_timeout_s = 3.0\nheartbeat_timout = 1",
        1,
    );
    match CompanionConfig::from_toml_str(&unknown) {
        Err(ConfigError::Parse(m)) => assert!(m.contains("heartbeat_timout"), "{m}"),
        other => panic!("{other:?}"),
    }
    let missing = base.replacen("person_lost_s = 3.0\n", "", 1);
    match CompanionConfig::from_toml_str(&missing) {
        Err(ConfigError::Parse(m)) => assert!(m.contains("person_lost_s"), "{m}"),
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        CompanionConfig::load(Path::new("/nonexistent/x.toml")),
        Err(ConfigError::Read { .. })
    ));
}

/// Durations are bounded to a sane range: `Duration::from_secs_f64` panics on 1e20 and a
/// denormal timeout makes a busy loop; both must be config errors naming the field.
#[test]
fn durations_outside_a_sane_range_are_refused() {
    let base = hil1();
    for (from, to, field) in [
        (
            "heartbeat_timeout_s = 3.0",
            "heartbeat_timeout_s = 1e20",
            "autopilot.heartbeat_timeout_s",
        ),
        (
            "heartbeat_timeout_s = 3.0",
            "heartbeat_timeout_s = 1e-320",
            "autopilot.heartbeat_timeout_s",
        ),
        (
            "command_timeout_s = 1.5",
            "command_timeout_s = 1e20",
            "autopilot.command_timeout_s",
        ),
        (
            "arm_timeout_s = 60.0",
            "arm_timeout_s = 1e-320",
            "autopilot.arm_timeout_s",
        ),
        (
            "autopilot_link_lost_s = 3.0",
            "autopilot_link_lost_s = 1e20",
            "failsafe.autopilot_link_lost_s",
        ),
        (
            "person_lost_s = 3.0",
            "person_lost_s = 1e-320",
            "failsafe.person_lost_s",
        ),
        ("plan_stale_s = 1.0", "plan_stale_s = 1e20", "limits.plan_stale_s"),
        // Below 3 state periods every late state would hold the fleet (review s7 N2).
        (
            "teammate_stale_s = 1.0",
            "teammate_stale_s = 0.2",
            "limits.teammate_stale_s",
        ),
        (
            "network_land_s = 20.0",
            "network_land_s = 1e20",
            "failsafe.network_land_s",
        ),
    ] {
        assert!(base.contains(from), "fixture lacks {from}");
        assert_eq!(invalid_field(&base.replacen(from, to, 1)), field, "{to}");
    }
}

/// The vehicle's MAVLink system id is required (no silent default of 1 that binds a
/// companion to whichever autopilot speaks first) and the hil configs name their MAV's.
#[test]
fn the_vehicle_system_id_is_required_and_per_mav() {
    let base = hil1();
    let without = base.replacen("system_id = 1\n", "", 1);
    assert_ne!(without, base);
    match CompanionConfig::from_toml_str(&without) {
        Err(ConfigError::Parse(e)) => assert!(e.contains("system_id"), "{e}"),
        other => panic!("expected a parse error naming system_id, got {other:?}"),
    }
    for i in 1..=3u8 {
        let c = CompanionConfig::load(&config_dir().join(format!("hil-mav{i}.toml"))).unwrap();
        assert_eq!(c.autopilot.system_id, i);
        assert_eq!(c.autopilot.autopilot_component_id, 1);
        assert_eq!(c.autopilot.component_id, 191);
    }
}

/// m1 (flight review): the link failsafe time must outlast a lost 1 Hz HEARTBEAT (≥ 2.5 s)
/// and the link's own heartbeat timeout; an image-dir fps must be a real rate.
#[test]
fn the_link_failsafe_outlasts_a_missed_heartbeat_and_fps_is_a_rate() {
    let base = hil1();
    for to in ["autopilot_link_lost_s = 1.0", "autopilot_link_lost_s = 0.2"] {
        assert_eq!(
            invalid_field(&base.replacen("autopilot_link_lost_s = 3.0", to, 1)),
            "failsafe.autopilot_link_lost_s",
            "{to}"
        );
    }
    let slow_hb = base.replacen("heartbeat_timeout_s = 3.0", "heartbeat_timeout_s = 5.0", 1);
    assert_eq!(invalid_field(&slow_hb), "failsafe.autopilot_link_lost_s");
    let dir_source = base.replacen(
        "source = { kind = \"hil\" }",
        "source = { kind = \"image_dir\", path = \"photos\", fps = 1e-320 }",
        1,
    );
    assert_ne!(dir_source, base);
    assert_eq!(invalid_field(&dir_source), "camera.source.fps");
}

/// Review s7 m1/m6: the silent-teammate escalation time and the teammates' speed bound have
/// defaults (30 s; 13 m/s ≥ PX4's `MPC_XY_VEL_MAX` 12 m/s with a 3 m/s climb) and sane ranges:
/// the speed at least this fleet's own limits, the escalation long enough for the operator.
#[test]
fn the_silent_teammate_escalation_and_the_teammate_speed_are_bounded() {
    let base = hil1();
    let cfg = CompanionConfig::from_toml_str(&base).expect("hil-mav1 parses");
    assert_eq!(cfg.failsafe.teammate_silent_escalate_s, 30.0);
    assert_eq!(cfg.limits.teammate_max_speed_mps, 13.0);
    for (after, added, field) in [
        (
            "plan_stale_s = 1.0",
            "teammate_max_speed_mps = 4.0",
            "limits.teammate_max_speed_mps",
        ),
        (
            "plan_stale_s = 1.0",
            "teammate_max_speed_mps = 1e20",
            "limits.teammate_max_speed_mps",
        ),
        (
            "plan_stale_s = 1.0",
            "teammate_max_speed_mps = nan",
            "limits.teammate_max_speed_mps",
        ),
        (
            "search_yaw_rate_deg_s = 20.0",
            "teammate_silent_escalate_s = 1.0",
            "failsafe.teammate_silent_escalate_s",
        ),
        (
            "search_yaw_rate_deg_s = 20.0",
            "teammate_silent_escalate_s = 1e20",
            "failsafe.teammate_silent_escalate_s",
        ),
    ] {
        assert!(base.contains(after), "fixture lacks {after}");
        let text = base.replacen(after, &format!("{after}\n{added}"), 1);
        assert_eq!(invalid_field(&text), field, "{added}");
    }
}
