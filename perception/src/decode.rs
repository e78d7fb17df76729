//! Raw network outputs → person candidates in normalised input coordinates.

use super::anchors::Anchor;
use super::model_description::{BoxCoder, ModelDescription, ScoreActivation};
use super::nms::Candidate;

/// A model output: its shape and row-major data.
#[derive(Debug, Clone, Copy)]
pub struct OutputTensor<'a> {
    pub shape: &'a [i64],
    pub data: &'a [f32],
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    #[error("output {output}: shape {shape:?} does not fit {expected}")]
    Shape {
        output: &'static str,
        shape: Vec<i64>,
        expected: String,
    },
    #[error("model has {rows} box rows but {anchors} anchors were generated")]
    AnchorCount { rows: usize, anchors: usize },
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

fn activate(desc: &ModelDescription, raw: f32) -> f32 {
    let raw = match desc.score_clipping_thresh {
        Some(t) if t > 0.0 => raw.clamp(-t, t),
        _ => raw,
    };
    match desc.score_activation {
        ScoreActivation::Sigmoid => sigmoid(raw),
        ScoreActivation::None | ScoreActivation::Softmax => raw,
    }
}

/// The person score of row `n` of a `[.., N, C]` class tensor.
fn person_score(desc: &ModelDescription, scores: &[f32], n: usize, c: usize) -> f32 {
    let row = &scores[n * c..(n + 1) * c];
    match desc.score_activation {
        ScoreActivation::Softmax => {
            let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let sum: f32 = row.iter().map(|v| (v - max).exp()).sum();
            (row[desc.person_class] - max).exp() / sum
        }
        _ => activate(desc, row[desc.person_class]),
    }
}

fn rows_and_width(t: &OutputTensor<'_>, output: &'static str, min_width: usize) -> Result<(usize, usize), DecodeError> {
    let err = || DecodeError::Shape {
        output,
        shape: t.shape.to_vec(),
        expected: format!("[1, N, ≥{min_width}]"),
    };
    let width = *t.shape.last().ok_or_else(err)?;
    if width < min_width as i64 || t.shape.iter().any(|d| *d <= 0) {
        return Err(err());
    }
    let width = width as usize;
    if !t.data.len().is_multiple_of(width) {
        return Err(err());
    }
    Ok((t.data.len() / width, width))
}

/// SSD (MediaPipe-style) decoding with anchors.
pub fn decode_ssd(
    desc: &ModelDescription,
    anchors: &[Anchor],
    boxes: OutputTensor<'_>,
    scores: OutputTensor<'_>,
    score_threshold: f64,
) -> Result<Vec<Candidate>, DecodeError> {
    let (rows, width) = rows_and_width(&boxes, "boxes", desc.box_coord_offset + 4)?;
    if rows != anchors.len() {
        return Err(DecodeError::AnchorCount {
            rows,
            anchors: anchors.len(),
        });
    }
    let c = desc.num_classes;
    if scores.data.len() != rows * c {
        return Err(DecodeError::Shape {
            output: "scores",
            shape: scores.shape.to_vec(),
            expected: format!("[1, {rows}, {c}] (num_classes from the description)"),
        });
    }
    let [s0, s1, s2, s3] = desc.box_scale;
    let mut out = Vec::new();
    for (n, a) in anchors.iter().enumerate() {
        let score = person_score(desc, scores.data, n, c) as f64;
        // NaN scores fail this too.
        if score.is_nan() || score < score_threshold {
            continue;
        }
        let r = &boxes.data[n * width + desc.box_coord_offset..n * width + desc.box_coord_offset + 4];
        let (xc, yc, tw, th) = match desc.box_coder {
            BoxCoder::SsdYxhw => (
                r[1] / s1 * a.w + a.x_center,
                r[0] / s0 * a.h + a.y_center,
                r[3] / s3,
                r[2] / s2,
            ),
            // Validated away for SSD kinds; treat as xywh rather than panic.
            _ => (
                r[0] / s0 * a.w + a.x_center,
                r[1] / s1 * a.h + a.y_center,
                r[2] / s2,
                r[3] / s3,
            ),
        };
        let (w, h) = if desc.apply_exponential_on_box_size {
            (tw.exp() * a.w, th.exp() * a.h)
        } else {
            (tw * a.w, th * a.h)
        };
        let cand = Candidate {
            x_min: (xc - 0.5 * w) as f64,
            y_min: (yc - 0.5 * h) as f64,
            x_max: (xc + 0.5 * w) as f64,
            y_max: (yc + 0.5 * h) as f64,
            score,
        };
        if [cand.x_min, cand.y_min, cand.x_max, cand.y_max]
            .iter()
            .all(|v| v.is_finite())
        {
            out.push(cand);
        }
    }
    Ok(out)
}

