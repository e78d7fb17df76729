//! The simulation clock end to end, with real processes: `aircap-hil --clock sim` (lockstep:
//! the world waits for its renderers) and three `aircap-companion`s with `[clock] source =
//! "sim"` record a short capture on the ground. Asserts that every MAV's recording holds
//! ≥ 95 % of the configured camera rate × the recorded sim span (read back with the project's
//! MCAP reader), that the recorded image stamps are sim time (each is one of the hil's own
//! shutter times from its truth recording), and that the sim ran in sim time, not wall time.

mod companion_support;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicI64, Ordering};
use std::time::{Duration, Instant};

use aircap_groundstation::offline::range::TimeRange;
use aircap_groundstation::offline::reference::Reference;
use aircap_groundstation::offline::session::{index_recording, mav_from_file_name};
use aircap_protocol::keys::{FleetKeys, Node, Topic};
use aircap_protocol::{MavId, SimClock};
use aircap_tests::{ChildGuard, bin_path, workspace_root};
use aircap_transport::{TypedSubscriber, ZenohEndpoints, free_loopback_port, open_session};
use companion_support::{GcsCli, free_mavlink_base, hil_companion_config};

/// Sim seconds recorded.
const RECORD_SIM_S: f64 = 5.0;

/// The newest sim time heard from the hil (and the wall time it was first heard), on a thread.
fn watch_sim_clock(hub: u16, newest_ns: Arc<AtomicI64>, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async move {
            let session = open_session(&ZenohEndpoints::loopback(0, &[hub])).await.unwrap();
            let keys = FleetKeys::new("aircap").unwrap();
            let mut sub = TypedSubscriber::<SimClock>::new(&session, keys.key(Node::Simulator, Topic::SimClock))
                .await
                .unwrap();
            while !stop.load(Ordering::Relaxed) {
                if let Ok(Some(r)) = tokio::time::timeout(Duration::from_millis(200), sub.recv()).await {
                    newest_ns.fetch_max(r.msg.sim_time.as_nanos(), Ordering::Relaxed);
                }
            }
        })
    })
}

