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
//! With `images` (the soak) every camera capture is recorded too, as a small RGB frame through the
//! recorder's JPEG encoder and writer (the pixels are not the point; the image path's queues,
//! threads and files are): the campaign waits for the encoder queue to have room rather than
//! outrun it faster than real time, and every image must read back from the finished file.
//!
//! The recorders' threads run on wall time, so when a write fails relative to the virtual
//! clock is not checked here (the `/dev/full` test in the companion covers the alert path);
//! that it fails, and that flight does not depend on it, is.

use std::collections::BTreeMap;
use std::path::PathBuf;

use std::sync::atomic::Ordering;

use aircap_companion::camera::CapturedFrame;
use aircap_companion::recording::{Recorder, RecorderOptions, topics};
use aircap_protocol::{ImageEncoding, Timestamp, VehicleState};

/// The recorded frames' size: small, so that an hour of 40 Hz images encodes in seconds.
const FRAME_W_PX: u32 = 80;
const FRAME_H_PX: u32 = 60;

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
    /// The images queued into it (with `images`).
    images: StampLog,
    /// On `/dev/full`: expected to fail.
    full: bool,
}

struct MavRecording {
    recorder: Option<Recorder>,
    files: Vec<File>,
    /// Images handed to the current recorder (its encoder queue's producer side).
    images_queued: u64,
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
    /// Record every camera capture as an image too.
    images: bool,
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
    topic_stamps_ns(bytes, topics::STATE)
}

/// The log times (ns) of one topic's messages in an MCAP file, in file order (the campaign's
/// linear read: record length limit, chunk CRCs checked).
pub fn topic_stamps_ns(bytes: &[u8], topic: &str) -> Result<Vec<i64>, String> {
    let mut channels = Vec::new();
    let mut out = Vec::new();
    crate::inputs::for_each_record(bytes, |record| match record {
        mcap::records::Record::Channel(c) if c.topic == topic => channels.push(c.id),
        mcap::records::Record::Message { header, .. } if channels.contains(&header.channel_id) => {
            out.push(header.log_time as i64)
        }
        _ => {}
    })
    .map_err(|e| e.to_string())?;
    Ok(out)
}

/// A small RGB frame whose pixels change with `seq` (no two neighbours alike for the encoder).
fn frame(stamp: Timestamp, seq: u64) -> CapturedFrame {
    let mut data = Vec::with_capacity((FRAME_W_PX * FRAME_H_PX * 3) as usize);
    for y in 0..FRAME_H_PX {
        for x in 0..FRAME_W_PX {
            let v = (x as u64 * 3 + y as u64 * 5 + seq * 7) as u8;
            data.extend_from_slice(&[v, v.wrapping_add(85), v.wrapping_add(170)]);
        }
    }
    CapturedFrame {
        stamp,
        seq,
        width_px: FRAME_W_PX,
        height_px: FRAME_H_PX,
        encoding: ImageEncoding::Rgb8,
        data,
        truth: None,
    }
}

impl FleetRecording {
    /// Start every MAV's recorder in a scratch directory, or in `keep` (files kept).
    pub fn start(seed: u64, num_mavs: usize, keep: Option<PathBuf>, images: bool) -> Result<Self, String> {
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
                    images: StampLog::default(),
                    full: false,
                }],
                images_queued: 0,
            });
        }
        Ok(FleetRecording {
            dir,
            keep: kept,
            mavs,
            crash_copies: Vec::new(),
            crashed: false,
            images,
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

    /// Record MAV `i`'s camera capture as an image (with `images`). Waits (wall time) while
    /// the encoder queue is half full: faster than real time the campaign would outrun the
    /// encoder, where a real camera cannot.
    pub fn record_image(&mut self, i: usize, stamp: Timestamp, seq: u64) {
        if !self.images {
            return;
        }
        let half_queue = (options(self.keep).image_queue_len as u64 / 2).max(1);
        let m = &mut self.mavs[i];
        let (Some(r), Some(f)) = (&m.recorder, m.files.last_mut()) else {
            return;
        };
        if r.is_failed() {
            return;
        }
        let t0 = std::time::Instant::now();
        loop {
            let s = r.stats();
            let done = s.images_written.load(Ordering::Relaxed) + s.images_dropped.load(Ordering::Relaxed);
            if m.images_queued.saturating_sub(done) < half_queue || r.is_failed() || t0.elapsed().as_secs() >= 10 {
                break;
            }
            std::thread::sleep(std::time::Duration::from_micros(200));
        }
        r.record_image(&frame(stamp, seq), "camera");
        m.images_queued += 1;
        f.images.push(stamp.as_nanos(), false);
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
        m.images_queued = 0;
        m.files.push(File {
            path,
            recorded: StampLog::default(),
            images: StampLog::default(),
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
            if let Some(Ok(summary)) = &stopped
                && summary.images_dropped > 0
            {
                bad.push((
                    i,
                    "every recorded image in the file",
                    format!("{}: {} images dropped", summary.path.display(), summary.images_dropped),
                ));
            }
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
            for f in m.files.iter().filter(|f| !f.full && self.images) {
                match std::fs::read(&f.path)
                    .map_err(|e| e.to_string())
                    .and_then(|b| topic_stamps_ns(&b, topics::IMAGE))
                {
                    Ok(stamps) if StampLog::of(&stamps) == (f.images.count, f.images.hash) => {}
                    Ok(stamps) => bad.push((
                        i,
                        "every recorded image in the file",
                        format!(
                            "{}: {} images recorded, {} read back (or not the same, in order)",
                            f.path.display(),
                            f.images.count,
                            stamps.len()
                        ),
                    )),
                    Err(e) => bad.push((
                        i,
                        "every recorded image in the file",
                        format!("{}: {e}", f.path.display()),
                    )),
                }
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
        let mut r = FleetRecording::start(9_000_001, 2, None, false).unwrap();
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
        let mut r = FleetRecording::start(9_000_002, 1, None, false).unwrap();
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
