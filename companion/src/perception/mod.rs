//! Person perception on the MAV: the shells around the [`aircap_perception`] crate — the
//! detector [`worker`] (its own thread with a drop-stale queue of one), the async [`task`]
//! the daemon spawns, its pure [`loop_core`] (pose history + CDT + projections, one per MAV)
//! and the `[perception]` configuration ([`task_config`]).
//!
//! The shared pieces (image types, preprocessing, models, decode, NMS, covariance, the ONNX
//! and sim detectors, projection, ROI) are re-exported under their old paths
//! (`aircap_companion::perception::projection`, …) so that the companion's code reads as
//! before; new code outside the companion should use `aircap_perception` directly.

pub use aircap_perception::{
    anchors, covariance, decode, description, detector, landmark_description, model_description, nms, onnx_detector,
    preprocess, projection, roi, runtime, sim_detector, tiny_onnx,
};

pub use aircap_perception::detector::{DetectorError, PersonDetector};
pub use aircap_perception::onnx_detector::{DetectorConfig, OnnxDetector};
pub use aircap_perception::preprocess::{CropRect, RgbImage};
pub use aircap_perception::roi::{RoiFeedback, RoiPolicy};
pub use aircap_perception::sim_detector::{SimDetector, SimDetectorParams};

pub mod loop_core;
pub mod task;
pub mod task_config;
pub mod worker;
pub use task::{PerceptionConfig, PerceptionError, PerceptionInputs, RecordItem, run_perception};
pub use worker::{DetectionJob, DetectorWorker, WorkerStats};
