//! The detector interface shared by the ONNX detector and the simulated one.

use aircap_protocol::{BoxDetection, CameraFrame, ImageEncoding};

use super::decode::DecodeError;
use super::model_description::DescriptionError;
use super::preprocess::{CropRect, ImageError};
use super::runtime::RuntimeError;

#[derive(Debug, thiserror::Error)]
pub enum DetectorError {
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    #[error(transparent)]
    Description(#[from] DescriptionError),
    #[error("cannot load model {path}: {reason} (run scripts/prepare-models.sh)")]
    Model { path: std::path::PathBuf, reason: String },
    #[error("inference failed: {0}")]
    Inference(String),
    #[error("model output {0:?} is missing or not float32")]
    MissingOutput(String),
    #[error(transparent)]
    Decode(#[from] DecodeError),
    #[error(transparent)]
    Image(#[from] ImageError),
    #[error("cannot decode JPEG frame: {0}")]
    Jpeg(String),
    #[error("frame carries no ground truth (the sim detector needs hil frames)")]
    NoTruth,
}

/// Something that finds person boxes in a camera frame (full-image pixels, with corner
/// variances). Implementations are synchronous; the companion's detector worker runs them off
/// the control path.
pub trait PersonDetector: Send {
    /// Provenance for [`aircap_protocol::PersonDetections::detector`].
    fn name(&self) -> &str;

    /// Boxes found inside `crop` of `frame`.
    fn detect(&mut self, frame: &CameraFrame, crop: CropRect) -> Result<Vec<BoxDetection>, DetectorError>;

    /// Extra processing latency to emulate before the result is released (sim only), seconds.
    fn simulated_latency_s(&mut self) -> f64 {
        0.0
    }
}

/// The frame's pixels as packed RGB8 (JPEG is decoded).
pub fn frame_rgb(frame: &CameraFrame) -> Result<std::borrow::Cow<'_, [u8]>, DetectorError> {
    match frame.encoding {
        ImageEncoding::Rgb8 => Ok(std::borrow::Cow::Borrowed(&frame.data)),
        ImageEncoding::Jpeg => {
            let img = image::load_from_memory_with_format(&frame.data, image::ImageFormat::Jpeg)
                .map_err(|e| DetectorError::Jpeg(e.to_string()))?;
            let rgb = img.to_rgb8();
            if rgb.width() != frame.width_px || rgb.height() != frame.height_px {
                return Err(DetectorError::Jpeg(format!(
                    "JPEG is {}×{}, frame header says {}×{}",
                    rgb.width(),
                    rgb.height(),
                    frame.width_px,
                    frame.height_px
                )));
            }
            Ok(std::borrow::Cow::Owned(rgb.into_raw()))
        }
    }
}
