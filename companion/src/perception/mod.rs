//! Person perception: the ONNX detector (model description, preprocessing, decoding, NMS,
//! covariance), the ROI feedback, the simulated detector for hil runs, and the pure
//! projection between boxes and 3D points.
//!
//! Pure: [`anchors`], [`covariance`], [`decode`], [`model_description`], [`nms`],
//! [`preprocess`], [`projection`], [`roi`], [`sim_detector`]. Shells: [`onnx_detector`]
//! (ONNX Runtime), [`worker`] (its own thread with a drop-stale queue of one), [`task`] (the
//! async loop the daemon spawns, around the pure [`loop_core`]).

pub mod anchors;
pub mod covariance;
pub mod decode;
pub mod detector;
pub mod model_description;
pub mod nms;
pub mod onnx_detector;
pub mod preprocess;
pub mod projection;
pub mod roi;
pub mod runtime;

pub use detector::{DetectorError, PersonDetector};
pub use onnx_detector::{DetectorConfig, OnnxDetector};
pub use preprocess::{CropRect, RgbImage};
pub use roi::{RoiFeedback, RoiPolicy};
pub mod loop_core;
pub mod sim_detector;
pub mod task;
pub mod task_config;
pub mod tiny_onnx;
pub mod worker;
pub use sim_detector::{SimDetector, SimDetectorParams};
pub use task::{PerceptionConfig, PerceptionError, PerceptionInputs, RecordItem, run_perception};
pub use worker::{DetectionJob, DetectorWorker, WorkerStats};
