//! The real detector: ONNX Runtime session + the pure pre/post-processing of this module.

use std::path::Path;

use aircap_protocol::{BoxDetection, CameraFrame};
use ort::session::Session;
use ort::session::builder::GraphOptimizationLevel;
use ort::value::TensorRef;
use serde::{Deserialize, Serialize};

use super::anchors::{Anchor, ssd_anchors};
use super::covariance::CornerVarianceModel;
use super::decode::{OutputTensor, decode_ssd, decode_yolo};
use super::detector::{DetectorError, PersonDetector, frame_rgb};
use super::model_description::{ModelDescription, ModelKind};
use super::nms::suppress;
use super::preprocess::{CropRect, InputMapping, RgbImage, prepare_input};
use super::runtime::environment;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectorConfig {
    /// Keep person boxes at or above this score (the original: 0.3).
    pub score_threshold: f64,
    /// At most this many boxes per frame, best first.
    pub max_detections: usize,
    /// ONNX Runtime intra-op threads (this machine has 2 cores; the control loop needs some).
    pub intra_threads: usize,
    pub corner_variance: CornerVarianceModel,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        DetectorConfig {
            score_threshold: 0.3,
            max_detections: 10,
            intra_threads: 1,
            corner_variance: CornerVarianceModel::default(),
        }
    }
}

/// An SSD/YOLO person detector running in ONNX Runtime.
pub struct OnnxDetector {
    session: Session,
    desc: ModelDescription,
    anchors: Vec<Anchor>,
    config: DetectorConfig,
    input: Vec<f32>,
}

impl std::fmt::Debug for OnnxDetector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxDetector")
            .field("model", &self.desc.name)
            .field("anchors", &self.anchors.len())
            .finish()
    }
}

impl OnnxDetector {
    /// Load the model a description file names, with ONNX Runtime from `ort_library`.
    pub fn load(description_path: &Path, ort_library: &Path, config: DetectorConfig) -> Result<Self, DetectorError> {
        let desc = ModelDescription::load(description_path)?;
        let model_path = desc.model_path(description_path);
        let bytes = std::fs::read(&model_path).map_err(|e| DetectorError::Model {
            path: model_path.clone(),
            reason: e.to_string(),
        })?;
        Self::from_memory(desc, &bytes, ort_library, config)
    }

    /// A model already in memory (tests build tiny ones).
    pub fn from_memory(
        desc: ModelDescription,
        model: &[u8],
        ort_library: &Path,
        config: DetectorConfig,
    ) -> Result<Self, DetectorError> {
        desc.validate()?;
        let env = environment(ort_library)?;
        let model_err = |reason: String| DetectorError::Model {
            path: desc.file.clone().into(),
            reason,
        };
        let session = Session::builder(env)
            .and_then(|b| Ok(b.with_optimization_level(GraphOptimizationLevel::Level3)?))
            .and_then(|b| Ok(b.with_intra_threads(config.intra_threads.max(1))?))
            .and_then(|mut b| b.commit_from_memory(model))
            .map_err(|e| model_err(e.to_string()))?;
        for name in [Some(&desc.boxes_output), desc.scores_output.as_ref()]
            .into_iter()
            .flatten()
        {
            if !session.outputs().iter().any(|o| o.name() == name) {
                return Err(model_err(format!(
                    "the model has no output {name:?} (description and model disagree)"
                )));
            }
        }
        if !session.inputs().iter().any(|i| i.name() == desc.input_name) {
            return Err(model_err(format!("the model has no input {:?}", desc.input_name)));
        }
        let anchors = match (&desc.kind, &desc.anchors) {
            (ModelKind::SsdAnchors | ModelKind::BlazeposeDetector, Some(a)) => ssd_anchors(a),
            _ => Vec::new(),
        };
        if let Some(n) = desc.num_boxes
            && !anchors.is_empty()
            && n != anchors.len()
        {
            return Err(model_err(format!(
                "description says {n} boxes, anchors give {}",
                anchors.len()
            )));
        }
        Ok(OnnxDetector {
            session,
            desc,
            anchors,
            config,
            input: Vec::new(),
        })
    }

