//! Stage 1 shell: the BlazePose person detector in ONNX Runtime. Preprocessing (letterbox to
//! 224², [-1, 1]) and anchors are the companion's; decoding and NMS are [`super::pose_detection`].

use std::path::Path;

use aircap_perception::anchors::{Anchor, ssd_anchors};
use aircap_perception::model_description::{Layout, ModelDescription, ModelKind};
use aircap_perception::preprocess::{CropRect, RgbImage, prepare_input};
use aircap_protocol::PixelRect;
use ort::session::Session;

use super::error::KeypointError;
use super::pose_detection::{DetectorKeypointLayout, check_alignment_layout, decode_rows, suppress};
use super::session::{open_session, run_nhwc};
use super::types::PoseDetection;

pub struct PoseDetectorModel {
    session: Session,
    desc: ModelDescription,
    layout: DetectorKeypointLayout,
    anchors: Vec<Anchor>,
    input: Vec<f32>,
}

impl std::fmt::Debug for PoseDetectorModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PoseDetectorModel")
            .field("model", &self.desc.name)
            .field("anchors", &self.anchors.len())
            .finish()
    }
}

impl PoseDetectorModel {
    pub fn load(description_path: &Path, ort_library: &Path, intra_threads: usize) -> Result<Self, KeypointError> {
        let desc = ModelDescription::load(description_path)?;
        let layout_err = |reason: String| KeypointError::DetectorLayout {
            path: description_path.to_path_buf(),
            reason,
        };
        if desc.kind != ModelKind::BlazeposeDetector || desc.layout != Layout::Nhwc {
            return Err(layout_err(format!(
                "kind {:?} / layout {:?}: need blazepose_detector / nhwc",
                desc.kind, desc.layout
            )));
        }
        let layout = desc.keypoint_layout().ok_or_else(|| {
            layout_err(
                "no keypoint layout (num_coords, keypoint_coord_offset, num_keypoints, num_values_per_keypoint)".into(),
            )
        })?;
        check_alignment_layout(&layout).map_err(|e| layout_err(e.to_string()))?;
        let anchors = desc.anchors.as_ref().map(ssd_anchors).unwrap_or_default();
        if desc.num_boxes.is_some_and(|n| n != anchors.len()) {
            return Err(layout_err(format!(
                "num_boxes {:?} but the [anchors] options give {}",
                desc.num_boxes,
                anchors.len()
            )));
        }
        let scores = desc.scores_output.clone().unwrap_or_default();
        let session = open_session(
            ort_library,
            &desc.model_path(description_path),
            intra_threads,
            &desc.input_name,
            &[&desc.boxes_output, &scores],
        )?;
        Ok(PoseDetectorModel {
            session,
            desc,
            layout,
            anchors,
            input: Vec::new(),
        })
    }

    pub fn description(&self) -> &ModelDescription {
        &self.desc
    }

    /// The raw network on an already prepared input (`224 × 224 × 3`, normalised): boxes and
    /// scores. For benchmarks.
    pub fn infer(&mut self, input: &[f32]) -> Result<(Vec<f32>, Vec<f32>), KeypointError> {
        let (h, w) = (self.desc.input_height as usize, self.desc.input_width as usize);
        let scores = self.desc.scores_output.clone().unwrap_or_default();
        let mut out = run_nhwc(
            &mut self.session,
            &self.desc.name,
            &self.desc.input_name,
            input,
            [h, w],
            &[&self.desc.boxes_output, &scores],
        )?;
        let s = out.pop().unwrap_or_default();
        let b = out.pop().unwrap_or_default();
        Ok((b, s))
    }

    /// People in `crop` of the image (letterboxed into the input), best first, full-image
    /// pixels; `min_score` defaults to the description's.
    pub fn detect(
        &mut self,
        image: &RgbImage<'_>,
        crop: CropRect,
        min_score: Option<f64>,
    ) -> Result<Vec<PoseDetection>, KeypointError> {
        let mut input = std::mem::take(&mut self.input);
        let mapping = prepare_input(image, crop, &self.desc, &mut input);
        let result = self.infer(&input);
        self.input = input;
        let (boxes, scores) = result?;
        let min_score = min_score.unwrap_or(self.desc.min_score_thresh);
        let raw = decode_rows(&self.desc, &self.layout, &self.anchors, &boxes, &scores, min_score)?;
        let weighted = self
            .desc
            .nms_algorithm
            .as_deref()
            .is_some_and(|a| a.eq_ignore_ascii_case("weighted"));
        let kept = suppress(raw, self.desc.nms_iou_threshold, weighted);
        Ok(kept
            .into_iter()
            .map(|d| {
                let face: PixelRect = mapping.rect_to_image(d.x_min, d.y_min, d.x_max, d.y_max);
                let alignment_px = d.keypoints.map(|[x, y]| {
                    let (xi, yi) = mapping.to_image_px(x, y);
                    [xi, yi]
                });
                PoseDetection {
                    face_box: face,
                    alignment_px,
                    score: d.score,
                }
            })
            .collect())
    }
}
