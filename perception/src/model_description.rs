//! The detector model description (`<model>.toml` next to the `.onnx`, written by
//! `models/prepare/detectors.py`; format documented in docs/models.md), read through the one
//! loader in [`crate::description`]. Pure: parsing and validation only.

use std::path::{Path, PathBuf};

use serde::Deserialize;

pub use crate::description::DescriptionError;
use crate::description::{self, Description};

/// How the network's raw outputs are turned into boxes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    /// SSD with anchors: box encodings `[1, N, ≥4]` + class scores `[1, N, C]`.
    SsdAnchors,
    /// MediaPipe's BlazePose person detector: SSD with anchors, one class, keypoints.
    BlazeposeDetector,
    /// YOLO-style: one output of boxes in input pixels with objectness / class scores.
    Yolo,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Layout {
    Nhwc,
    Nchw,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ChannelOrder {
    Rgb,
    Bgr,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ScoreActivation {
    None,
    Sigmoid,
    Softmax,
}

/// How raw box rows are decoded against anchors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BoxCoder {
    /// `[ty, tx, th, tw]`, `box_scale = [y, x, h, w]`.
    SsdYxhw,
    /// `[tx, ty, tw, th, keypoints…]`, `box_scale = [x, y, w, h]`.
    MediapipeXywh,
    /// YOLOv5 rows `[cx, cy, w, h, objectness, class…]` in input pixels, shape `[1, N, 5 + C]`.
    YoloV5,
    /// YOLOv8 `[1, 4 + C, N]`: `cx, cy, w, h, class…` in input pixels, no objectness.
    YoloV8,
}

/// MediaPipe `SsdAnchorsCalculatorOptions`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct AnchorOptions {
    pub num_layers: usize,
    pub min_scale: f32,
    pub max_scale: f32,
    pub input_size_width: u32,
    pub input_size_height: u32,
    #[serde(default = "half")]
    pub anchor_offset_x: f32,
    #[serde(default = "half")]
    pub anchor_offset_y: f32,
    pub strides: Vec<u32>,
    #[serde(default)]
    pub aspect_ratios: Vec<f32>,
    #[serde(default)]
    pub reduce_boxes_in_lowest_layer: bool,
    #[serde(default = "one")]
    pub interpolated_scale_aspect_ratio: f32,
    #[serde(default)]
    pub fixed_anchor_size: bool,
    #[serde(default)]
    pub feature_map_width: Vec<u32>,
    #[serde(default)]
    pub feature_map_height: Vec<u32>,
}

fn half() -> f32 {
    0.5
}
fn one() -> f32 {
    1.0
}
fn default_nms_iou() -> f64 {
    0.45
}
fn default_min_score() -> f64 {
    0.3
}

/// A detector model description.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct ModelDescription {
    pub name: String,
    /// The `.onnx` file, relative to the description's directory.
    pub file: String,
    pub kind: ModelKind,
    pub input_name: String,
    pub input_width: u32,
    pub input_height: u32,
    pub layout: Layout,
    pub channel_order: ChannelOrder,
    /// Keep the aspect ratio and pad (true) or stretch (false) into the input.
    #[serde(default)]
    pub letterbox: bool,
    /// The network sees `(x − mean) / std` with `x` in 0..255.
    pub normalize_mean: [f32; 3],
    pub normalize_std: [f32; 3],
    pub boxes_output: String,
    /// Absent for YOLO models whose single output holds boxes and scores.
    #[serde(default)]
    pub scores_output: Option<String>,
    pub score_activation: ScoreActivation,
    #[serde(default)]
    pub score_clipping_thresh: Option<f32>,
    pub num_classes: usize,
    #[serde(default)]
    pub num_boxes: Option<usize>,
    pub person_class: usize,
    pub box_coder: BoxCoder,
    #[serde(default = "unit_scale")]
    pub box_scale: [f32; 4],
    #[serde(default)]
    pub apply_exponential_on_box_size: bool,
    #[serde(default)]
    pub box_coord_offset: usize,
    /// Candidates below this score are not decoded at all (the person threshold is separate).
    #[serde(default = "default_min_score")]
    pub min_score_thresh: f64,
    #[serde(default = "default_nms_iou")]
    pub nms_iou_threshold: f64,
    /// `"weighted"` (MediaPipe: overlapping boxes are averaged, weighted by score) or anything
    /// else for plain greedy suppression.
    #[serde(default)]
    pub nms_algorithm: Option<String>,
    #[serde(default)]
    pub anchors: Option<AnchorOptions>,
    /// Rows that carry keypoints after the box (BlazePose's detector): values per row, where
    /// the keypoints start, how many, values each. All four or none; see
    /// [`ModelDescription::keypoint_layout`].
    #[serde(default)]
    pub num_coords: Option<usize>,
    #[serde(default)]
    pub keypoint_coord_offset: Option<usize>,
    #[serde(default)]
    pub num_keypoints: Option<usize>,
    #[serde(default)]
    pub num_values_per_keypoint: Option<usize>,
}

