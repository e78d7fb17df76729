//! Stage 2 shell: the BlazePose landmark model in ONNX Runtime on a rotated crop.

use std::path::Path;

use aircap_perception::RgbImage;
use ort::session::Session;

use super::error::KeypointError;
use aircap_perception::landmark_description::{LandmarkDescription, LandmarkKind};

use super::landmarks::{DecodedLandmarks, decode_landmarks};
use super::roi::RotatedRoi;
use super::session::{open_session, run_nhwc};
use super::types::mediapipe33_names;
use super::warp::{Normalisation, sample_roi};

pub struct LandmarkModel {
    session: Session,
    desc: LandmarkDescription,
    input: Vec<f32>,
}

impl std::fmt::Debug for LandmarkModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LandmarkModel").field("model", &self.desc.name).finish()
    }
}

impl LandmarkModel {
    pub fn load(description_path: &Path, ort_library: &Path, intra_threads: usize) -> Result<Self, KeypointError> {
        let desc = LandmarkDescription::load(description_path)?;
        if desc.kind != LandmarkKind::BlazeposeLandmarks {
            return Err(KeypointError::Model {
                path: description_path.to_path_buf(),
                reason: format!("{:?} is not a BlazePose landmark model", desc.kind),
            });
        }
        desc.require_keypoint_names(mediapipe33_names())?;
        let session = open_session(
            ort_library,
            &desc.model_path(description_path),
            intra_threads,
            &desc.input_name,
            &[&desc.landmarks_output, desc.presence_output_name()],
        )?;
        Ok(LandmarkModel {
            session,
            desc,
            input: Vec::new(),
        })
    }

    pub fn description(&self) -> &LandmarkDescription {
        &self.desc
    }

    /// The raw network on an already prepared input (`side × side × 3`): landmark rows and the
    /// pose presence probability. For benchmarks.
    pub fn infer(&mut self, input: &[f32]) -> Result<(Vec<f32>, f64), KeypointError> {
        let side = self.desc.input_side();
        let d = &self.desc;
        let mut out = run_nhwc(
            &mut self.session,
            &d.name,
            &d.input_name,
            input,
            [side, side],
            &[&d.landmarks_output, d.presence_output_name()],
        )?;
        let presence_raw = out.pop().unwrap_or_default();
        let rows = out.pop().unwrap_or_default();
        let raw = *presence_raw.first().ok_or_else(|| KeypointError::MissingOutput {
            model: d.name.clone(),
            output: d.presence_output_name().to_string(),
        })? as f64;
        let presence = if d.presence_is_logit() {
            1.0 / (1.0 + (-raw).exp())
        } else {
            raw
        };
        Ok((
            rows,
            if presence.is_finite() {
                presence.clamp(0.0, 1.0)
            } else {
                0.0
            },
        ))
    }

    /// Landmarks of the person in `roi`, and the model's presence probability.
    pub fn run(&mut self, image: &RgbImage<'_>, roi: &RotatedRoi) -> Result<(DecodedLandmarks, f64), KeypointError> {
        let finite = [roi.centre_x_px, roi.centre_y_px, roi.size_px, roi.rotation_rad]
            .iter()
            .all(|v| v.is_finite());
        if !(finite && roi.size_px > 0.0) {
            return Err(KeypointError::BadRoi([
                roi.centre_x_px,
                roi.centre_y_px,
                roi.size_px,
                roi.rotation_rad,
            ]));
        }
        let norm = Normalisation {
            mean: self.desc.normalize_mean,
            std: self.desc.normalize_std,
        };
        let mut input = std::mem::take(&mut self.input);
        sample_roi(image, roi, self.desc.input_side(), &norm, &mut input);
        let result = self.infer(&input);
        self.input = input;
        let (rows, presence) = result?;
        Ok((decode_landmarks(&self.desc, roi, &rows)?, presence))
    }
}
