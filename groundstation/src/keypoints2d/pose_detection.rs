//! Stage 1 post-processing, pure: BlazePose detector rows → boxes + alignment keypoints
//! (MediaPipe `TensorsToDetectionsCalculator`), then MediaPipe's weighted non-maximum
//! suppression, which also averages the keypoints.
//!
//! Anchors and the description (with its keypoint layout of the rows) come from
//! `aircap_perception`; what BlazePose needs of that layout is checked here.

use aircap_perception::anchors::Anchor;
pub use aircap_perception::model_description::DetectorKeypointLayout;
use aircap_perception::model_description::ModelDescription;

/// Stage 1 needs at least the hip centre and the full-body circle point.
pub const ALIGNMENT_KEYPOINTS: usize = 4;

/// A decoded detection in normalised network-input coordinates (0..1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawDetection {
    pub x_min: f64,
    pub y_min: f64,
    pub x_max: f64,
    pub y_max: f64,
    pub keypoints: [[f64; 2]; ALIGNMENT_KEYPOINTS],
    pub score: f64,
}

impl RawDetection {
    fn area(&self) -> f64 {
        (self.x_max - self.x_min).max(0.0) * (self.y_max - self.y_min).max(0.0)
    }

    pub fn iou(&self, o: &RawDetection) -> f64 {
        let ix = (self.x_max.min(o.x_max) - self.x_min.max(o.x_min)).max(0.0);
        let iy = (self.y_max.min(o.y_max) - self.y_min.max(o.y_min)).max(0.0);
        let inter = ix * iy;
        let union = self.area() + o.area() - inter;
        if union > 0.0 { inter / union } else { 0.0 }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseDecodeError {
    #[error("detector boxes output has {got} values, expected {rows} rows × {num_coords}")]
    Boxes { got: usize, rows: usize, num_coords: usize },
    #[error("detector scores output has {got} values, expected {rows}")]
    Scores { got: usize, rows: usize },
    #[error("detector keypoint layout: {0}")]
    Layout(String),
}

/// Checks that `layout` holds the alignment keypoints stage 1 needs and fits a row.
pub fn check_alignment_layout(layout: &DetectorKeypointLayout) -> Result<(), PoseDecodeError> {
    let l = layout;
    let end = l.keypoint_coord_offset + l.num_keypoints * l.num_values_per_keypoint;
    if l.num_keypoints < ALIGNMENT_KEYPOINTS || l.num_values_per_keypoint < 2 || end > l.num_coords || l.num_coords < 4
    {
        return Err(PoseDecodeError::Layout(format!(
            "{} keypoints × {} values from {} do not fit {} coords (need ≥ {ALIGNMENT_KEYPOINTS} keypoints)",
            l.num_keypoints, l.num_values_per_keypoint, l.keypoint_coord_offset, l.num_coords
        )));
    }
    Ok(())
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// Rows scoring at least `min_score`, decoded with MediaPipe's `xywh` box coder (no
/// exponential): centre and keypoints offset by `value / box_scale · anchor size`.
pub fn decode_rows(
    desc: &ModelDescription,
    layout: &DetectorKeypointLayout,
    anchors: &[Anchor],
    boxes: &[f32],
    scores: &[f32],
    min_score: f64,
) -> Result<Vec<RawDetection>, PoseDecodeError> {
    check_alignment_layout(layout)?;
    let (rows, nc) = (anchors.len(), layout.num_coords);
    if boxes.len() != rows * nc {
        return Err(PoseDecodeError::Boxes {
            got: boxes.len(),
            rows,
            num_coords: nc,
        });
    }
    if scores.len() != rows {
        return Err(PoseDecodeError::Scores {
            got: scores.len(),
            rows,
        });
    }
    let [s0, s1, s2, s3] = desc.box_scale;
    let clip = desc.score_clipping_thresh.filter(|t| *t > 0.0);
    let mut out = Vec::new();
    for (n, a) in anchors.iter().enumerate() {
        let raw = scores[n];
        let score = sigmoid(clip.map_or(raw, |t| raw.clamp(-t, t))) as f64;
        // NaN scores never pass.
        if score.is_nan() || score < min_score {
            continue;
        }
        let r = &boxes[n * nc..(n + 1) * nc];
        let b = &r[desc.box_coord_offset..];
        let xc = b[0] / s0 * a.w + a.x_center;
        let yc = b[1] / s1 * a.h + a.y_center;
        let (w, h) = if desc.apply_exponential_on_box_size {
            ((b[2] / s2).exp() * a.w, (b[3] / s3).exp() * a.h)
        } else {
            (b[2] / s2 * a.w, b[3] / s3 * a.h)
        };
        let keypoints = std::array::from_fn(|k| {
            let o = layout.keypoint_coord_offset + k * layout.num_values_per_keypoint;
            [
                (r[o] / s0 * a.w + a.x_center) as f64,
                (r[o + 1] / s1 * a.h + a.y_center) as f64,
            ]
        });
        let d = RawDetection {
            x_min: (xc - 0.5 * w) as f64,
            y_min: (yc - 0.5 * h) as f64,
            x_max: (xc + 0.5 * w) as f64,
            y_max: (yc + 0.5 * h) as f64,
            keypoints,
            score,
        };
        let finite = [d.x_min, d.y_min, d.x_max, d.y_max]
            .iter()
            .chain(d.keypoints.iter().flatten())
            .all(|v| v.is_finite());
        if finite {
            out.push(d);
        }
    }
    Ok(out)
}

/// MediaPipe's non-maximum suppression: take the best remaining detection, gather every
/// remaining one overlapping it by more than `iou_threshold` (itself included); `weighted`
/// (MediaPipe's `WEIGHTED`) outputs their score-weighted mean box and keypoints with the best
/// score, otherwise the best one alone. Best first.
pub fn suppress(mut dets: Vec<RawDetection>, iou_threshold: f64, weighted: bool) -> Vec<RawDetection> {
    dets.retain(|d| d.score.is_finite() && d.area() > 0.0);
    dets.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut out = Vec::new();
    while let Some(best) = dets.first().copied() {
        let (group, rest): (Vec<RawDetection>, Vec<RawDetection>) = dets
            .into_iter()
            .partition(|d| d.iou(&best) > iou_threshold || *d == best);
        dets = rest;
        if !weighted {
            out.push(best);
            continue;
        }
        let total: f64 = group.iter().map(|d| d.score).sum();
        let mean = |f: &dyn Fn(&RawDetection) -> f64| group.iter().map(|d| f(d) * d.score).sum::<f64>() / total;
        out.push(RawDetection {
            x_min: mean(&|d| d.x_min),
            y_min: mean(&|d| d.y_min),
            x_max: mean(&|d| d.x_max),
            y_max: mean(&|d| d.y_max),
            keypoints: std::array::from_fn(|k| [mean(&|d| d.keypoints[k][0]), mean(&|d| d.keypoints[k][1])]),
            score: best.score,
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use aircap_perception::model_description::ModelDescription;
    use std::path::Path;

    fn desc() -> ModelDescription {
        let toml = r#"
name = "bp"
file = "bp.onnx"
kind = "blazepose_detector"
input_name = "input_1"
input_width = 224
input_height = 224
layout = "nhwc"
channel_order = "rgb"
letterbox = true
normalize_mean = [127.5, 127.5, 127.5]
normalize_std = [127.5, 127.5, 127.5]
boxes_output = "Identity"
scores_output = "Identity_1"
score_activation = "sigmoid"
score_clipping_thresh = 100.0
num_classes = 1
person_class = 0
box_coder = "mediapipe_xywh"
box_scale = [224.0, 224.0, 224.0, 224.0]
[anchors]
num_layers = 1
min_scale = 0.1
max_scale = 0.7
input_size_width = 224
input_size_height = 224
strides = [8]
"#;
        ModelDescription::from_toml_str(toml, Path::new("bp.toml")).unwrap()
    }

    const LAYOUT: DetectorKeypointLayout = DetectorKeypointLayout {
        num_coords: 12,
        keypoint_coord_offset: 4,
        num_keypoints: 4,
        num_values_per_keypoint: 2,
    };

    #[test]
    fn rows_decode_relative_to_the_anchor_in_input_pixels() {
        let anchors = [
            Anchor {
                x_center: 0.5,
                y_center: 0.5,
                w: 1.0,
                h: 1.0,
            },
            Anchor {
                x_center: 0.1,
                y_center: 0.1,
                w: 1.0,
                h: 1.0,
            },
        ];
        // Row 0: centre shifted by +22.4 px in x, 44.8 × 22.4 px box, hip keypoint 11.2 px below.
        let mut boxes = vec![0.0f32; 24];
        boxes[..4].copy_from_slice(&[22.4, 0.0, 44.8, 22.4]);
        boxes[4..6].copy_from_slice(&[0.0, 11.2]);
        let scores = [2.0f32, -5.0];
        let d = decode_rows(&desc(), &LAYOUT, &anchors, &boxes, &scores, 0.5).unwrap();
        assert_eq!(d.len(), 1, "the low-scoring row is dropped");
        let d = d[0];
        assert!((d.x_min - 0.5).abs() < 1e-6 && (d.x_max - 0.7).abs() < 1e-6, "{d:?}");
        assert!((d.y_min - 0.45).abs() < 1e-6 && (d.y_max - 0.55).abs() < 1e-6);
        assert!((d.keypoints[0][0] - 0.5).abs() < 1e-6 && (d.keypoints[0][1] - 0.55).abs() < 1e-6);
        assert!((d.score - 1.0 / (1.0 + (-2.0f64).exp())).abs() < 1e-6);
        let e = decode_rows(&desc(), &LAYOUT, &anchors, &boxes[..20], &scores, 0.5).unwrap_err();
        assert!(matches!(e, PoseDecodeError::Boxes { .. }));
        let bad = DetectorKeypointLayout {
            num_keypoints: 5,
            ..LAYOUT
        };
        assert!(matches!(
            decode_rows(&desc(), &bad, &anchors, &boxes, &scores, 0.5),
            Err(PoseDecodeError::Layout(_))
        ));
    }

    fn det(x: f64, kx: f64, score: f64) -> RawDetection {
        RawDetection {
            x_min: x,
            y_min: 0.0,
            x_max: x + 0.2,
            y_max: 0.2,
            keypoints: [[kx, 0.5]; 4],
            score,
        }
    }

    #[test]
    fn weighted_nms_averages_boxes_and_keypoints_of_a_cluster() {
        let dets = vec![det(0.0, 0.1, 0.9), det(0.02, 0.4, 0.3), det(0.6, 0.7, 0.8)];
        let plain = suppress(dets.clone(), 0.3, false);
        assert_eq!(plain, vec![det(0.0, 0.1, 0.9), det(0.6, 0.7, 0.8)]);
        let out = suppress(dets, 0.3, true);
        assert_eq!(out.len(), 2);
        assert_eq!(out[0].score, 0.9);
        // (0.1·0.9 + 0.4·0.3) / 1.2 = 0.175
        assert!((out[0].keypoints[0][0] - 0.175).abs() < 1e-12, "{:?}", out[0]);
        assert!((out[0].x_min - 0.005).abs() < 1e-12);
        let lone = det(0.6, 0.7, 0.8);
        assert!(
            (out[1].x_max - lone.x_max).abs() < 1e-12
                && (out[1].keypoints[3][0] - 0.7).abs() < 1e-12
                && out[1].score == 0.8
        );
        assert!(suppress(vec![], 0.3, true).is_empty());
    }
}