    pub fn description(&self) -> &ModelDescription {
        &self.desc
    }

    /// Person boxes in `crop` of an RGB image, in full-image pixels, best first.
    pub fn detect_rgb(&mut self, image: &RgbImage<'_>, crop: CropRect) -> Result<Vec<BoxDetection>, DetectorError> {
        let mapping = prepare_input(image, crop, &self.desc, &mut self.input);
        let (w, h) = (self.desc.input_width as usize, self.desc.input_height as usize);
        let shape = match self.desc.layout {
            super::model_description::Layout::Nhwc => [1usize, h, w, 3],
            super::model_description::Layout::Nchw => [1usize, 3, h, w],
        };
        let tensor = TensorRef::from_array_view((shape, self.input.as_slice()))
            .map_err(|e| DetectorError::Inference(e.to_string()))?;
        let outputs = self
            .session
            .run(ort::inputs![self.desc.input_name.as_str() => tensor])
            .map_err(|e| DetectorError::Inference(e.to_string()))?;
        let get = |name: &str| -> Result<(Vec<i64>, &[f32]), DetectorError> {
            let v = outputs
                .get(name)
                .ok_or_else(|| DetectorError::MissingOutput(name.to_string()))?;
            let (shape, data) = v
                .try_extract_tensor::<f32>()
                .map_err(|_| DetectorError::MissingOutput(name.to_string()))?;
            Ok((shape.to_vec(), data))
        };
        let threshold = self.config.score_threshold;
        let candidates = match self.desc.kind {
            ModelKind::SsdAnchors | ModelKind::BlazeposeDetector => {
                let (bs, bd) = get(&self.desc.boxes_output)?;
                let scores_name = self.desc.scores_output.clone().unwrap_or_default();
                let (ss, sd) = get(&scores_name)?;
                decode_ssd(
                    &self.desc,
                    &self.anchors,
                    OutputTensor { shape: &bs, data: bd },
                    OutputTensor { shape: &ss, data: sd },
                    threshold,
                )?
            }
            ModelKind::Yolo => {
                let (bs, bd) = get(&self.desc.boxes_output)?;
                decode_yolo(&self.desc, OutputTensor { shape: &bs, data: bd }, threshold)?
            }
        };
        drop(outputs);
        let weighted = self
            .desc
            .nms_algorithm
            .as_deref()
            .is_some_and(|a| a.eq_ignore_ascii_case("weighted"));
        let kept = suppress(candidates, self.desc.nms_iou_threshold, weighted);
        Ok(self.to_detections(&mapping, kept.into_iter().take(self.config.max_detections)))
    }

    fn to_detections(
        &self,
        mapping: &InputMapping,
        kept: impl Iterator<Item = super::nms::Candidate>,
    ) -> Vec<BoxDetection> {
        let var = self.config.corner_variance.corner_var_px2(&mapping.crop);
        kept.filter_map(|c| {
            let rect = mapping.rect_to_image(c.x_min, c.y_min, c.x_max, c.y_max);
            (rect.width_px() > 0.0 && rect.height_px() > 0.0).then_some(BoxDetection {
                rect,
                score: c.score.clamp(0.0, 1.0),
                corner_var_px2: var,
            })
        })
        .collect()
    }
}

impl PersonDetector for OnnxDetector {
    fn name(&self) -> &str {
        &self.desc.name
    }

    fn detect(&mut self, frame: &CameraFrame, crop: CropRect) -> Result<Vec<BoxDetection>, DetectorError> {
        let rgb = frame_rgb(frame)?;
        let image = RgbImage::new(frame.width_px, frame.height_px, &rgb)?;
        self.detect_rgb(&image, crop)
    }
}