/// Where a detector's rows carry keypoints (BlazePose's detector: 4 alignment points after
/// the 4 box values).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DetectorKeypointLayout {
    /// Values per row (4 box + keypoints × values).
    pub num_coords: usize,
    pub keypoint_coord_offset: usize,
    pub num_keypoints: usize,
    pub num_values_per_keypoint: usize,
}

fn unit_scale() -> [f32; 4] {
    [1.0; 4]
}

impl ModelDescription {
    pub fn from_toml_str(text: &str, origin: &Path) -> Result<Self, DescriptionError> {
        description::parse(text, origin)
    }

    pub fn load(path: &Path) -> Result<Self, DescriptionError> {
        description::load(path)
    }

    /// The checks [`Self::load`] runs (for descriptions built in code).
    pub fn validate(&self) -> Result<(), DescriptionError> {
        <Self as Description>::validate(self)
    }

    /// The model file next to a description at `description_path`.
    pub fn model_path(&self, description_path: &Path) -> PathBuf {
        description::model_path(description_path, &self.file)
    }

    /// The keypoint layout of the rows, when the description has one (validated: all four
    /// keys or none, and the keypoints fit in a row).
    pub fn keypoint_layout(&self) -> Option<DetectorKeypointLayout> {
        Some(DetectorKeypointLayout {
            num_coords: self.num_coords?,
            keypoint_coord_offset: self.keypoint_coord_offset?,
            num_keypoints: self.num_keypoints?,
            num_values_per_keypoint: self.num_values_per_keypoint?,
        })
    }
}

impl Description for ModelDescription {
    const WHAT: &'static str = "detector";

    fn name(&self) -> &str {
        &self.name
    }

    fn file(&self) -> &str {
        &self.file
    }

