//! `--truth-record FILE`: the simulator's ground truth as an MCAP file beside a session's
//! recordings, for the offline job's evaluation (`aircap-gs fit --reference`). Hil only: a
//! real capture has no such file.
//!
//! Channels (JSON, protocol structs as in the companion's recordings, schema `aircap.<Type>`):
//! `/truth/person` (PersonTruth), `/truth/vehicle` (VehicleTruth), `/truth/calibration`
//! (CameraCalibration), `/truth/capture` (one per camera shutter: MAV, seq, stamp and whether
//! the frame was rendered or dropped at capture). Written by its own thread; the simulation
//! loop only queues (a full queue drops and counts, never blocks the physics).

use std::collections::HashMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{SyncSender, sync_channel};

use aircap_protocol::Timestamp;
use aircap_protocol::messages::{CameraCalibration, MavId, PersonTruth, VehicleTruth};
use anyhow::Context;
use serde::Serialize;

pub const PERSON_TOPIC: &str = "/truth/person";
pub const VEHICLE_TOPIC: &str = "/truth/vehicle";
pub const CALIBRATION_TOPIC: &str = "/truth/calibration";
pub const CAPTURE_TOPIC: &str = "/truth/capture";

/// One camera shutter of the simulator.
#[derive(Debug, Clone, Serialize)]
pub struct CaptureRecord {
    pub mav: MavId,
    pub seq: u64,
    pub stamp: Timestamp,
    /// False: dropped at capture because rendering could not keep up.
    pub rendered: bool,
}

struct Item {
    topic: &'static str,
    type_name: &'static str,
    stamp: Timestamp,
    json: Vec<u8>,
}

pub struct TruthRecorder {
    tx: Option<SyncSender<Item>>,
    writer: Option<std::thread::JoinHandle<anyhow::Result<()>>>,
    path: PathBuf,
    pub dropped: u64,
}

impl TruthRecorder {
    pub fn create(path: &Path) -> anyhow::Result<Self> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("aircap")
            .library(concat!("aircap-hil ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .with_context(|| format!("creating {}", path.display()))?;
        let (tx, rx) = sync_channel::<Item>(4096);
        let writer = std::thread::Builder::new()
            .name("truth-mcap".into())
            .spawn(move || write_loop(w, rx))
            .context("spawning the truth writer")?;
        Ok(TruthRecorder {
            tx: Some(tx),
            writer: Some(writer),
            path: path.to_path_buf(),
            dropped: 0,
        })
    }

    fn put<T: Serialize>(&mut self, topic: &'static str, type_name: &'static str, stamp: Timestamp, v: &T) {
        let sent = match serde_json::to_vec(v) {
            Ok(json) => self.tx.as_ref().is_some_and(|tx| {
                tx.try_send(Item {
                    topic,
                    type_name,
                    stamp,
                    json,
                })
                .is_ok()
            }),
            Err(_) => false,
        };
        if !sent {
            self.dropped += 1;
        }
    }

    pub fn person(&mut self, p: &PersonTruth) {
        self.put(PERSON_TOPIC, "PersonTruth", p.stamp, p);
    }
    pub fn vehicle(&mut self, v: &VehicleTruth) {
        self.put(VEHICLE_TOPIC, "VehicleTruth", v.stamp, v);
    }
    pub fn calibration(&mut self, stamp: Timestamp, c: &CameraCalibration) {
        self.put(CALIBRATION_TOPIC, "CameraCalibration", stamp, c);
    }
    pub fn capture(&mut self, c: &CaptureRecord) {
        self.put(CAPTURE_TOPIC, "CaptureRecord", c.stamp, c);
    }

    /// Closes the file (summary and footer).
    pub fn finish(mut self) -> anyhow::Result<()> {
        self.tx.take();
        match self.writer.take().map(|h| h.join()) {
            Some(Ok(r)) => r.with_context(|| format!("writing {}", self.path.display())),
            Some(Err(_)) => anyhow::bail!("the truth writer thread panicked ({})", self.path.display()),
            None => Ok(()),
        }
    }
}

fn write_loop(mut w: mcap::Writer<BufWriter<File>>, rx: std::sync::mpsc::Receiver<Item>) -> anyhow::Result<()> {
    let mut channels: HashMap<&'static str, u16> = HashMap::new();
    let mut seq = 0u32;
    // Chunks are closed every second, so a killed simulator loses at most the last one.
    let mut last_flush = std::time::Instant::now();
    while let Ok(it) = rx.recv() {
        if last_flush.elapsed().as_secs_f64() >= 1.0 {
            w.flush()?;
            last_flush = std::time::Instant::now();
        }
        let id = match channels.get(it.topic) {
            Some(&c) => c,
            None => {
                let schema = format!(
                    r#"{{"title":"aircap.{0}","type":"object","description":"aircap {0} serialised by serde_json (protocol/src/messages.rs; CaptureRecord: hil/src/shell/truth_record.rs)","additionalProperties":true}}"#,
                    it.type_name
                );
                let s = w.add_schema(&format!("aircap.{}", it.type_name), "jsonschema", schema.as_bytes())?;
                let c = w.add_channel(s, it.topic, "json", &Default::default())?;
                channels.insert(it.topic, c);
                c
            }
        };
        seq = seq.wrapping_add(1);
        let t = it.stamp.as_nanos().max(0) as u64;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: id,
                sequence: seq,
                log_time: t,
                publish_time: t,
            },
            &it.json,
        )?;
    }
    w.finish()?;
    Ok(())
}
