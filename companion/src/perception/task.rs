//! The perception task: the async shell the daemon spawns. Camera frames → detector worker
//! (with the camera pose interpolated at capture time) → own detections published and fed to
//! the CDT filter; teammates' detections from [`TeamLink`]; at every own state message the
//! estimate is published (≥ 30 Hz at the autopilot's rate) and the ROI fed back. The logic is
//! in [`PerceptionCore`]; this file only moves messages.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use aircap_protocol::keys::FleetKeys;
use aircap_protocol::{CameraCalibration, MavId, Timestamp, VehicleState};
use aircap_transport::TransportError;
use tokio::sync::{broadcast, mpsc};

pub use super::loop_core::{LoopCounters, PerceptionCore, StateOutput};
pub use super::task_config::{DEFAULT_MODEL_DESCRIPTION, DetectorChoice, PerceptionConfig};

use super::worker::DetectorWorker;
use crate::camera::CapturedFrame;
use crate::recording::topics;
use crate::sharing::{TeamLink, TeamLinkOptions, TeamMessage, TeamUpdate};
use aircap_perception::cdt::InvalidCdtParams;
use aircap_perception::detector::{DetectorError, PersonDetector};
use aircap_perception::onnx_detector::{DetectorConfig, OnnxDetector};
use aircap_perception::runtime::{default_models_dir, ort_library_path};
use aircap_perception::sim_detector::SimDetector;

/// Something to record: the recorder side maps it to `Recorder::record_json(topic,
/// schemas::aircap(type_name), stamp, &value)`.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordItem {
    pub topic: &'static str,
    /// The protocol type's name, for the schema.
    pub type_name: &'static str,
    pub stamp: Timestamp,
    pub value: serde_json::Value,
}

pub type RecordSink = Box<dyn Fn(RecordItem) + Send + Sync>;

pub struct PerceptionInputs {
    pub session: zenoh::Session,
    pub keys: FleetKeys,
    pub mav: MavId,
    pub calibration: CameraCalibration,
    pub config: PerceptionConfig,
    pub frames: mpsc::Receiver<CapturedFrame>,
    /// Own vehicle states (`AutopilotLink::states()`).
    pub states: broadcast::Receiver<VehicleState>,
    pub record: Option<RecordSink>,
    /// Detector runs finished (the daemon's health: detector rate).
    pub detector_runs: Arc<AtomicU64>,
}

