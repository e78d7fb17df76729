//! Crash-safe MCAP recording, one file per MAV per session.
//!
//! The control path only ever calls non-blocking [`Recorder`] methods: messages go through
//! bounded queues to a writer thread (which owns the file) and images through a JPEG
//! encoder pool. Chunks are zstd-compressed and closed at the configured size or after
//! `flush_interval_s` of wall time, whichever first, and each flush commits them with one
//! write followed by a provisional footer ([`commit_file`]): after `kill -9` the file is a
//! complete MCAP holding everything but the last `flush_interval_s`, readable by any reader
//! in its default mode. The next start (or `aircap-companion recover FILE`) adds the summary
//! and repairs a tail torn inside that one write ([`recover`]). A write error (disk full)
//! stops the recording with an alert; it never propagates to the caller.
//!
//! Channels (topic → schema): see [`topics`]. Foxglove well-known schemas use JSON
//! encoding with their published JSON Schemas; our own messages are the protocol structs
//! serialised as JSON (schema name `aircap.<Type>`, a JSON Schema naming the type and
//! pointing at `protocol/src/messages.rs`).

pub mod commit_file;
mod encoder;
pub mod recover;
/// The channel schemas and Foxglove bodies, shared with the readers (`aircap_protocol::foxglove`).
pub use aircap_protocol::foxglove as schemas;
pub mod status;
mod writer;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError, sync_channel};

use aircap_protocol::{Alert, CameraCalibration, Severity, Timestamp, VehicleState};
use serde::Serialize;

use crate::camera::CapturedFrame;
pub use schemas::Schema;

/// Well-known topic names.
pub mod topics {
    pub const IMAGE: &str = "/camera/image";
    pub const CALIBRATION: &str = "/camera/calibration";
    /// The full `aircap.CameraCalibration` (intrinsics and the camera's mount on the MAV),
    /// which the Foxglove calibration cannot hold; the offline job needs the mount.
    pub const CAMERA_MOUNT: &str = "/camera/aircap_calibration";
    pub const POSE: &str = "/vehicle/pose";
    pub const STATE: &str = "/vehicle/state";
    pub const DETECTIONS: &str = "/perception/detections";
    pub const ESTIMATE: &str = "/perception/estimate";
    pub const ROI: &str = "/perception/roi";
    pub const EVENTS: &str = "/mission/events";
    pub const COMMANDS: &str = "/mission/commands";
    pub const ACKS: &str = "/mission/acks";
}

#[derive(Debug, Clone, PartialEq)]
pub struct RecorderOptions {
    pub chunk_size_bytes: u64,
    pub flush_interval_s: f64,
    pub jpeg_quality: u8,
    pub image_queue_len: usize,
    pub encoder_threads: usize,
    /// Messages waiting for the writer thread.
    pub message_queue_len: usize,
}

impl RecorderOptions {
    pub fn from_config(c: &crate::config::RecordingConfig) -> Self {
        RecorderOptions {
            chunk_size_bytes: c.chunk_size_bytes,
            flush_interval_s: c.flush_interval_s,
            jpeg_quality: c.jpeg_quality,
            image_queue_len: c.image_queue_len,
            encoder_threads: c.encoder_threads,
            message_queue_len: 4096,
        }
    }
}

