//! `aircap-perception`: person perception shared by the onboard companion and the ground
//! station's offline job.
//!
//! - Images and preprocessing: [`preprocess`] ([`RgbImage`], [`CropRect`], letterbox/stretch
//!   into the network input).
//! - Detector models: [`description`] (the one loader of the preparation's model descriptions),
//!   [`model_description`] (detectors), [`landmark_description`] (keypoint/landmark models),
//!   [`anchors`], [`decode`], [`nms`], [`covariance`] (per-corner pixel variances).
//! - Detectors: the [`PersonDetector`] trait ([`detector`]), the ONNX Runtime detector
//!   ([`onnx_detector`]), the runtime library and model-cache lookup ([`runtime`]), the
//!   simulated detector for hil frames ([`sim_detector`]), and a tiny ONNX writer for tests
//!   ([`tiny_onnx`]).
//! - Geometry and tracking: [`projection`] (person box ↔ 3D point, with covariances),
//!   [`roi`] (where the detector looks next), [`cdt`] (the cooperative detection and tracking
//!   filter).
//!
//! Pure (no I/O, no clock, no async runtime; checked by `tests/tests/architecture.rs`):
//! everything except the shells [`onnx_detector`] and [`runtime`] (ONNX Runtime) and the file
//! read in [`description`]. The companion wraps the detector in its worker thread and async
//! task; the ground station runs it offline.

pub mod anchors;
pub mod cdt;
pub mod covariance;
pub mod decode;
pub mod description;
pub mod detector;
pub mod landmark_description;
pub mod model_description;
pub mod nms;
pub mod onnx_detector;
pub mod preprocess;
pub mod projection;
pub mod roi;
pub mod runtime;
pub mod sim_detector;
pub mod tiny_onnx;

pub use cdt::{CdtFilter, CdtParams};
pub use description::{Description, DescriptionError};
pub use detector::{DetectorError, PersonDetector};
pub use landmark_description::LandmarkDescription;
pub use model_description::ModelDescription;
pub use onnx_detector::{DetectorConfig, OnnxDetector};
pub use preprocess::{CropRect, RgbImage};
pub use roi::{RoiFeedback, RoiPolicy};
pub use sim_detector::{SimDetector, SimDetectorParams};
