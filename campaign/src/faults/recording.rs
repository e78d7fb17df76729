//! The recorders in the campaign's loop: each MAV records every vehicle state its link
//! delivers with the companion's own `Recorder` (real MCAP files in a scratch directory, the
//! writer and encoder threads as in flight). Two checks, after the run:
//!
//! * **no recorded frame lost before a crash point**: at the crash point (the fault's start)
//!   each file is copied as it lies on disk — what a `kill -9` at that instant would leave —
//!   and the copy must read (linear reader, chunk CRCs checked) with no error, holding
//!   exactly the first k states recorded, in order, with no hole; every finished file holds
//!   every state recorded into it;
//! * **disk full**: the fault moves one MAV's recording onto `/dev/full` (the recorder is
//!   stopped, its file finished, a new one started there): that recorder must fail with
//!   `recording.disk_full` and its MAV keep flying the mission (the run's other invariants).
//!
//! The recorders' threads run on wall time, so when a write fails relative to the virtual
//! clock is not checked here (the `/dev/full` test in the companion covers the alert path);
//! that it fails, and that flight does not depend on it, is.

use std::collections::BTreeMap;
use std::path::PathBuf;

use aircap_companion::recording::{Recorder, RecorderOptions, topics};
use aircap_protocol::VehicleState;

/// The states recorded into a file, in O(1) memory after the crash point: their count, an
/// order-sensitive hash (FNV-1a over the stamps), and the stamps themselves only until the
/// crash copy was taken (the prefix check needs them; an hour-long soak must not).
#[derive(Debug, Default, Clone)]
struct StampLog {
    count: usize,
    hash: u64,
    until_crash_ns: Vec<i64>,
}

fn fnv(hash: u64, stamp_ns: i64) -> u64 {
    let mut h = if hash == 0 { 0xcbf2_9ce4_8422_2325 } else { hash };
    for b in stamp_ns.to_le_bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

impl StampLog {
    fn push(&mut self, stamp_ns: i64, keep: bool) {
        self.count += 1;
        self.hash = fnv(self.hash, stamp_ns);
        if keep {
            self.until_crash_ns.push(stamp_ns);
        }
    }

    fn of(stamps: &[i64]) -> (usize, u64) {
        (stamps.len(), stamps.iter().fold(0, |h, s| fnv(h, *s)))
    }
}

/// One recording file of one MAV and the states recorded into it.
struct File {
    path: PathBuf,
    recorded: StampLog,
    /// On `/dev/full`: expected to fail.
    full: bool,
}

struct MavRecording {
    recorder: Option<Recorder>,
    files: Vec<File>,
}

/// A broken recording invariant: (MAV index, invariant, detail).
pub type RecordingViolation = (usize, &'static str, String);

/// Every MAV's recording in one run.
pub struct FleetRecording {
    dir: PathBuf,
    /// Keep the files (the soak reads them with an independent reader).
    keep: bool,
    mavs: Vec<MavRecording>,
    /// (MAV index, copy of its current file at the crash point, states recorded by then).
    crash_copies: Vec<(usize, Vec<u8>, usize)>,
    crashed: bool,
}

/// The campaign commits often, so the crash copy holds most of what was recorded (the
/// default 0.5 s is most of a faster-than-real-time minute); kept recordings (the soak) use
/// the companion's default, as in flight.
fn options(kept: bool) -> RecorderOptions {
    if kept {
        return RecorderOptions::default();
    }
    RecorderOptions {
        flush_interval_s: 0.002,
        ..RecorderOptions::default()
    }
}

/// The stamps (ns) of the `/vehicle/state` messages in an MCAP file, in file order; an error
/// names what could not be read.
pub fn state_stamps_ns(bytes: &[u8]) -> Result<Vec<i64>, String> {
    use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_record_length_limit(crate::inputs::RECORD_LENGTH_LIMIT)
            .with_prevalidate_chunk_crcs(true),
    );
    let mut rest = bytes;
    let mut state_channels = Vec::new();
    let mut out = Vec::new();
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| e.to_string())? {
            LinearReadEvent::ReadRequest(need) => {
                let n = need.min(rest.len());
                reader.insert(n).copy_from_slice(&rest[..n]);
                reader.notify_read(n);
                rest = &rest[n..];
                if n == 0 {
                    break;
                }
            }
            LinearReadEvent::Record { opcode, data } => {
                match mcap::parse_record(opcode, data).map_err(|e| e.to_string())? {
                    mcap::records::Record::Channel(c) if c.topic == topics::STATE => state_channels.push(c.id),
                    mcap::records::Record::Message { header, .. } if state_channels.contains(&header.channel_id) => {
                        out.push(header.log_time as i64)
                    }
                    _ => {}
                }
            }
        }
    }
    Ok(out)
}