/// YOLO decoding: boxes `cx, cy, w, h` in input pixels.
pub fn decode_yolo(
    desc: &ModelDescription,
    output: OutputTensor<'_>,
    score_threshold: f64,
) -> Result<Vec<Candidate>, DecodeError> {
    let c = desc.num_classes;
    let (iw, ih) = (desc.input_width as f32, desc.input_height as f32);
    let mut out = Vec::new();
    let mut push = |cx: f32, cy: f32, w: f32, h: f32, score: f32| {
        let score = score as f64;
        if score >= score_threshold && w > 0.0 && h > 0.0 {
            out.push(Candidate {
                x_min: ((cx - 0.5 * w) / iw) as f64,
                y_min: ((cy - 0.5 * h) / ih) as f64,
                x_max: ((cx + 0.5 * w) / iw) as f64,
                y_max: ((cy + 0.5 * h) / ih) as f64,
                score,
            });
        }
    };
    match desc.box_coder {
        BoxCoder::YoloV8 => {
            let shape_err = || DecodeError::Shape {
                output: "boxes",
                shape: output.shape.to_vec(),
                expected: format!("[1, {}, N]", 4 + c),
            };
            if output.shape.len() < 2 || output.shape[output.shape.len() - 2] != (4 + c) as i64 {
                return Err(shape_err());
            }
            let n = *output.shape.last().ok_or_else(shape_err)? as usize;
            if output.data.len() != (4 + c) * n {
                return Err(shape_err());
            }
            let at = |k: usize, i: usize| output.data[k * n + i];
            for i in 0..n {
                let score = if desc.score_activation == ScoreActivation::Softmax {
                    let row: Vec<f32> = (0..c).map(|k| at(4 + k, i)).collect();
                    person_score(desc, &row, 0, c)
                } else {
                    activate(desc, at(4 + desc.person_class, i))
                };
                push(at(0, i), at(1, i), at(2, i), at(3, i), score);
            }
        }
        _ => {
            let (rows, width) = rows_and_width(&output, "boxes", 5 + c)?;
            for i in 0..rows {
                let r = &output.data[i * width..(i + 1) * width];
                let cls = if desc.score_activation == ScoreActivation::Softmax {
                    person_score(desc, &r[5..5 + c], 0, c)
                } else {
                    activate(desc, r[5 + desc.person_class])
                };
                push(r[0], r[1], r[2], r[3], activate(desc, r[4]) * cls);
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model_description::{Layout, ModelKind};

    fn ssd_desc() -> ModelDescription {
        let mut d = crate::preprocess::tests::desc(4, 4, Layout::Nhwc, false);
        d.kind = ModelKind::SsdAnchors;
        d.box_coder = BoxCoder::SsdYxhw;
        d.box_scale = [10.0, 10.0, 5.0, 5.0];
        d.apply_exponential_on_box_size = true;
        d.score_activation = ScoreActivation::Sigmoid;
        d.num_classes = 2;
        d.person_class = 1;
        d
    }

    #[test]
    fn ssd_zero_encoding_decodes_to_the_anchor() {
        let d = ssd_desc();
        let anchors = [
            Anchor {
                x_center: 0.5,
                y_center: 0.25,
                w: 0.2,
                h: 0.4,
            },
            Anchor {
                x_center: 0.1,
                y_center: 0.1,
                w: 0.1,
                h: 0.1,
            },
        ];
        let boxes = [0.0f32, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0];
        let scores = [0.0f32, 3.0, 0.0, -3.0];
        let out = decode_ssd(
            &d,
            &anchors,
            OutputTensor {
                shape: &[1, 2, 4],
                data: &boxes,
            },
            OutputTensor {
                shape: &[1, 2, 2],
                data: &scores,
            },
            0.3,
        )
        .unwrap();
        assert_eq!(out.len(), 1);
        let c = out[0];
        assert!((c.x_min - 0.4).abs() < 1e-6 && (c.x_max - 0.6).abs() < 1e-6);
        assert!((c.y_min - 0.05).abs() < 1e-6 && (c.y_max - 0.45).abs() < 1e-6);
        assert!((c.score - sigmoid(3.0) as f64).abs() < 1e-6);
        let err = decode_ssd(
            &d,
            &anchors[..1],
            OutputTensor {
                shape: &[1, 2, 4],
                data: &boxes,
            },
            OutputTensor {
                shape: &[1, 2, 2],
                data: &scores,
            },
            0.3,
        );
        assert!(matches!(err, Err(DecodeError::AnchorCount { .. })));
    }

    #[test]
    fn ssd_offsets_shift_the_centre_by_the_scaled_anchor_size() {
        let d = ssd_desc();
        let anchors = [Anchor {
            x_center: 0.5,
            y_center: 0.5,
            w: 0.2,
            h: 0.2,
        }];
        // ty = 10 → cy += 1·h; tw = 5·ln 2 → w doubles.
        let boxes = [10.0f32, 0.0, 0.0, 5.0 * 2f32.ln()];
        let out = decode_ssd(
            &d,
            &anchors,
            OutputTensor {
                shape: &[1, 1, 4],
                data: &boxes,
            },
            OutputTensor {
                shape: &[1, 1, 2],
                data: &[0.0, 5.0],
            },
            0.3,
        )
        .unwrap();
        assert!(
            (out[0].y_min - 0.6).abs() < 1e-6 && (out[0].x_max - 0.7).abs() < 1e-6,
            "{:?}",
            out[0]
        );
    }

    #[test]
    fn yolo_v5_and_v8_layouts() {
        let mut d = crate::preprocess::tests::desc(100, 100, Layout::Nchw, false);
        d.num_classes = 2;
        d.person_class = 0;
        let rows = [
            50.0f32, 50.0, 20.0, 40.0, 0.9, 0.8, 0.1, 10.0, 10.0, 5.0, 5.0, 0.1, 0.9, 0.9,
        ];
        let out = decode_yolo(
            &d,
            OutputTensor {
                shape: &[1, 2, 7],
                data: &rows,
            },
            0.3,
        )
        .unwrap();
        assert_eq!(out.len(), 1);
        assert!((out[0].x_min - 0.4).abs() < 1e-6 && (out[0].y_max - 0.7).abs() < 1e-6);
        assert!((out[0].score - 0.72).abs() < 1e-6);
        d.box_coder = BoxCoder::YoloV8;
        // [1, 6, 2]: columns are boxes.
        let cols = [50.0f32, 10.0, 50.0, 10.0, 20.0, 5.0, 40.0, 5.0, 0.8, 0.1, 0.1, 0.9];
        let out = decode_yolo(
            &d,
            OutputTensor {
                shape: &[1, 6, 2],
                data: &cols,
            },
            0.3,
        )
        .unwrap();
        assert_eq!(out.len(), 1);
        assert!((out[0].score - 0.8).abs() < 1e-6);
        assert!(
            decode_yolo(
                &d,
                OutputTensor {
                    shape: &[1, 5, 2],
                    data: &cols[..10]
                },
                0.3
            )
            .is_err()
        );
    }
}
