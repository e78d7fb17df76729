//! MCAP recording: read back with the `mcap` crate and the independent Python reader (required:
//! scripts/setup.sh installs it), crash safety under `kill -9` checked with that reader in its
//! default modes, and a write error that stops only the recording.

mod recording_support;

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::atomic::Ordering;
use std::time::Duration;

use aircap_companion::camera::CapturedFrame;
use aircap_companion::recording::{Recorder, RecorderOptions, schemas, topics};
use aircap_protocol::camera::Intrinsics;
use aircap_protocol::frames::{CameraMount, Quat};
use aircap_protocol::*;

fn state(t: Timestamp) -> VehicleState {
    aircap_protocol::fixtures::vehicle_state(MavId(1), t, [1.0, 2.0, 8.0], Quat::IDENTITY)
}

fn frame(t: Timestamp, seq: u64) -> CapturedFrame {
    let (w, h) = (160u32, 120u32);
    let data = (0..w * h * 3).map(|i| ((i as u64 + seq * 7) % 251) as u8).collect();
    CapturedFrame {
        stamp: t,
        seq,
        width_px: w,
        height_px: h,
        encoding: ImageEncoding::Rgb8,
        data,
        truth: None,
    }
}

fn calibration() -> CameraCalibration {
    CameraCalibration {
        mav: MavId(1),
        camera: "cam0".into(),
        intrinsics: Intrinsics::from_hfov(160, 120, 1.2),
        mount: CameraMount::pitched(0.7, 0.0, [0.1, 0.0, 0.05]),
    }
}

/// (topic, schema name, log time ns) of every message readable from a possibly truncated file.
fn read_back(path: &Path) -> Vec<(String, String, u64)> {
    let bytes = std::fs::read(path).unwrap();
    let mut out = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        match m {
            Ok(m) => out.push((
                m.channel.topic.clone(),
                m.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default(),
                m.log_time,
            )),
            Err(_) => break, // the torn tail of a killed recording
        }
    }
    out
}

#[test]
fn a_finished_recording_reads_back_with_named_schemas() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s_mav1.mcap");
    let rec = Recorder::start(&path, &RecorderOptions::default(), Some(&calibration())).unwrap();
    let t0 = Timestamp::from_secs_f64(1_700_000_000.0);
    for k in 0..100 {
        rec.record_vehicle_state(&state(t0.plus_secs(k as f64 * 0.01)));
    }
    for k in 0..10 {
        rec.record_image(&frame(t0.plus_secs(k as f64 * 0.1), k), "cam0");
        // Let the encoder keep up (the queue is small by design).
        std::thread::sleep(Duration::from_millis(20));
    }
    rec.record_json(
        topics::DETECTIONS,
        schemas::aircap("PersonDetections"),
        t0,
        &serde_json::json!({"detections": []}),
    );
    let summary = rec.stop().unwrap();
    assert_eq!(summary.images_dropped, 0);
    let msgs = read_back(&path);
    let count = |topic: &str, schema: &str| msgs.iter().filter(|m| m.0 == topic && m.1 == schema).count();
    assert_eq!(count(topics::POSE, "foxglove.PoseInFrame"), 100);
    assert_eq!(count(topics::STATE, "aircap.VehicleState"), 100);
    assert_eq!(count(topics::IMAGE, "foxglove.CompressedImage"), 10);
    assert_eq!(count(topics::CALIBRATION, "foxglove.CameraCalibration"), 1);
    assert_eq!(count(topics::DETECTIONS, "aircap.PersonDetections"), 1);

    // The image payload is a JPEG that decodes to the frame's size.
    let bytes = std::fs::read(&path).unwrap();
    let img = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .find(|m| m.channel.topic == topics::IMAGE)
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&img.data).unwrap();
    assert_eq!(v["format"], "jpeg");
    use base64::Engine;
    let jpeg = base64::engine::general_purpose::STANDARD
        .decode(v["data"].as_str().unwrap())
        .unwrap();
    let decoded = image::load_from_memory(&jpeg).unwrap();
    assert_eq!((decoded.width(), decoded.height()), (160, 120));

    // The independent reader agrees, in its default mode, with the summary.
    let v = recording_support::read_mcap_py(&path);
    assert_eq!(v["topics"][topics::POSE]["count"], 100);
    assert_eq!(v["topics"][topics::IMAGE]["schema"], "foxglove.CompressedImage");
    assert_eq!(v["truncated"], false);
    assert_eq!(v["summary"], true);
    let py = recording_support::python_counts(&path);
    assert_eq!(py.make_reader, msgs.len() as u64);
    assert_eq!(py.non_seeking, msgs.len() as u64);
    assert!(py.has_summary);
}