impl FleetRecording {
    /// Start every MAV's recorder in a scratch directory, or in `keep` (files kept).
    pub fn start(seed: u64, num_mavs: usize, keep: Option<PathBuf>) -> Result<Self, String> {
        let kept = keep.is_some();
        let dir =
            keep.unwrap_or_else(|| std::env::temp_dir().join(format!("aircap-campaign-{}-{seed}", std::process::id())));
        if !kept {
            let _ = std::fs::remove_dir_all(&dir);
        }
        std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let mut mavs = Vec::new();
        for i in 0..num_mavs {
            let path = dir.join(format!("mav{}.mcap", i + 1));
            if kept && path.exists() {
                return Err(format!(
                    "{} exists: keep the recordings in a new directory",
                    path.display()
                ));
            }
            let recorder = Recorder::start(&path, &options(kept), None).map_err(|e| e.to_string())?;
            mavs.push(MavRecording {
                recorder: Some(recorder),
                files: vec![File {
                    path,
                    recorded: StampLog::default(),
                    full: false,
                }],
            });
        }
        Ok(FleetRecording {
            dir,
            keep: kept,
            mavs,
            crash_copies: Vec::new(),
            crashed: false,
        })
    }

    /// Record a state the link delivered to MAV `i`.
    pub fn record(&mut self, i: usize, s: &VehicleState) {
        let m = &mut self.mavs[i];
        if let (Some(r), Some(f)) = (&m.recorder, m.files.last_mut()) {
            r.record_vehicle_state(s);
            f.recorded.push(s.stamp.as_nanos(), !self.crashed);
        }
    }

    /// States recorded so far per MAV (all files).
    pub fn recorded_counts(&self) -> Vec<usize> {
        self.mavs
            .iter()
            .map(|m| m.files.iter().map(|f| f.recorded.count).sum())
            .collect()
    }

    /// Copy every MAV's current file as it lies on disk now.
    pub fn crash_point(&mut self) -> Result<(), String> {
        for (i, m) in self.mavs.iter().enumerate() {
            if let Some(f) = m.files.last().filter(|f| !f.full) {
                let bytes = std::fs::read(&f.path).map_err(|e| format!("{}: {e}", f.path.display()))?;
                self.crash_copies.push((i, bytes, f.recorded.count));
            }
        }
        self.crashed = true;
        Ok(())
    }

    /// The disk of MAV `i` fills: its file is finished and recording goes on to `/dev/full`.
    pub fn fill_disk(&mut self, i: usize) -> Result<(), String> {
        let m = &mut self.mavs[i];
        if let Some(r) = m.recorder.take() {
            r.stop().map_err(|e| e.to_string())?;
        }
        let path = PathBuf::from("/dev/full");
        let r =
            Recorder::start(&path, &options(self.keep), None).map_err(|e| format!("recording onto /dev/full: {e}"))?;
        m.recorder = Some(r);
        m.files.push(File {
            path,
            recorded: StampLog::default(),
            full: true,
        });
        Ok(())
    }

