//! Recovery of unfinished recordings: a tail torn inside a chunk (what the `mcap` writer leaves
//! when killed mid-chunk, and what a kill inside the recorder's one commit write could leave)
//! is cut, the summary and footer are written, and the independent Python reader then reads
//! every complete message in its default mode; by hand (`aircap-companion recover`) and on
//! the next recorder start, which leaves a file another recorder still writes alone.

mod recording_support;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use aircap_companion::recording::recover::{FileState, RecoverError, file_state, recover_file};
use aircap_companion::recording::{Recorder, RecorderOptions, topics};
use aircap_protocol::frames::Quat;
use aircap_protocol::*;

fn state(t: Timestamp) -> VehicleState {
    aircap_protocol::fixtures::vehicle_state(MavId(1), t, [1.0, 2.0, 8.0], Quat::IDENTITY)
}

/// A finished recording of `n` poses (2n messages) in chunks of a few KiB.
fn finished_recording(path: &Path, n: u64) {
    let opts = RecorderOptions {
        chunk_size_bytes: 16 << 10,
        ..RecorderOptions::default()
    };
    let rec = Recorder::start(path, &opts, None).unwrap();
    let t0 = Timestamp::from_secs_f64(1_700_000_000.0);
    for k in 0..n {
        rec.record_vehicle_state(&state(t0.plus_nanos(k as i64 * 10_000_000)));
        if k % 200 == 0 {
            std::thread::sleep(Duration::from_millis(5)); // the writer queue is bounded
        }
    }
    let s = rec.stop().unwrap();
    assert_eq!(s.messages_dropped, 0);
}

/// (opcode, offset, total length) of every top-level record after the magic.
fn records(bytes: &[u8]) -> Vec<(u8, usize, usize)> {
    let mut out = Vec::new();
    let mut at = 8;
    while at + 9 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        out.push((bytes[at], at, 9 + len));
        at += 9 + len;
    }
    out
}

/// Messages the `mcap` crate reads from the bytes up to the first broken record.
fn crate_messages(bytes: &[u8]) -> Vec<(String, u64)> {
    mcap::MessageStream::new(bytes)
        .unwrap()
        .map_while(|m| m.ok())
        .map(|m| (m.channel.topic.clone(), m.log_time))
        .collect()
}

/// Cut a finished file inside its last chunk and put the writer's `u64::MAX` length
/// placeholder in that chunk's header: the state a recorder killed mid-chunk leaves.
fn tear(path: &Path) -> (usize, usize) {
    let bytes = std::fs::read(path).unwrap();
    let recs = records(&bytes);
    let chunks: Vec<_> = recs.iter().filter(|r| r.0 == 0x06).collect();
    assert!(chunks.len() >= 3, "want several chunks, got {}", chunks.len());
    let (_, at, len) = *chunks[chunks.len() - 1];
    let mut torn = bytes[..at + len / 2].to_vec();
    torn[at + 1..at + 9].copy_from_slice(&u64::MAX.to_le_bytes());
    std::fs::write(path, &torn).unwrap();
    (at, chunks.len())
}

#[test]
fn a_torn_tail_is_cut_and_the_summary_written() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("torn_mav1.mcap");
    finished_recording(&path, 3000);
    assert_eq!(file_state(&path).unwrap(), FileState::Finished);
    let whole = crate_messages(&std::fs::read(&path).unwrap());
    let (torn_at, _) = tear(&path);
    assert_eq!(file_state(&path).unwrap(), FileState::Torn);
    // What survives: every message of the complete chunks before the torn one.
    let bytes = std::fs::read(&path).unwrap();
    let expected = crate_messages(&bytes[..torn_at]);
    assert!(
        expected.len() > 1000 && expected.len() < whole.len(),
        "{} of {}",
        expected.len(),
        whole.len()
    );

    let r = recover_file(&path).unwrap().expect("a torn file is recovered");
    println!("{r:?}");
    assert_eq!(r.before, FileState::Torn);
    assert_eq!(r.messages, expected.len() as u64);
    assert!(r.stopped_by.is_some(), "the torn record is reported");
    assert_eq!(file_state(&path).unwrap(), FileState::Finished);
    let recovered = crate_messages(&std::fs::read(&path).unwrap());
    assert_eq!(recovered, expected, "same messages, topics and times, in order");
    // No leftovers, and the independent reader reads it in its default mode with the summary.
    assert!(!path.with_extension("mcap.recovering").exists());
    let py = recording_support::python_counts(&path);
    assert!(py.has_summary);
    assert_eq!(py.make_reader, expected.len() as u64);
    assert_eq!(py.non_seeking, expected.len() as u64);
    let v = recording_support::read_mcap_py(&path);
    assert_eq!(v["truncated"], false);
    assert_eq!(v["topics"][topics::POSE]["schema"], "foxglove.PoseInFrame");
}

