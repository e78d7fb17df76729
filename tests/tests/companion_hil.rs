//! Real processes over real sockets: `aircap-hil` (ArduPilot-like autopilots over MAVLink UDP,
//! cameras over Zenoh), one `aircap-companion`, and the `aircap-gcs` operator CLI.
//! Take off to 8 m, follow (fixed viewpoint), record 20 s, land; then read the MCAP back
//! with the independent Python reader (`scripts/read_mcap.py`).

use std::net::UdpSocket;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use aircap_tests::{ChildGuard, bin_path, workspace_root};
use aircap_transport::free_loopback_port;

/// A base port with base, base+10 and base+20 free on loopback UDP (the hil's 3 MAVs).
fn free_mavlink_base() -> u16 {
    for _ in 0..200 {
        let base = 20000 + (std::process::id() as u16 % 2000) * 10 + (rand_u16() % 1000) * 10;
        let free = (0..3).all(|i| UdpSocket::bind(("127.0.0.1", base + 10 * i)).is_ok());
        if free {
            return base;
        }
    }
    panic!("no free UDP port range");
}

fn rand_u16() -> u16 {
    (std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .subsec_nanos()
        % 65521) as u16
}

fn gcs(zenoh_ports: &[u16], args: &[&str]) -> Output {
    let mut cmd = Command::new(bin_path("aircap-gcs").unwrap());
    cmd.args(["--fleet", "aircap"]);
    for p in zenoh_ports {
        cmd.args(["--connect", &format!("tcp/127.0.0.1:{p}")]);
    }
    let out = cmd.args(args).stderr(Stdio::inherit()).output().unwrap();
    eprintln!(
        "aircap-gcs {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stdout).trim()
    );
    out
}