impl Default for RecorderOptions {
    fn default() -> Self {
        RecorderOptions {
            chunk_size_bytes: 4 << 20,
            flush_interval_s: 0.5,
            jpeg_quality: 90,
            image_queue_len: 16,
            encoder_threads: 1,
            message_queue_len: 4096,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("creating {path}: {reason}")]
    Create { path: String, reason: String },
    #[error("recording {path} failed: {reason}")]
    Write { path: String, reason: String },
}

/// One message for the writer thread: a topic, a schema and the encoded bytes.
pub struct RecordMessage {
    pub topic: String,
    pub schema: Schema,
    pub stamp: Timestamp,
    pub data: Vec<u8>,
}

impl RecordMessage {
    /// A serde value as JSON under a schema.
    pub fn json<T: Serialize>(topic: &str, schema: Schema, stamp: Timestamp, value: &T) -> Option<Self> {
        serde_json::to_vec(value).ok().map(|data| RecordMessage {
            topic: topic.to_string(),
            schema,
            stamp,
            data,
        })
    }
}

/// Counters, readable while recording.
#[derive(Debug, Default)]
pub struct RecorderStats {
    pub messages_written: AtomicU64,
    pub images_written: AtomicU64,
    /// Images dropped because the encoder queue was full.
    pub images_dropped: AtomicU64,
    /// Messages dropped because the writer queue was full.
    pub messages_dropped: AtomicU64,
    pub chunks_flushed: AtomicU64,
    pub failed: AtomicBool,
    pub failure: std::sync::Mutex<Option<String>>,
    alert_taken: AtomicBool,
}

#[derive(Debug, Clone, PartialEq)]
pub struct RecordingSummary {
    pub path: PathBuf,
    pub messages: u64,
    pub images: u64,
    pub images_dropped: u64,
    pub messages_dropped: u64,
}

pub struct Recorder {
    path: PathBuf,
    msg_tx: Option<SyncSender<writer::WriterMsg>>,
    img_tx: Option<SyncSender<encoder::ImageJob>>,
    stats: Arc<RecorderStats>,
    writer: Option<std::thread::JoinHandle<()>>,
    encoders: Vec<std::thread::JoinHandle<()>>,
}

/// The file name for a session: `<dir>/<session>_mav<N>.mcap`, unique (`-1`, `-2`… appended).
pub fn session_path(dir: &Path, session: &str, mav: aircap_protocol::MavId) -> PathBuf {
    let clean: String = session
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let base = format!("{}_mav{}", if clean.is_empty() { "session" } else { &clean }, mav.0);
    let mut p = dir.join(format!("{base}.mcap"));
    let mut k = 1;
    while p.exists() {
        p = dir.join(format!("{base}-{k}.mcap"));
        k += 1;
    }
    p
}

impl Recorder {
    /// Create the file and start the writer and encoder threads.
    pub fn start(
        path: &Path,
        opts: &RecorderOptions,
        calibration: Option<&CameraCalibration>,
    ) -> Result<Recorder, RecordingError> {
        let stats = Arc::new(RecorderStats::default());
        let w = writer::open(path, opts).map_err(|reason| RecordingError::Create {
            path: path.display().to_string(),
            reason,
        })?;
        let (msg_tx, msg_rx) = sync_channel(opts.message_queue_len.max(1));
        let writer = writer::spawn(w, msg_rx, stats.clone(), opts.flush_interval_s, path.to_path_buf());
        let (img_tx, encoders) = encoder::spawn_pool(opts, msg_tx.clone(), stats.clone());
        // Files a killed recorder left beside this one get their summary back.
        if let Some(dir) = path.parent() {
            let dir = if dir.as_os_str().is_empty() {
                Path::new(".")
            } else {
                dir
            };
            if dir.is_dir() {
                recover::spawn_recover_dir(dir.to_path_buf(), path.to_path_buf());
            }
        }
        let rec = Recorder {
            path: path.to_path_buf(),
            msg_tx: Some(msg_tx),
            img_tx: Some(img_tx),
            stats,
            writer: Some(writer),
            encoders,
        };
        if let Some(c) = calibration {
            rec.record_calibration(Timestamp::ZERO, c);
        }
        tracing::info!(path = %path.display(), "recording started");
        Ok(rec)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn stats(&self) -> &RecorderStats {
        &self.stats
    }

    pub fn is_failed(&self) -> bool {
        self.stats.failed.load(Ordering::Relaxed)
    }

    /// The failure alert, once.
    pub fn take_alert(&self) -> Option<Alert> {
        if self.is_failed() && !self.stats.alert_taken.swap(true, Ordering::Relaxed) {
            let text = self
                .stats
                .failure
                .lock()
                .ok()
                .and_then(|g| g.clone())
                .unwrap_or_default();
            let code = if text.contains("No space") || text.contains("os error 28") {
                "recording.disk_full"
            } else {
                "recording.write_error"
            };
            return Some(Alert {
                severity: Severity::Critical,
                code: code.into(),
                text,
            });
        }
        None
    }

    /// Record any message on any topic (channel-agnostic; perception uses this). Never
    /// blocks: a full queue drops and counts.
    pub fn record(&self, msg: RecordMessage) {
        if self.is_failed() {
            return;
        }
        if let Some(tx) = &self.msg_tx {
            match tx.try_send(writer::WriterMsg::Message(msg)) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                    self.stats.messages_dropped.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    }

    /// Record a serde value as JSON.
    pub fn record_json<T: Serialize>(&self, topic: &str, schema: Schema, stamp: Timestamp, value: &T) {
        if let Some(m) = RecordMessage::json(topic, schema, stamp, value) {
            self.record(m);
        }
    }

    /// Queue an image for JPEG encoding (JPEG input passes straight through).
    pub fn record_image(&self, frame: &CapturedFrame, frame_id: &str) {
        if self.is_failed() {
            return;
        }
        if let Some(tx) = &self.img_tx {
            let job = encoder::ImageJob {
                frame: frame.clone(),
                frame_id: frame_id.to_string(),
            };
            if tx.try_send(job).is_err() {
                self.stats.images_dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Vehicle pose (`foxglove.PoseInFrame` in `fleet_enu`) and the full state.
    pub fn record_vehicle_state(&self, s: &VehicleState) {
        let pose = schemas::pose_in_frame(s.stamp, "fleet_enu", &s.position_enu_m, &s.attitude);
        self.record_json(topics::POSE, schemas::POSE_IN_FRAME, s.stamp, &pose);
        self.record_json(topics::STATE, schemas::aircap("VehicleState"), s.stamp, s);
    }

    pub fn record_calibration(&self, stamp: Timestamp, c: &CameraCalibration) {
        let fox = schemas::camera_calibration(stamp, &schemas::camera_frame_id(c.mav, &c.camera), &c.intrinsics);
        self.record_json(topics::CALIBRATION, schemas::CAMERA_CALIBRATION, stamp, &fox);
        self.record_json(topics::CAMERA_MOUNT, schemas::aircap("CameraCalibration"), stamp, c);
    }

    /// Finish the file (summary, footer). Returns the counts.
    pub fn stop(mut self) -> Result<RecordingSummary, RecordingError> {
        self.shutdown();
        let s = &self.stats;
        if let Some(reason) = s.failure.lock().ok().and_then(|g| g.clone()) {
            return Err(RecordingError::Write {
                path: self.path.display().to_string(),
                reason,
            });
        }
        Ok(RecordingSummary {
            path: self.path.clone(),
            messages: s.messages_written.load(Ordering::Relaxed),
            images: s.images_written.load(Ordering::Relaxed),
            images_dropped: s.images_dropped.load(Ordering::Relaxed),
            messages_dropped: s.messages_dropped.load(Ordering::Relaxed),
        })
    }

    fn shutdown(&mut self) {
        // Encoders first (they feed the writer), then the writer finishes the file.
        self.img_tx.take();
        for h in self.encoders.drain(..) {
            let _ = h.join();
        }
        if let Some(tx) = self.msg_tx.take() {
            let _ = tx.send(writer::WriterMsg::Finish);
        }
        if let Some(h) = self.writer.take() {
            let _ = h.join();
        }
        tracing::info!(path = %self.path.display(), "recording stopped");
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        self.shutdown();
    }
}
