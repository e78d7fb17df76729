//! 2D keypoints for the offline pipeline: MediaPipe BlazePose (person detector + landmark model
//! "full", converted to ONNX by `scripts/prepare-models.sh`) in ONNX Runtime.
//!
//! Stage 1 finds people and their alignment points (hip centre, body circle); their rotated
//! square ROI is sampled at 256² for stage 2, which gives 33 keypoints (MediaPipe layout) with
//! per-keypoint confidence, projected back to full-image pixels. An externally given person
//! box (the online SSD detector, a tracker ROI) can replace stage 1.
//!
//! Pure: [`pose_detection`], [`roi`], [`warp`], [`landmarks`], [`landmark_description`],
//! [`types`]. Shells (ONNX Runtime): [`session`], [`pose_detector`], [`landmark_model`],
//! [`pipeline`]. The library lookup, environment, detector description, anchors and the
//! letterbox preprocessing are the companion's (`aircap_companion::perception`).

pub mod error;
pub mod landmark_description;
pub mod landmark_model;
pub mod landmarks;
pub mod model_files;
pub mod pipeline;
pub mod pose_detection;
pub mod pose_detector;
pub mod roi;
pub mod session;
pub mod types;
pub mod warp;

pub use error::KeypointError;
pub use model_files::ModelFiles;
pub use pipeline::{BlazePose, KeypointConfig};
pub use roi::RotatedRoi;
pub use types::{Keypoint2d, MEDIAPIPE33_LEN, PersonKeypoints, PoseDetection, mediapipe33_names};