fn companion_config(dir: &Path, mav_port: u16, zenoh_listen: u16, zenoh_hil: u16) -> std::path::PathBuf {
    let base = std::fs::read_to_string(workspace_root().join("companion/config/hil-mav1.toml")).unwrap();
    let text = base
        .replace("udpout:127.0.0.1:14550", &format!("udpout:127.0.0.1:{mav_port}"))
        .replace("tcp/127.0.0.1:7451", &format!("tcp/127.0.0.1:{zenoh_listen}"))
        .replace("tcp/127.0.0.1:7447", &format!("tcp/127.0.0.1:{zenoh_hil}"))
        // No ground station heartbeats between CLI calls here: keep the network failsafe out.
        .replace("network_hold_s = 5.0", "network_hold_s = 600.0")
        .replace("network_land_s = 20.0", "network_land_s = 1200.0")
        .replace(
            "dir = \"recordings\"",
            &format!("dir = {:?}", dir.join("rec").display().to_string()),
        );
    let p = dir.join("mav1.toml");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn takeoff_follow_record_land_against_hil() {
    let dir = tempfile::tempdir().unwrap();
    let base = free_mavlink_base();
    let (z_hil, z_comp) = (free_loopback_port(), free_loopback_port());
    let cfg = companion_config(dir.path(), base, z_comp, z_hil);

    let _hil = ChildGuard::spawn(
        "aircap-hil",
        Command::new(bin_path("aircap-hil").unwrap())
            .current_dir(workspace_root())
            .args([
                "--mavlink-base-port",
                &base.to_string(),
                "--zenoh-listen",
                &z_hil.to_string(),
                "--gps-fix-after-s",
                "2",
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::null()),
    )
    .unwrap();
    std::thread::sleep(Duration::from_secs(2));
    let _companion = ChildGuard::spawn(
        "aircap-companion",
        Command::new(bin_path("aircap-companion").unwrap())
            .arg("--config")
            .arg(&cfg)
            .env("RUST_LOG", "info,zenoh=warn")
            .stdout(Stdio::null())
            .stderr(Stdio::inherit()),
    )
    .unwrap();
    std::thread::sleep(Duration::from_secs(3));
    // The CLI attaches to the hil's hub only: a client of one router reaches the companion
    // (a router connected to the hub) through it.
    let z = [z_hil];

    // An independent count of the frames the hil camera publishes for MAV 1.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let camera_counter = {
        let stop = stop.clone();
        std::thread::spawn(move || -> Vec<i64> {
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(1)
                .enable_all()
                .build()
                .unwrap();
            rt.block_on(async move {
                let ep = aircap_transport::ZenohEndpoints::loopback(0, &[z_hil]);
                let session = aircap_transport::open_session(&ep).await.unwrap();
                let keys = aircap_protocol::keys::FleetKeys::new("aircap").unwrap();
                let key = keys.mav(aircap_protocol::MavId(1), aircap_protocol::keys::Topic::Camera);
                let mut sub = aircap_transport::TypedSubscriber::<aircap_protocol::CameraFrame>::new(&session, key)
                    .await
                    .unwrap();
                let mut stamps = Vec::new();
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    if let Ok(Some(r)) = tokio::time::timeout(Duration::from_millis(200), sub.recv()).await {
                        stamps.push(r.msg.stamp.as_nanos());
                    }
                }
                stamps
            })
        })
    };
    let out = gcs(
        &z,
        &[
            "cmd",
            "takeoff",
            "8",
            "--mav",
            "1",
            "--wait",
            "completed",
            "--timeout-s",
            "60",
        ],
    );
    assert!(out.status.success() && String::from_utf8_lossy(&out.stdout).contains("mav1: Completed"));
    let st = String::from_utf8_lossy(&gcs(&z, &["status"]).stdout).to_string();
    assert!(st.contains("Holding"), "{st}");

    assert!(gcs(&z, &["cmd", "follow", "--mav", "1"]).status.success());
    assert!(
        gcs(
            &z,
            &["cmd", "record-start", "hiltest", "--mav", "1", "--wait", "completed"]
        )
        .status
        .success()
    );
    std::thread::sleep(Duration::from_secs(20));
    assert!(
        gcs(&z, &["cmd", "record-stop", "--mav", "1", "--wait", "completed"])
            .status
            .success()
    );
    stop.store(true, std::sync::atomic::Ordering::Relaxed);

    let out = gcs(
        &z,
        &["cmd", "land", "--mav", "1", "--wait", "completed", "--timeout-s", "60"],
    );
    assert!(out.status.success(), "landing did not complete");
    let st = String::from_utf8_lossy(&gcs(&z, &["status"]).stdout).to_string();
    assert!(st.contains("Landed"), "{st}");

    // The independent reader.
    let files: Vec<_> = std::fs::read_dir(dir.path().join("rec"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(files.len(), 1, "{files:?}");
    let py = Command::new("python3")
        .arg(workspace_root().join("scripts/read_mcap.py"))
        .arg(&files[0])
        .arg("--json")
        .output()
        .expect("python3 with the mcap package (scripts/requirements-test.txt)");
    assert!(py.status.success(), "{}", String::from_utf8_lossy(&py.stderr));
    let v: serde_json::Value = serde_json::from_slice(&py.stdout).unwrap();
    eprintln!("{}", serde_json::to_string_pretty(&v["topics"]).unwrap());
    let t = &v["topics"];
    assert_eq!(t["/camera/image"]["schema"], "foxglove.CompressedImage");
    assert_eq!(t["/camera/calibration"]["schema"], "foxglove.CameraCalibration");
    assert_eq!(t["/vehicle/pose"]["schema"], "foxglove.PoseInFrame");
    assert_eq!(t["/vehicle/state"]["schema"], "aircap.VehicleState");
    let pose_hz = t["/vehicle/pose"]["rate_hz"].as_f64().unwrap();
    assert!(pose_hz >= 95.0, "pose rate {pose_hz:.1} Hz");
    // Images: within 2 % of what the camera delivered over the recorded span. (The scenario
    // asks for 35 Hz; a debug-build hil on a loaded 2-core machine renders far fewer, so the
    // camera's real output, counted by an independent subscriber, is the reference.)
    let (first, last) = (
        t["/camera/image"]["first_ns"].as_i64().unwrap(),
        t["/camera/image"]["last_ns"].as_i64().unwrap(),
    );
    let images = t["/camera/image"]["count"].as_f64().unwrap();
    let delivered = camera_counter
        .join()
        .unwrap()
        .iter()
        .filter(|s| (first..=last).contains(s))
        .count() as f64;
    eprintln!(
        "images recorded {images}, delivered by the camera in that span {delivered}, span {:.1} s",
        (last - first) as f64 * 1e-9
    );
    assert!(delivered > 0.0);
    // One-sided: the test's own subscriber can miss frames on a loaded machine (camera frames
    // are published drop-on-congestion; a run here recorded 108 where it saw 105, the recorder
    // reporting none dropped), which only lowers `delivered`. Losing frames in the recorder
    // lowers `images` and is caught; recording more than the camera can make is caught by the
    // scenario's rate over the span.
    assert!(
        images >= 0.98 * delivered,
        "{images} images recorded, {delivered} delivered"
    );
    let span_s = (last - first) as f64 * 1e-9;
    // The hil runs its default scenario here.
    let camera_hz = aircap_hil::scenario::Scenario::default_scenario().camera.rate_hz;
    assert!(
        images <= camera_hz * span_s * 1.02 + 1.0,
        "{images} images in {span_s:.1} s: more than the {camera_hz} Hz camera makes"
    );
}