    fn validate(&self) -> Result<(), DescriptionError> {
        let bad = |field: &'static str, reason: String| Err(self.invalid(field, reason));
        if self.input_width == 0 || self.input_height == 0 || self.input_width > 4096 || self.input_height > 4096 {
            return bad(
                "input_width/input_height",
                format!("{}×{} is not a usable input size", self.input_width, self.input_height),
            );
        }
        if self.normalize_std.iter().any(|s| !(s.is_finite() && *s != 0.0))
            || self.normalize_mean.iter().any(|m| !m.is_finite())
        {
            return bad("normalize_std/normalize_mean", "must be finite, std non-zero".into());
        }
        if self.num_classes == 0 || self.person_class >= self.num_classes {
            return bad(
                "person_class",
                format!("{} is not below num_classes {}", self.person_class, self.num_classes),
            );
        }
        if self.box_scale.iter().any(|s| !(s.is_finite() && *s != 0.0)) {
            return bad("box_scale", "must be finite and non-zero".into());
        }
        if !(0.0..=1.0).contains(&self.nms_iou_threshold) {
            return bad(
                "nms_iou_threshold",
                format!("{} is outside 0..1", self.nms_iou_threshold),
            );
        }
        let keypoint_keys = [
            self.num_coords,
            self.keypoint_coord_offset,
            self.num_keypoints,
            self.num_values_per_keypoint,
        ];
        if keypoint_keys.iter().any(Option::is_some) {
            let Some(k) = self.keypoint_layout() else {
                return bad(
                    "num_coords/keypoint_coord_offset/num_keypoints/num_values_per_keypoint",
                    "give all four or none".into(),
                );
            };
            let end = k.keypoint_coord_offset + k.num_keypoints * k.num_values_per_keypoint;
            if k.num_coords < 4 || end > k.num_coords {
                return bad(
                    "num_coords",
                    format!(
                        "{} keypoints × {} values from {} do not fit {} coords",
                        k.num_keypoints, k.num_values_per_keypoint, k.keypoint_coord_offset, k.num_coords
                    ),
                );
            }
        }
        match self.kind {
            ModelKind::SsdAnchors | ModelKind::BlazeposeDetector => {
                let Some(a) = &self.anchors else {
                    return bad("anchors", "an SSD model needs an [anchors] table".into());
                };
                if a.strides.is_empty() || a.num_layers == 0 || a.num_layers > a.strides.len() {
                    return bad("anchors.strides", "need num_layers ≥ 1 strides".into());
                }
                if a.strides.contains(&0) {
                    return bad("anchors.strides", "a stride of 0".into());
                }
                if !a.feature_map_width.is_empty()
                    && (a.feature_map_width.len() < a.num_layers || a.feature_map_height.len() < a.num_layers)
                {
                    return bad("anchors.feature_map_*", "fewer entries than layers".into());
                }
                if self.scores_output.is_none() {
                    return bad("scores_output", "an SSD model needs a scores output".into());
                }
                if matches!(self.box_coder, BoxCoder::YoloV5 | BoxCoder::YoloV8) {
                    return bad("box_coder", "a YOLO coder on an SSD model".into());
                }
            }
            ModelKind::Yolo => {
                if !matches!(self.box_coder, BoxCoder::YoloV5 | BoxCoder::YoloV8) {
                    return bad("box_coder", "a YOLO model needs box_coder yolo_v5 or yolo_v8".into());
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SSD: &str = r#"
name = "ssd_mobilenetv2_oidv4"
file = "ssd_mobilenetv2_oidv4.onnx"
kind = "ssd_anchors"
input_name = "input"
input_width = 300
input_height = 300
layout = "nhwc"
channel_order = "rgb"
letterbox = false
normalize_mean = [127.5, 127.5, 127.5]
normalize_std = [127.5, 127.5, 127.5]
boxes_output = "raw_outputs/box_encodings"
scores_output = "raw_outputs/class_predictions"
score_activation = "sigmoid"
num_classes = 602
num_boxes = 1917
person_class = 69
labels_file = "oidv4_labelmap.txt"
box_coder = "ssd_yxhw"
box_scale = [10.0, 10.0, 5.0, 5.0]
apply_exponential_on_box_size = true
min_score_thresh = 0.3
nms_iou_threshold = 0.45
nms_algorithm = "weighted"

[anchors]
generator = "mediapipe_ssd_anchors"
num_layers = 6
min_scale = 0.2
max_scale = 0.95
input_size_width = 300
input_size_height = 300
anchor_offset_x = 0.5
anchor_offset_y = 0.5
strides = [16, 32, 64, 128, 256, 512]
aspect_ratios = [1.0, 2.0, 0.5, 3.0, 0.3333]
reduce_boxes_in_lowest_layer = true
interpolated_scale_aspect_ratio = 1.0
fixed_anchor_size = false
"#;

    #[test]
    fn parses_the_preparation_format() {
        let d = ModelDescription::from_toml_str(SSD, Path::new("x.toml")).unwrap();
        assert_eq!(d.kind, ModelKind::SsdAnchors);
        assert_eq!(d.box_coder, BoxCoder::SsdYxhw);
        assert_eq!(d.person_class, 69);
        assert_eq!(d.anchors.as_ref().unwrap().strides.len(), 6);
        assert_eq!(
            d.model_path(Path::new("/m/d/x.toml")),
            PathBuf::from("/m/d/ssd_mobilenetv2_oidv4.onnx")
        );
    }

    #[test]
    fn rejects_a_person_class_out_of_range_and_missing_anchors() {
        let e =
            ModelDescription::from_toml_str(&SSD.replace("person_class = 69", "person_class = 700"), Path::new("x"))
                .unwrap_err();
        assert!(e.to_string().contains("person_class"), "{e}");
        let cut = SSD.split("[anchors]").next().unwrap();
        let e = ModelDescription::from_toml_str(cut, Path::new("x")).unwrap_err();
        assert!(e.to_string().contains("anchors"), "{e}");
        let e = ModelDescription::from_toml_str("name = 3", Path::new("bad.toml")).unwrap_err();
        assert!(matches!(e, DescriptionError::Parse { .. }));
    }

    #[test]
    fn keypoint_rows_need_all_four_keys_and_must_fit() {
        assert_eq!(
            ModelDescription::from_toml_str(SSD, Path::new("x"))
                .unwrap()
                .keypoint_layout(),
            None
        );
        let with = |keys: &str| SSD.replace("[anchors]", &format!("{keys}\n[anchors]"));
        let full = "num_coords = 12\nkeypoint_coord_offset = 4\nnum_keypoints = 4\nnum_values_per_keypoint = 2";
        let d = ModelDescription::from_toml_str(&with(full), Path::new("x")).unwrap();
        assert_eq!(
            d.keypoint_layout(),
            Some(DetectorKeypointLayout {
                num_coords: 12,
                keypoint_coord_offset: 4,
                num_keypoints: 4,
                num_values_per_keypoint: 2,
            })
        );
        let e = ModelDescription::from_toml_str(&with("num_coords = 12"), Path::new("x")).unwrap_err();
        assert!(e.to_string().contains("all four"), "{e}");
        let e = ModelDescription::from_toml_str(&with(&full.replace("= 12", "= 10")), Path::new("x")).unwrap_err();
        assert!(e.to_string().contains("do not fit"), "{e}");
    }
}
