//! 2D keypoints for the offline pipeline, two detector families in ONNX Runtime behind one
//! [`KeypointDetector`] shape: MediaPipe BlazePose (person detector + landmark model lite /
//! full / heavy, MediaPipe-33) and MoveNet single-pose Thunder ([`MoveNet`], COCO-17,
//! bottom-up heatmaps), all converted to ONNX by `scripts/prepare-models.sh`.
//!
//! Stage 1 finds people and their alignment points (hip centre, body circle); their rotated
//! square ROI is sampled at 256² for stage 2, which gives 33 keypoints (MediaPipe layout) with
//! per-keypoint confidence, projected back to full-image pixels. An externally given person
//! box (the online SSD detector, a tracker ROI) can replace stage 1.
//!
//! Pure: [`pose_detection`], [`roi`], [`warp`], [`landmarks`], [`movenet_decode`], [`types`].
//! Shells (ONNX Runtime): [`session`], [`pose_detector`], [`landmark_model`], [`pipeline`],
//! [`movenet`]. The library
//! lookup, environment, model and landmark descriptions (one loader), anchors and the
//! letterbox preprocessing are the shared perception crate's (`aircap_perception`).

pub mod detector;
pub mod error;
pub mod landmark_model;
pub mod landmarks;
pub mod model_files;
pub mod movenet;
pub mod movenet_decode;
pub mod pipeline;
pub mod pose_detection;
pub mod pose_detector;
pub mod roi;
pub mod session;
pub mod types;
pub mod warp;

pub use detector::KeypointDetector;
pub use error::KeypointError;
pub use model_files::ModelFiles;
pub use movenet::{MoveNet, MoveNetConfig};
pub use pipeline::{BlazePose, KeypointConfig};
pub use roi::RotatedRoi;
pub use types::{Keypoint2d, MEDIAPIPE33_LEN, PersonKeypoints, PoseDetection, mediapipe33_names};
