//! Why keypoint detection could not run.

use std::path::PathBuf;

use aircap_perception::description::DescriptionError;
use aircap_perception::preprocess::ImageError;
use aircap_perception::runtime::RuntimeError;

use super::landmarks::LandmarkDecodeError;
use super::movenet_decode::MovenetDecodeError;
use super::pose_detection::PoseDecodeError;

#[derive(Debug, thiserror::Error)]
pub enum KeypointError {
    #[error("models not prepared: run scripts/prepare-models.sh ({path} is missing)")]
    ModelsNotPrepared { path: PathBuf },
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    /// A detector or landmark model description (the one loader's error).
    #[error(transparent)]
    Description(#[from] DescriptionError),
    #[error("detector description {path}: {reason}")]
    DetectorLayout { path: PathBuf, reason: String },
    #[error("cannot load model {path}: {reason} (run scripts/prepare-models.sh)")]
    Model { path: PathBuf, reason: String },
    #[error("inference failed in {model}: {reason}")]
    Inference { model: String, reason: String },
    #[error("model {model}: output {output:?} is missing or not float32")]
    MissingOutput { model: String, output: String },
    #[error(transparent)]
    PoseDecode(#[from] PoseDecodeError),
    #[error(transparent)]
    LandmarkDecode(#[from] LandmarkDecodeError),
    #[error(transparent)]
    MovenetDecode(#[from] MovenetDecodeError),
    #[error(transparent)]
    Image(#[from] ImageError),
    #[error("person box {0:?} is empty or not finite")]
    BadBox([f64; 4]),
    #[error("region of interest {0:?} is empty or not finite")]
    BadRoi([f64; 4]),
}
