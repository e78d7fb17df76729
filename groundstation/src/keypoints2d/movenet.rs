//! MoveNet single-pose (Thunder) in ONNX Runtime: the second keypoint family (bottom-up
//! heatmaps, COCO-17), converted from its TF.js graph by `models/prepare/tfjs_to_onnx.py`.
//!
//! One person's upright (or rotated) square crop, sampled at 256² as int32 RGB, in; the
//! graph decodes its heatmaps itself and returns 17 × (y, x, score), mapped back to
//! full-image pixels here.

use std::path::Path;

use aircap_body::keypoints::KeypointLayout;
use aircap_perception::RgbImage;
use aircap_perception::landmark_description::{InputDtype, LandmarkDescription, LandmarkKind};
use aircap_protocol::PixelRect;
use ort::session::Session;
use ort::value::TensorRef;

use super::detector::KeypointDetector;
use super::error::KeypointError;
use super::movenet_decode::{DecodedMovenet, decode_movenet};
use super::roi::RotatedRoi;
use super::session::open_session;
use super::types::PersonKeypoints;
use super::warp::{Normalisation, sample_roi};

/// How much larger than the person box the crop is: MoveNet sees the person with a margin, as
/// its reference cropping does (and as BlazePose's 1.25).
pub const MOVENET_BOX_SCALE: f64 = 1.25;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoveNetConfig {
    /// ONNX Runtime intra-op threads.
    pub intra_threads: usize,
    /// Crop side = the box's longer side × this.
    pub box_scale: f64,
}

impl Default for MoveNetConfig {
    fn default() -> Self {
        MoveNetConfig {
            intra_threads: 1,
            box_scale: MOVENET_BOX_SCALE,
        }
    }
}

pub struct MoveNet {
    session: Session,
    desc: LandmarkDescription,
    config: MoveNetConfig,
    sampled: Vec<f32>,
    input: Vec<i32>,
}

impl std::fmt::Debug for MoveNet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MoveNet").field("model", &self.desc.name).finish()
    }
}

impl MoveNet {
    /// The model of the description at `description_path` (e.g. `detectors/movenet_thunder.toml`).
    pub fn load(description_path: &Path, ort_library: &Path, config: MoveNetConfig) -> Result<Self, KeypointError> {
        let desc = LandmarkDescription::load(description_path)?;
        let wrong = |reason: String| KeypointError::Model {
            path: description_path.to_path_buf(),
            reason,
        };
        if desc.kind != LandmarkKind::MovenetSinglepose || desc.input_dtype != InputDtype::Int32 {
            return Err(wrong(format!(
                "kind {:?} / input {:?}: need movenet_singlepose with an int32 input",
                desc.kind, desc.input_dtype
            )));
        }
        if desc.layout != "nhwc" || desc.channel_order != "rgb" {
            return Err(wrong(format!("{}/{}: only nhwc/rgb", desc.layout, desc.channel_order)));
        }
        if !(config.box_scale.is_finite() && config.box_scale > 0.0) {
            return Err(wrong(format!("box_scale {} must be positive", config.box_scale)));
        }
        desc.require_keypoint_names(KeypointLayout::Coco17.names())?;
        let session = open_session(
            ort_library,
            &desc.model_path(description_path),
            config.intra_threads,
            &desc.input_name,
            &[&desc.landmarks_output],
        )?;
        Ok(MoveNet {
            session,
            desc,
            config,
            sampled: Vec::new(),
            input: Vec::new(),
        })
    }

    pub fn description(&self) -> &LandmarkDescription {
        &self.desc
    }

    /// The raw network on an already prepared input (`side × side × 3` int32 RGB): the 17 × 3
    /// rows. For benchmarks.
    pub fn infer(&mut self, input: &[i32]) -> Result<Vec<f32>, KeypointError> {
        let d = &self.desc;
        let infer_err = |reason: String| KeypointError::Inference {
            model: d.name.clone(),
            reason,
        };
        let side = d.input_side();
        let tensor =
            TensorRef::from_array_view(([1usize, side, side, 3], input)).map_err(|e| infer_err(e.to_string()))?;
        let values = self
            .session
            .run(ort::inputs![d.input_name.as_str() => tensor])
            .map_err(|e| infer_err(e.to_string()))?;
        let missing = || KeypointError::MissingOutput {
            model: d.name.clone(),
            output: d.landmarks_output.clone(),
        };
        let v = values.get(&d.landmarks_output).ok_or_else(missing)?;
        let (_, data) = v.try_extract_tensor::<f32>().map_err(|_| missing())?;
        Ok(data.to_vec())
    }

    /// The decoded keypoints of the person in `roi`.
    pub fn run(&mut self, image: &RgbImage<'_>, roi: &RotatedRoi) -> Result<DecodedMovenet, KeypointError> {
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
        let raw = Normalisation {
            mean: [0.0; 3],
            std: [1.0; 3],
        };
        let side = self.desc.input_side();
        sample_roi(image, roi, side, &raw, &mut self.sampled);
        // The network was trained on 8-bit images: round the bilinear samples.
        let mut input = std::mem::take(&mut self.input);
        input.clear();
        input.extend(self.sampled.iter().map(|v| v.round().clamp(0.0, 255.0) as i32));
        let rows = self.infer(&input);
        self.input = input;
        Ok(decode_movenet(roi, &rows?)?)
    }
}

impl KeypointDetector for MoveNet {
    fn model_name(&self) -> &str {
        &self.desc.name
    }

    fn layout(&self) -> KeypointLayout {
        KeypointLayout::Coco17
    }

    fn keypoints_in_roi(&mut self, image: &RgbImage<'_>, roi: &RotatedRoi) -> Result<PersonKeypoints, KeypointError> {
        let d = self.run(image, roi)?;
        Ok(PersonKeypoints {
            person_box: d.person_box(image.width_px, image.height_px, &roi.bounds()),
            presence: d.person_score(),
            keypoints: d.keypoints,
            roi: *roi,
            detection: None,
        })
    }

    fn keypoints_in_box(
        &mut self,
        image: &RgbImage<'_>,
        person_box: &PixelRect,
    ) -> Result<PersonKeypoints, KeypointError> {
        let r = person_box;
        let roi = RotatedRoi::from_box(r, self.config.box_scale)
            .ok_or(KeypointError::BadBox([r.x_min_px, r.y_min_px, r.x_max_px, r.y_max_px]))?;
        self.keypoints_in_roi(image, &roi)
    }
}
