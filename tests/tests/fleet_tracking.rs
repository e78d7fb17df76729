//! The main job's tracking, as real processes: `aircap-hil` (3 MAVs, rendered cameras, the
//! walking person), three `aircap-companion`s from the example hil configs (perception on, the
//! sim detector on the hil frames' truth boxes so that the test needs no ONNX model and little
//! CPU, offset following), `aircap-gcs` for takeoff and follow,
//! and `aircap-eval-tracking`, which must find every MAV's median horizontal error below a
//! bound, the tracks Tracking, and — from the hil's vehicle truth — the formation flown: each
//! MAV near its 8 m slot, evenly spread around the person, never closer than the separation.

mod companion_support;

use std::process::{Command, Stdio};
use std::time::Duration;

use aircap_tests::{ChildGuard, bin_path, workspace_root};
use aircap_transport::free_loopback_port;
use companion_support::{GcsCli, free_mavlink_base, hil_companion_config, spawn_companions};

const MEDIAN_ERROR_BOUND_M: f64 = 1.0;
/// Measured in session 6 (two runs while two other cargo builds loaded the 2 cores, the CI
/// condition): every MAV 100 % Tracking, horizontal median 0.73–0.78 m, p95 1.11–1.26 m (README,
/// idle machine: 0.48 / 1.17 m). The bounds keep a margin for a busier CI machine, where the
/// error grows with the detector's latency: the median 1.0 m (+28 % over the worst run), the
/// p95 2.5 m (tails move most under load), Tracking ≥ 95 % (was 80 %: a track lost for more
/// than 1 s of the 25 s fails).
const TRACKING_MIN_PERCENT: f64 = 95.0;
const P95_ERROR_BOUND_M: f64 = 2.5;

/// The test's changes to the hil companion configs (beyond `hil_companion_config`'s).
fn config_extra(i: u16) -> Vec<(String, String)> {
    vec![
        // 320×240 frames (the hil renders them with --camera-size): the same 70° camera.
        (
            "width_px = 640, height_px = 480, fx_px = 456.96, fy_px = 456.96, cx_px = 320.0, cy_px = 240.0".to_string(),
            "width_px = 320, height_px = 240, fx_px = 228.48, fy_px = 228.48, cx_px = 160.0, cy_px = 120.0".to_string(),
        ),
        (
            "detector = { kind = \"onnx\", model = \"detectors/ssd_mobilenetv2_oidv4.toml\", threads = 1 }".to_string(),
            format!("detector = {{ kind = \"sim\", seed = {i} }}"),
        ),
    ]
}

#[test]
fn three_companion_processes_track_the_walking_person() {
    let dir = tempfile::tempdir().unwrap();
    let base = free_mavlink_base();
    let hub = free_loopback_port();
    let mut hil_cmd = Command::new(bin_path("aircap-hil").unwrap());
    hil_cmd
        .current_dir(workspace_root())
        .args(["--mavlink-base-port", &base.to_string()])
        .args(["--zenoh-listen", &hub.to_string()])
        .args(["--gps-fix-after-s", "1", "--camera-size", "320x240"])
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    let _hil = ChildGuard::spawn("aircap-hil", &mut hil_cmd).unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let configs: Vec<_> = (1..=3u16)
        .map(|i| {
            let port = base + 10 * (i - 1);
            hil_companion_config(
                dir.path(),
                i,
                port,
                free_loopback_port(),
                hub,
                &dir.path().join("rec"),
                &config_extra(i),
            )
        })
        .collect();
    let _companions = spawn_companions(&configs);
    let cli = GcsCli::new(hub);
    let gcs = |args: &[&str]| cli.run(args);
    let connect = cli.connect.clone();
    // The three companions answer through the hub.
    cli.wait_for_companions(3, Duration::from_secs(60));
    let (ok, text) = gcs(&["cmd", "takeoff", "8", "--timeout-s", "90", "--wait", "completed"]);
    assert!(ok && text.matches("Completed").count() == 3, "takeoff: {text}");
    let (ok, text) = gcs(&["cmd", "follow"]);
    assert!(ok, "follow: {text}");

    let csv = dir.path().join("tracking.csv");
    let out = Command::new(bin_path("aircap-eval-tracking").unwrap())
        .args(["--fleet", "aircap", "--connect", &connect])
        .args(["--duration-s", "25", "--warmup-s", "8"])
        .args(["--max-median-error-m", &MEDIAN_ERROR_BOUND_M.to_string()])
        .args(["--min-separation-m", "3.0"])
        .arg("--csv")
        .arg(&csv)
        .stderr(Stdio::inherit())
        .output()
        .unwrap();
    let table = String::from_utf8_lossy(&out.stdout).to_string();
    eprintln!("{table}");
    assert!(
        out.status.success(),
        "median error above {MEDIAN_ERROR_BOUND_M} m, or nothing to evaluate:\n{table}"
    );
    // Every MAV evaluated, and its track Tracking most of the time.
    let rows: Vec<&str> = table
        .lines()
        // The tracking table's rows (the health table's rows below it have no percentage).
        .filter(|l| l.starts_with("mav") && l.split_whitespace().count() > 5 && l.contains('%'))
        .collect();
    assert_eq!(rows.len(), 3, "{table}");
    for row in rows {
        let tracking: f64 = row
            .split_whitespace()
            .nth(2)
            .and_then(|c| c.trim_end_matches('%').parse().ok())
            .unwrap_or_else(|| panic!("no tracking column in {row:?}"));
        assert!(tracking >= TRACKING_MIN_PERCENT, "{row}");
        let p95: f64 = row
            .split_whitespace()
            .nth(5)
            .and_then(|c| c.parse().ok())
            .unwrap_or_else(|| panic!("no horizontal p95 column in {row:?}"));
        assert!(
            p95 < P95_ERROR_BOUND_M,
            "horizontal p95 {p95} m ≥ {P95_ERROR_BOUND_M} m: {row}"
        );
    }
    // The formation: each MAV's median horizontal distance to the person near the 8 m radius,
    // and the smallest angular gap near 120° most of the time. The formation MPC plans about
    // the fused estimate (0.8 m median, 1.5 m max error here) of a walking person, and the
    // distance is measured to the true person: medians of 7.5–10.0 m were measured in three
    // runs (session 3, the MAVs sit outside the circle while the person walks), so 8 −2.5/+3 m.
    let formation: Vec<Vec<&str>> = table
        .lines()
        .map(|l| l.split_whitespace().collect::<Vec<_>>())
        .filter(|w| w.len() == 5 && w[0].starts_with("mav") && w[2] == "m")
        .collect();
    assert_eq!(formation.len(), 3, "{table}");
    for w in &formation {
        let d: f64 = w[1].parse().unwrap();
        assert!(
            (5.5..=11.0).contains(&d),
            "{} flew {d} m from the person:\n{table}",
            w[0]
        );
    }
    let gap: f64 = table
        .lines()
        .find(|l| l.starts_with("closest MAV pair"))
        .and_then(|l| l.rsplit("median ").next())
        .and_then(|g| g.trim_end_matches('°').parse().ok())
        .unwrap_or_else(|| panic!("no angular gap in\n{table}"));
    assert!(gap > 90.0, "smallest angular gap median {gap}° (120° when even)");
    let lines = std::fs::read_to_string(&csv).unwrap().lines().count();
    assert!(lines > 300, "the CSV has {lines} lines");
    let _ = gcs(&["cmd", "land", "--timeout-s", "60", "--wait", "completed"]);
}