#[test]
fn a_write_error_stops_only_the_recording_with_an_alert() {
    // Linux always has /dev/full (a device whose writes fail with ENOSPC); missing, the
    // container lacks the standard devices and the test says so.
    assert!(
        Path::new("/dev/full").exists(),
        "/dev/full is missing: this test needs the standard Linux device nodes (mknod -m 666 /dev/full c 1 7)"
    );
    let opts = RecorderOptions {
        flush_interval_s: 0.05,
        ..RecorderOptions::default()
    };
    let rec = Recorder::start(Path::new("/dev/full"), &opts, None).unwrap();
    let t0 = Timestamp::from_secs_f64(10.0);
    let mut k = 0;
    // Keep "flying": record calls never block or panic while the disk is full.
    while !rec.is_failed() && k < 100_000 {
        rec.record_vehicle_state(&state(t0.plus_secs(k as f64 * 0.01)));
        k += 1;
        if k % 100 == 0 {
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    assert!(rec.is_failed(), "writing to /dev/full must fail");
    let alert = rec.take_alert().unwrap();
    assert_eq!(alert.code, "recording.disk_full", "{alert:?}");
    assert_eq!(alert.severity, Severity::Critical);
    assert!(rec.take_alert().is_none(), "the alert is raised once");
    rec.record_vehicle_state(&state(t0)); // still harmless
    assert!(rec.stop().is_err());
}

const CHILD_ENV: &str = "AIRCAP_RECORDING_CRASH_CHILD";

/// The child half of the kill -9 test: records at 100 Hz pose + 40 Hz images until killed,
/// printing the last stamp it has handed to the recorder.
#[test]
#[ignore = "the child process of after_kill_9_everything_but_the_last_second_reads_back, which runs it"]
fn crash_child() {
    let Ok(path) = std::env::var(CHILD_ENV) else { return };
    let opts = RecorderOptions {
        flush_interval_s: 0.5,
        ..RecorderOptions::default()
    };
    let rec = Recorder::start(Path::new(&path), &opts, Some(&calibration())).unwrap();
    let t0 = Timestamp::from_secs_f64(1_700_000_000.0);
    let mut k: u64 = 0;
    loop {
        let t = t0.plus_nanos(k as i64 * 10_000_000);
        rec.record_vehicle_state(&state(t));
        if k.is_multiple_of(25) {
            rec.record_image(&frame(t, k / 25), "cam0");
        }
        println!("{}", t.as_nanos());
        k += 1;
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn after_kill_9_everything_but_the_last_second_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("crash_mav1.mcap");
    let exe = std::env::current_exe().unwrap();
    let mut child = Command::new(exe)
        .args(["--exact", "crash_child", "--ignored", "--nocapture", "--test-threads=1"])
        .env(CHILD_ENV, &path)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let mut first: Option<u64> = None;
    let mut last = 0u64;
    // About 3 s of recording (300 pose samples), then SIGKILL.
    for line in lines.by_ref() {
        let Ok(line) = line else { break };
        let Ok(t) = line.trim().parse::<u64>() else { continue };
        first.get_or_insert(t);
        last = t;
        if t - first.unwrap() >= 3_000_000_000 {
            break;
        }
    }
    // SAFETY-free: kill(2) through the standard library sends SIGKILL.
    child.kill().unwrap();
    let _ = child.wait();
    let msgs = read_back(&path);
    let poses: Vec<u64> = msgs.iter().filter(|m| m.0 == topics::POSE).map(|m| m.2).collect();
    assert!(!poses.is_empty(), "nothing readable after kill -9");
    let newest = *poses.iter().max().unwrap();
    let lost_s = (last - newest) as f64 * 1e-9;
    assert!(
        lost_s <= 1.0,
        "lost {lost_s:.2} s of data (newest readable pose vs last recorded)"
    );
    // Every pose from the first to the newest readable one is there: no holes.
    let mut sorted = poses.clone();
    sorted.sort_unstable();
    assert_eq!(sorted[0], 1_700_000_000_000_000_000, "the first pose survives");
    assert!(
        sorted.windows(2).all(|w| w[1] - w[0] == 10_000_000),
        "a hole in the recovered poses"
    );
    assert!(first.is_some());
    assert!(msgs.iter().any(|m| m.0 == topics::IMAGE), "images survive too");

    // The independent reader, in both default modes, sees every message the crate sees: the
    // file ends with the recorder's provisional footer, not a torn chunk.
    let py = recording_support::python_counts(&path);
    println!(
        "after kill -9: {} messages ({} poses), python {py:?}",
        msgs.len(),
        poses.len()
    );
    assert_eq!(py.make_reader, msgs.len() as u64, "make_reader(...).iter_messages()");
    assert_eq!(
        py.non_seeking,
        msgs.len() as u64,
        "NonSeekingReader(...).iter_messages()"
    );
    assert_eq!(py.poses, poses.len() as u64);
    assert!(!py.has_summary, "a killed recorder wrote no summary");
    let v = recording_support::read_mcap_py(&path);
    assert_eq!(v["messages"], msgs.len() as u64, "read_mcap.py");
    assert_eq!(v["truncated"], false);

    // Recovery adds the summary and keeps every message.
    use aircap_companion::recording::recover::{FileState, file_state, recover_file};
    assert_eq!(file_state(&path).unwrap(), FileState::NoSummary);
    let r = recover_file(&path).unwrap().expect("an unfinished file is recovered");
    assert_eq!(r.messages, msgs.len() as u64);
    assert_eq!(r.stopped_by, None);
    assert_eq!(file_state(&path).unwrap(), FileState::Finished);
    let py = recording_support::python_counts(&path);
    assert!(py.has_summary);
    assert_eq!(py.make_reader, msgs.len() as u64);
    assert_eq!(read_back(&path), msgs, "recovery keeps topics, schemas and times");
}

#[test]
fn at_40_hz_the_default_frame_size_drops_nothing() {
    // 640×480 RGB (the hil default) at 40 Hz for 2 s: the encoder pool must keep up.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rate_mav1.mcap");
    let rec = Recorder::start(&path, &RecorderOptions::default(), None).unwrap();
    let (w, h) = (640u32, 480u32);
    let data: Vec<u8> = (0..w * h * 3)
        .map(|i| ((i / 3 % w) as u8) ^ ((i / 3 / w) as u8))
        .collect();
    let t0 = Timestamp::from_secs_f64(100.0);
    for k in 0..80u64 {
        let f = CapturedFrame {
            stamp: t0.plus_secs(k as f64 / 40.0),
            seq: k,
            width_px: w,
            height_px: h,
            encoding: ImageEncoding::Rgb8,
            data: data.clone(),
            truth: None,
        };
        rec.record_image(&f, "cam0");
        std::thread::sleep(Duration::from_millis(25));
    }
    let dropped = rec.stats().images_dropped.load(Ordering::Relaxed);
    let s = rec.stop().unwrap();
    println!("40 Hz 640x480: written {} dropped {}", s.images, dropped);
    assert_eq!(dropped, 0);
    assert_eq!(s.images, 80);
}