/// Waits until the sim clock reads at least `ns`; fails (naming it) after `timeout` of wall time.
fn wait_sim(newest_ns: &AtomicI64, ns: i64, timeout: Duration, what: &str) {
    let t0 = Instant::now();
    while newest_ns.load(Ordering::Relaxed) < ns {
        assert!(t0.elapsed() < timeout, "sim clock never reached {what} in {timeout:?}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn recordings(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    v.sort();
    v
}

#[test]
fn lockstep_hil_and_sim_clock_companions_record_the_full_camera_rate() {
    let dir = tempfile::tempdir().unwrap();
    let base = free_mavlink_base();
    let hub = free_loopback_port();
    let rec_dir = dir.path().join("rec");
    let truth = dir.path().join("truth.mcap");
    let hil_out = dir.path().join("hil.out");

    let hil = ChildGuard::spawn(
        "aircap-hil",
        Command::new(bin_path("aircap-hil").unwrap())
            .current_dir(workspace_root())
            .args(["--clock", "sim", "--mavlink-base-port", &base.to_string()])
            .args(["--zenoh-listen", &hub.to_string(), "--gps-fix-after-s", "1"])
            .arg("--truth-record")
            .arg(&truth)
            .stdout(std::fs::File::create(&hil_out).unwrap())
            .stderr(Stdio::null()),
    )
    .unwrap();
    let configs: Vec<PathBuf> = (1..=3u16)
        .map(|i| {
            // The simulated detector (ground-truth boxes): this test is about the clock and the
            // recorder, not about the ONNX detector's CPU load.
            let extra = [(
                "detector = { kind = \"onnx\", model = \"detectors/ssd_mobilenetv2_oidv4.toml\", threads = 1 }"
                    .to_string(),
                "detector = { kind = \"sim\", seed = 1 }".to_string(),
            )];
            let p = hil_companion_config(
                dir.path(),
                i,
                base + 10 * (i - 1),
                free_loopback_port(),
                hub,
                &rec_dir,
                &extra,
            );
            // Every time of the companion from the hil's sim clock.
            let text = std::fs::read_to_string(&p).unwrap() + "\n[clock]\nsource = \"sim\"\n";
            std::fs::write(&p, text).unwrap();
            p
        })
        .collect();
    // The recorder's summary (images written / dropped) at info, to tell where a loss was.
    let companions: Vec<ChildGuard> = configs
        .iter()
        .map(|cfg| {
            ChildGuard::spawn(
                "aircap-companion",
                Command::new(bin_path("aircap-companion").unwrap())
                    .current_dir(workspace_root())
                    .arg("--config")
                    .arg(cfg)
                    .env("RUST_LOG", "warn,aircap_companion::daemon=info,zenoh=error")
                    .stdout(Stdio::null())
                    .stderr(Stdio::inherit()),
            )
            .unwrap()
        })
        .collect();
    let gcs = GcsCli::new(hub);
    gcs.wait_for_companions(3, Duration::from_secs(120));

    let newest = Arc::new(AtomicI64::new(0));
    let stop = Arc::new(AtomicBool::new(false));
    let watcher = watch_sim_clock(hub, newest.clone(), stop.clone());
    wait_sim(&newest, 1, Duration::from_secs(30), "its first value");

    let (ok, out) = gcs.run(&[
        "cmd",
        "record-start",
        "simclock",
        "--wait",
        "completed",
        "--timeout-s",
        "60",
    ]);
    assert!(ok && out.matches("Completed").count() == 3, "record-start: {out}");
    let started_ns = newest.load(Ordering::Relaxed);
    let wall0 = Instant::now();
    wait_sim(
        &newest,
        started_ns + (RECORD_SIM_S * 1e9) as i64,
        Duration::from_secs(300),
        "the end of the capture",
    );
    let wall_s = wall0.elapsed().as_secs_f64();
    let (ok, out) = gcs.run(&["cmd", "record-stop", "--wait", "completed", "--timeout-s", "60"]);
    assert!(ok && out.matches("Completed").count() == 3, "record-stop: {out}");
    stop.store(true, Ordering::Relaxed);
    watcher.join().unwrap();
    // SIGINT: the companions log their recorders' summaries.
    for c in &companions {
        let _ = Command::new("kill").args(["-INT", &c.pid().to_string()]).status();
    }
    std::thread::sleep(Duration::from_secs(2));
    drop(companions);
    // SIGINT: the hil closes its truth file and prints its per-MAV frame counts.
    let status = Command::new("kill")
        .args(["-INT", &hil.pid().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let t0 = Instant::now();
    let hil_text = loop {
        let text = std::fs::read_to_string(&hil_out).unwrap();
        if text.contains("aircap-hil: mav3 frames rendered") {
            break text;
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "the hil did not finish: {text}");
        std::thread::sleep(Duration::from_millis(200));
    };
    drop(hil);
    eprintln!(
        "{}",
        hil_text
            .lines()
            .filter(|l| l.starts_with("aircap-hil: "))
            .collect::<Vec<_>>()
            .join("\n")
    );
    assert!(hil_text.contains("dropped 0"), "lockstep dropped captures: {hil_text}");

    let reference = Reference::load(&truth).unwrap();
    let camera_hz = aircap_hil::scenario::Scenario::default_scenario().camera.rate_hz;
    let files = recordings(&rec_dir);
    assert_eq!(files.len(), 3, "{files:?}");
    let record_end_ns = newest.load(Ordering::Relaxed);
    let mut sim_span_s = 0.0f64;
    for f in &files {
        let mav = mav_from_file_name(f).unwrap_or_else(|| panic!("no MAV in {}", f.display()));
        let (rec, skipped) = index_recording(f, &TimeRange::ALL).unwrap();
        assert!(skipped.is_empty(), "{skipped:?}");
        let stamps = &rec.image_stamps;
        assert!(stamps.len() > 10, "{mav}: {} images", stamps.len());
        let (first, last) = (stamps[0], *stamps.last().unwrap());
        let span_s = last.seconds_since(first);
        sim_span_s = sim_span_s.max(span_s);
        let expected = camera_hz * span_s + 1.0;
        let share = stamps.len() as f64 / expected;
        let rendered = rendered_for(&hil_text, mav);
        eprintln!(
            "{mav}: recorded {} images over {span_s:.2} sim s, configured {camera_hz} Hz → {expected:.0} ({:.1} %), rendered in the whole run {rendered}",
            stamps.len(),
            share * 100.0
        );
        assert!(
            share >= 0.95,
            "{mav}: {} images over {span_s:.2} s = {:.1} % of {camera_hz} Hz",
            stamps.len(),
            share * 100.0
        );
        assert!(rendered >= stamps.len() as u64, "{mav}: recorded more than rendered");
        // Sim time: every recorded stamp is one of the hil's shutter times for this MAV, and
        // lies within the sim clock's span of the recording.
        let shutters: std::collections::BTreeSet<i64> = reference
            .capture_records
            .get(&mav)
            .unwrap_or_else(|| panic!("no shutters of {mav} in the truth"))
            .iter()
            .map(|c| c.stamp.as_nanos())
            .collect();
        let foreign = stamps.iter().filter(|s| !shutters.contains(&s.as_nanos())).count();
        assert_eq!(foreign, 0, "{mav}: {foreign} image stamps are not hil shutter times");
        assert!(
            first.as_nanos() >= started_ns - 1_000_000_000 && last.as_nanos() <= record_end_ns,
            "{mav}: images {first}..{last} outside the sim clock's {started_ns}..{record_end_ns}"
        );
    }
    // The companions ran on the sim clock: the recording spans sim seconds, whatever wall time
    // that took (on a 2-core machine many times more).
    eprintln!(
        "capture: {sim_span_s:.2} sim s in {wall_s:.1} wall s (real-time factor {:.2})",
        sim_span_s / wall_s
    );
    assert!(sim_span_s >= RECORD_SIM_S * 0.9, "recorded only {sim_span_s:.2} sim s");
}

/// `aircap-hil: mav<N> frames rendered <n>` from the hil's output.
fn rendered_for(text: &str, mav: MavId) -> u64 {
    let prefix = format!("aircap-hil: mav{} frames rendered ", mav.0);
    text.lines()
        .find_map(|l| l.strip_prefix(&prefix))
        .and_then(|n| n.trim().parse().ok())
        .unwrap_or_else(|| panic!("the hil printed no frame count for {mav}"))
}