#[derive(Debug, thiserror::Error)]
pub enum PerceptionError {
    #[error("perception detector: {0}")]
    Detector(#[from] DetectorError),
    #[error("perception sharing: {0}")]
    Transport(#[from] TransportError),
    #[error(transparent)]
    Cdt(#[from] InvalidCdtParams),
    #[error("the detector thread stopped")]
    WorkerStopped,
}

/// Builds the configured detector (loads the ONNX model: call at start, not per frame).
pub fn build_detector(cfg: &PerceptionConfig) -> Result<Box<dyn PersonDetector>, DetectorError> {
    Ok(match &cfg.detector {
        DetectorChoice::Onnx { model, threads } => {
            let config = DetectorConfig {
                score_threshold: cfg.score_threshold,
                intra_threads: (*threads).max(1),
                ..DetectorConfig::default()
            };
            let models_dir = default_models_dir();
            let lib = ort_library_path(&models_dir);
            // A relative model path names a file in the models directory, so a config works
            // whatever directory the daemon is started from.
            let model = if model.is_relative() {
                models_dir.join(model)
            } else {
                model.clone()
            };
            Box::new(OnnxDetector::load(&model, &lib, config)?)
        }
        DetectorChoice::Sim { seed, noise } => Box::new(SimDetector::new(*noise, *seed)),
    })
}

fn record<T: serde::Serialize>(
    sink: &Option<RecordSink>,
    topic: &'static str,
    type_name: &'static str,
    stamp: Timestamp,
    v: &T,
) {
    if let Some(sink) = sink
        && let Ok(value) = serde_json::to_value(v)
    {
        sink(RecordItem {
            topic,
            type_name,
            stamp,
            value,
        });
    }
}

/// Runs until the own state stream or the Zenoh session ends (then `Ok`); a closed camera
/// channel only stops own detections.
pub async fn run_perception(inputs: PerceptionInputs) -> Result<(), PerceptionError> {
    let PerceptionInputs {
        session,
        keys,
        mav,
        calibration,
        config,
        mut frames,
        mut states,
        record: sink,
        detector_runs,
    } = inputs;
    let detector = build_detector(&config)?;
    tracing::info!(detector = detector.name(), "perception starts");
    let mut core = PerceptionCore::new(mav, calibration.clone(), &config)?;
    let (worker, mut results) = DetectorWorker::spawn(mav, detector, config.roi);
    let options = TeamLinkOptions {
        publish_state: false,
        publish_calibration: config.publish_calibration,
    };
    let mut link = TeamLink::open_with(&session, keys, mav, config.team_silence_timeout_s, options).await?;
    link.publish_calibration(&calibration).await?;
    let mut frames_open = true;
    let mut health = tokio::time::interval(std::time::Duration::from_secs(5));
    health.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        tokio::select! {
            _ = health.tick() => {
                tracing::info!(counters = ?core.counters(), worker = ?worker.stats(), cdt = ?core.filter().counters(), "perception health");
            }
            f = frames.recv(), if frames_open => {
                // Without a camera we still fuse teammates' detections and publish.
                let Some(f) = f else {
                    frames_open = false;
                    continue;
                };
                match core.job_for(f) {
                    Ok(job) => worker.submit(job),
                    Err(e) => tracing::debug!(error = %e, "frame without a pose, skipped"),
                }
            }
            s = states.recv() => match s {
                Ok(s) => {
                    let Some(out) = core.on_state(&s) else { continue };
                    if let Err(e) = link.publish_estimate(&out.estimate).await {
                        tracing::warn!(error = %e, "could not publish the estimate");
                    }
                    record(&sink, topics::ESTIMATE, "PersonEstimate", out.estimate.stamp, &out.estimate);
                    if let Some(roi) = out.roi {
                        record(&sink, topics::ROI, "PixelRect", roi.stamp, &roi.rect);
                    }
                }
                Err(broadcast::error::RecvError::Lagged(n)) => tracing::warn!(n, "perception lagged on vehicle states"),
                Err(broadcast::error::RecvError::Closed) => break,
            },
            d = results.recv() => {
                let Some(d) = d else { return Err(PerceptionError::WorkerStopped) };
                detector_runs.fetch_add(1, Ordering::Relaxed);
                let age_s = core.filter().now().seconds_since(d.image_stamp);
                let (msg, outcome) = core.on_own_detections(d);
                tracing::debug!(?outcome, age_s, boxes = msg.detections.len(), "own detections");
                if let Err(e) = link.publish_detections(&msg).await {
                    tracing::warn!(error = %e, "could not publish detections");
                }
                record(&sink, topics::DETECTIONS, "PersonDetections", msg.image_stamp, &msg);
            }
            u = link.recv() => match u {
                None => break,
                Some(TeamUpdate::Message { from, msg }) => match msg {
                    TeamMessage::Calibration(c) => core.set_teammate_calibration(c),
                    TeamMessage::Detections(d) => {
                        let state = link.team().view(from).and_then(|v| v.state.as_ref());
                        let age_s = core.filter().now().seconds_since(d.image_stamp);
                        let outcome = core.on_teammate_detections(&d, state);
                        tracing::debug!(?outcome, %from, age_s, "teammate detections");
                    }
                    _ => {}
                },
                Some(TeamUpdate::Membership(ev)) => tracing::info!(?ev, "team change"),
            },
        }
    }
    tracing::info!(counters = ?core.counters(), worker = ?worker.stats(), cdt = ?core.filter().counters(), "perception stops");
    Ok(())
}