#[test]
fn finished_and_foreign_files_are_left_as_they_are() {
    let dir = tempfile::tempdir().unwrap();
    let done = dir.path().join("done_mav1.mcap");
    finished_recording(&done, 100);
    let before = std::fs::read(&done).unwrap();
    assert!(recover_file(&done).unwrap().is_none());
    assert_eq!(std::fs::read(&done).unwrap(), before);

    let text = dir.path().join("notes.mcap");
    std::fs::write(&text, b"not a recording at all, just text").unwrap();
    match recover_file(&text) {
        Err(RecoverError::NotMcap { path }) => assert!(path.ends_with("notes.mcap")),
        r => panic!("{r:?}"),
    }
    assert_eq!(std::fs::read(&text).unwrap(), b"not a recording at all, just text");
    match recover_file(&dir.path().join("missing.mcap")) {
        Err(RecoverError::Io { path, .. }) => assert!(path.ends_with("missing.mcap")),
        r => panic!("{r:?}"),
    }
}

#[test]
fn the_recover_command_repairs_a_file_by_hand() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("byhand_mav1.mcap");
    finished_recording(&path, 3000);
    tear(&path);
    let out = Command::new(env!("CARGO_BIN_EXE_aircap-companion"))
        .arg("recover")
        .arg(&path)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        text.contains("recovered") && text.contains("torn tail dropped"),
        "{text}"
    );
    assert_eq!(file_state(&path).unwrap(), FileState::Finished);
    // Again: nothing to do, exit 0.
    let out = Command::new(env!("CARGO_BIN_EXE_aircap-companion"))
        .arg("recover")
        .arg(&path)
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("finished already"));
    // A missing file: exit 1 naming it.
    let out = Command::new(env!("CARGO_BIN_EXE_aircap-companion"))
        .args(["recover", "/nonexistent/x.mcap"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/x.mcap"));
}

fn wait_for(what: &str, mut f: impl FnMut() -> bool) {
    // A liveness bound for a loaded 2-core machine, not a speed assertion.
    let t0 = Instant::now();
    while !f() {
        assert!(t0.elapsed() < Duration::from_secs(30), "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn the_next_start_recovers_its_neighbours_but_not_a_live_recording() {
    let dir = tempfile::tempdir().unwrap();
    let torn = dir.path().join("old_mav1.mcap");
    finished_recording(&torn, 3000);
    tear(&torn);
    // Another recorder is writing in the same directory (three companions can share one).
    let live_path: PathBuf = dir.path().join("live_mav2.mcap");
    let opts = RecorderOptions {
        flush_interval_s: 0.05,
        ..RecorderOptions::default()
    };
    let live = Recorder::start(&live_path, &opts, None).unwrap();
    let t0 = Timestamp::from_secs_f64(1_700_000_000.0);
    live.record_vehicle_state(&state(t0));
    wait_for("the live recorder's first commit", || {
        live.stats().messages_written.load(std::sync::atomic::Ordering::Relaxed) == 2
    });
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(file_state(&live_path).unwrap(), FileState::NoSummary);
    // Recovering the live file by hand is refused.
    match recover_file(&live_path) {
        Err(RecoverError::Locked { .. }) => {}
        r => panic!("{r:?}"),
    }

    let new = Recorder::start(&dir.path().join("new_mav1.mcap"), &RecorderOptions::default(), None).unwrap();
    wait_for("the torn neighbour recovered", || {
        file_state(&torn).is_ok_and(|s| s == FileState::Finished)
    });
    assert!(recording_support::python_counts(&torn).has_summary);
    // The live recording was not touched and goes on.
    assert_eq!(file_state(&live_path).unwrap(), FileState::NoSummary);
    for k in 1..100 {
        live.record_vehicle_state(&state(t0.plus_nanos(k * 10_000_000)));
    }
    let s = live.stop().unwrap();
    assert_eq!(s.messages, 200);
    assert_eq!(file_state(&live_path).unwrap(), FileState::Finished);
    assert_eq!(recording_support::python_counts(&live_path).make_reader, 200);
    new.stop().unwrap();
}

#[test]
fn a_start_recovers_only_its_own_mavs_files() {
    use aircap_companion::recording::recover::recording_mav;
    assert_eq!(recording_mav(Path::new("d/s_mav3.mcap")), Some(3));
    assert_eq!(recording_mav(Path::new("d/s_x_mav12-2.mcap")), Some(12));
    assert_eq!(recording_mav(Path::new("d/truth.mcap")), None);
    assert_eq!(recording_mav(Path::new("d/s_mav.mcap")), None);
    assert_eq!(recording_mav(Path::new("d/s_mav1-x.mcap")), None);
    let dir = tempfile::tempdir().unwrap();
    // Torn files a start must not rewrite: another MAV's, and another program's (the hil's
    // truth recording is an unfinished MCAP while the simulator runs, in the same folder).
    let other = dir.path().join("old_mav2.mcap");
    let truth = dir.path().join("truth.mcap");
    let own = dir.path().join("old_mav1-1.mcap");
    for p in [&other, &truth, &own] {
        finished_recording(p, 2000);
        tear(p);
    }
    let other_bytes = std::fs::read(&other).unwrap();
    let truth_bytes = std::fs::read(&truth).unwrap();
    let new = Recorder::start(&dir.path().join("new_mav1.mcap"), &RecorderOptions::default(), None).unwrap();
    wait_for("this MAV's torn file recovered", || {
        file_state(&own).is_ok_and(|s| s == FileState::Finished)
    });
    new.stop().unwrap();
    assert_eq!(
        std::fs::read(&other).unwrap(),
        other_bytes,
        "another MAV's file was rewritten"
    );
    assert_eq!(
        std::fs::read(&truth).unwrap(),
        truth_bytes,
        "a foreign MCAP file was rewritten"
    );
}
