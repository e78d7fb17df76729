//! Why keypoint detection could not run.

use std::path::PathBuf;

use aircap_companion::perception::model_description::DescriptionError;
use aircap_companion::perception::preprocess::ImageError;
use aircap_companion::perception::runtime::RuntimeError;

use super::landmark_description::LandmarkDescriptionError;
use super::landmarks::LandmarkDecodeError;
use super::pose_detection::PoseDecodeError;

#[derive(Debug, thiserror::Error)]
pub enum KeypointError {
    #[error("models not prepared: run scripts/prepare-models.sh ({path} is missing)")]
    ModelsNotPrepared { path: PathBuf },
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    #[error(transparent)]
    DetectorDescription(#[from] DescriptionError),
    #[error("detector description {path}: {reason}")]
    DetectorLayout { path: PathBuf, reason: String },
    #[error(transparent)]
    LandmarkDescription(#[from] LandmarkDescriptionError),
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
    Image(#[from] ImageError),
    #[error("person box {0:?} is empty or not finite")]
    BadBox([f64; 4]),
    #[error("region of interest {0:?} is empty or not finite")]
    BadRoi([f64; 4]),
}