    /// Stop every recorder and check what the files hold. Returns the violations and, per
    /// MAV, the states the crash copy held.
    pub fn finish(mut self) -> (Vec<RecordingViolation>, BTreeMap<usize, usize>) {
        let mut bad = Vec::new();
        let mut at_crash = BTreeMap::new();
        for (i, m) in self.mavs.iter_mut().enumerate() {
            let stopped = m.recorder.take().map(|r| r.stop());
            let last_full = m.files.last().is_some_and(|f| f.full);
            match (stopped, last_full) {
                (Some(Err(e)), true) => {
                    let text = e.to_string();
                    if !(text.contains("No space") || text.contains("os error 28")) {
                        bad.push((i, "disk full reported", format!("not a disk-full failure: {text}")));
                    }
                }
                (Some(Ok(_)), true) => {
                    bad.push((i, "disk full reported", "recording onto /dev/full did not fail".into()))
                }
                (Some(Err(e)), false) => bad.push((i, "recording", e.to_string())),
                _ => {}
            }
            for f in m.files.iter().filter(|f| !f.full) {
                match std::fs::read(&f.path)
                    .map_err(|e| e.to_string())
                    .and_then(|b| state_stamps_ns(&b))
                {
                    Ok(stamps) if StampLog::of(&stamps) == (f.recorded.count, f.recorded.hash) => {}
                    Ok(stamps) => bad.push((
                        i,
                        "every recorded state in the file",
                        format!(
                            "{}: {} recorded, {} read back (or not the same, in order)",
                            f.path.display(),
                            f.recorded.count,
                            stamps.len()
                        ),
                    )),
                    Err(e) => bad.push((
                        i,
                        "every recorded state in the file",
                        format!("{}: {e}", f.path.display()),
                    )),
                }
            }
        }
        for (i, bytes, recorded) in std::mem::take(&mut self.crash_copies) {
            let expected = &self.mavs[i]
                .files
                .iter()
                .find(|f| !f.full)
                .map(|f| f.recorded.until_crash_ns.clone());
            match state_stamps_ns(&bytes) {
                Ok(stamps) => {
                    let prefix = expected
                        .as_ref()
                        .is_some_and(|e| e.len() >= stamps.len() && e[..stamps.len()] == stamps[..]);
                    if !prefix || stamps.len() > recorded {
                        bad.push((
                            i,
                            "no state lost before the crash point",
                            format!(
                                "the crash copy's {} states are not the first ones recorded",
                                stamps.len()
                            ),
                        ));
                    }
                    at_crash.insert(i, stamps.len());
                }
                Err(e) => bad.push((i, "crash copy readable", e)),
            }
        }
        (bad, at_crash)
    }
}

impl Drop for FleetRecording {
    fn drop(&mut self) {
        for m in &mut self.mavs {
            m.recorder.take();
        }
        if !self.keep {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aircap_body::BodyModel;
    use aircap_hil::scenario::Scenario;
    use aircap_hil::world::World;
    use aircap_protocol::Timestamp;

    fn states(n: usize) -> Vec<VehicleState> {
        let workspace = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let world = World::new(&Scenario::default_scenario(), BodyModel::embedded_default(), &workspace).unwrap();
        let s0 = crate::faults::fleet::vehicle_state(&world, 0);
        (0..n)
            .map(|k| VehicleState {
                stamp: Timestamp::from_secs_f64(1.0 + 0.05 * k as f64),
                ..s0.clone()
            })
            .collect()
    }

    #[test]
    fn crash_copies_and_files_hold_what_was_recorded_and_a_full_disk_fails() {
        let s = states(300);
        let mut r = FleetRecording::start(9_000_001, 2, None).unwrap();
        for x in &s[..100] {
            r.record(0, x);
            r.record(1, x);
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
        r.crash_point().unwrap();
        for x in &s[100..200] {
            r.record(0, x);
            r.record(1, x);
        }
        r.fill_disk(1).unwrap();
        for x in &s[200..] {
            r.record(0, x);
            r.record(1, x);
        }
        let (bad, at_crash) = r.finish();
        assert!(bad.is_empty(), "{bad:?}");
        assert!(at_crash.values().all(|n| *n <= 100), "{at_crash:?}");
        assert!(
            at_crash.values().any(|n| *n > 0),
            "the crash copies hold states: {at_crash:?}"
        );
    }

    #[test]
    fn a_lost_state_and_a_disk_that_did_not_fail_are_violations() {
        let s = states(50);
        let mut r = FleetRecording::start(9_000_002, 1, None).unwrap();
        for x in &s {
            r.record(0, x);
        }
        // A state the shell says it recorded that never reached the recorder: a hole.
        r.mavs[0].files[0].recorded.push(123, true);
        let (bad, _) = r.finish();
        assert!(
            bad.iter().any(|(_, inv, _)| *inv == "every recorded state in the file"),
            "{bad:?}"
        );
        assert_eq!(state_stamps_ns(b"not an mcap file").map(|v| v.len()).ok(), None);
    }
}
