//! Stage 2 post-processing, pure: landmark rows (input pixels of the rotated crop) → keypoints
//! in full-image pixels (MediaPipe `TensorsToLandmarks` + `LandmarkProjection`), the box of the
//! present keypoints, and the auxiliary points MediaPipe tracks the next ROI with.

use aircap_protocol::PixelRect;

use super::roi::{POSE_ROI_SCALE, RotatedRoi};
use super::types::{Keypoint2d, MEDIAPIPE33_LEN};
use aircap_perception::landmark_description::{AUX_LANDMARKS, LandmarkDescription};

/// A keypoint counts as present for the person box at this presence probability.
pub const PRESENT_THRESHOLD: f64 = 0.5;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LandmarkDecodeError {
    #[error("landmarks output has {got} values, expected at least {expected} ({landmarks} × {values})")]
    Size {
        got: usize,
        expected: usize,
        landmarks: usize,
        values: usize,
    },
    #[error("landmark model returned a non-finite value at row {row}")]
    NonFinite { row: usize },
}

/// Decoded stage 2 output.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodedLandmarks {
    pub keypoints: Vec<Keypoint2d>,
    /// Per keypoint sigmoid(presence logit).
    pub presence: Vec<f64>,
    /// Hip centre and body-circle point, full-image pixels.
    pub aux_px: [[f64; 2]; AUX_LANDMARKS],
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// Decode `rows` (`num_landmarks × values_per_landmark`, row-major) produced for `roi`.
pub fn decode_landmarks(
    desc: &LandmarkDescription,
    roi: &RotatedRoi,
    rows: &[f32],
) -> Result<DecodedLandmarks, LandmarkDecodeError> {
    let (n, v) = (desc.num_landmarks, desc.values_per_landmark);
    if rows.len() < n * v {
        return Err(LandmarkDecodeError::Size {
            got: rows.len(),
            expected: n * v,
            landmarks: n,
            values: v,
        });
    }
    let side = desc.input_side() as f64;
    let point = |i: usize| -> Result<[f64; 2], LandmarkDecodeError> {
        let r = &rows[i * v..(i + 1) * v];
        if r[..5].iter().any(|x| !x.is_finite()) {
            return Err(LandmarkDecodeError::NonFinite { row: i });
        }
        Ok(roi.to_image_px(r[0] as f64 / side, r[1] as f64 / side))
    };
    let mut keypoints = Vec::with_capacity(MEDIAPIPE33_LEN);
    let mut presence = Vec::with_capacity(MEDIAPIPE33_LEN);
    for i in 0..MEDIAPIPE33_LEN {
        let [x_px, y_px] = point(i)?;
        let r = &rows[i * v..(i + 1) * v];
        let (vis, pres) = (sigmoid(r[3] as f64), sigmoid(r[4] as f64));
        keypoints.push(Keypoint2d {
            x_px,
            y_px,
            confidence: vis * pres,
        });
        presence.push(pres);
    }
    let aux_px = [point(MEDIAPIPE33_LEN)?, point(MEDIAPIPE33_LEN + 1)?];
    Ok(DecodedLandmarks {
        keypoints,
        presence,
        aux_px,
    })
}

impl DecodedLandmarks {
    /// The box of the keypoints present with probability ≥ [`PRESENT_THRESHOLD`], clipped to a
    /// `width × height` image (continuous pixel bounds); `fallback` when none are.
    pub fn person_box(&self, width_px: u32, height_px: u32, fallback: &PixelRect) -> PixelRect {
        let (mut x0, mut y0, mut x1, mut y1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for (k, p) in self.keypoints.iter().zip(&self.presence) {
            if *p >= PRESENT_THRESHOLD {
                x0 = x0.min(k.x_px);
                y0 = y0.min(k.y_px);
                x1 = x1.max(k.x_px);
                y1 = y1.max(k.y_px);
            }
        }
        let b = if x0 <= x1 {
            PixelRect {
                x_min_px: x0,
                y_min_px: y0,
                x_max_px: x1,
                y_max_px: y1,
            }
        } else {
            *fallback
        };
        let (w, h) = (width_px as f64 - 0.5, height_px as f64 - 0.5);
        PixelRect {
            x_min_px: b.x_min_px.clamp(-0.5, w),
            y_min_px: b.y_min_px.clamp(-0.5, h),
            x_max_px: b.x_max_px.clamp(-0.5, w),
            y_max_px: b.y_max_px.clamp(-0.5, h),
        }
    }

    /// The ROI MediaPipe would track the person with in the next frame (or re-run on now).
    pub fn tracking_roi(&self) -> Option<RotatedRoi> {
        RotatedRoi::from_alignment(self.aux_px[0], self.aux_px[1], POSE_ROI_SCALE)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::keypoints2d::types::mediapipe33_names;
    use std::path::Path;

    fn desc() -> LandmarkDescription {
        let names: Vec<String> = mediapipe33_names().iter().map(|n| format!("{n:?}")).collect();
        let toml = format!(
            r#"
name = "blazepose_landmark_full"
file = "blazepose_landmark_full.onnx"
kind = "blazepose_landmarks"
input_name = "input_1"
input_width = 256
input_height = 256
layout = "nhwc"
channel_order = "rgb"
normalize_mean = [0.0, 0.0, 0.0]
normalize_std = [255.0, 255.0, 255.0]
landmarks_output = "Identity"
num_landmarks = 39
num_body_landmarks = 33
values_per_landmark = 5
landmark_values = ["x_px", "y_px", "z", "visibility_logit", "presence_logit"]
presence_output = "Identity_1"
keypoint_names = [{}]
"#,
            names.join(", ")
        );
        let d = LandmarkDescription::from_toml_str(&toml, Path::new("x.toml")).unwrap();
        d.require_keypoint_names(mediapipe33_names()).unwrap();
        d
    }

    #[test]
    fn landmarks_project_through_the_rotated_roi() {
        let d = desc();
        let mut rows = vec![0.0f32; 39 * 5];
        for i in 0..39 {
            rows[i * 5 + 4] = -10.0;
        }
        // Keypoint 0 at the crop centre, fully visible; keypoint 1 at the crop's top-left, absent.
        rows[..5].copy_from_slice(&[128.0, 128.0, 0.0, 10.0, 10.0]);
        rows[5..10].copy_from_slice(&[0.0, 0.0, 0.0, 10.0, -10.0]);
        // Aux: hip centre at the centre, circle point 64 px above it in the crop.
        rows[33 * 5..33 * 5 + 2].copy_from_slice(&[128.0, 128.0]);
        rows[34 * 5..34 * 5 + 2].copy_from_slice(&[128.0, 64.0]);
        let roi = RotatedRoi {
            centre_x_px: 300.0,
            centre_y_px: 200.0,
            size_px: 512.0,
            rotation_rad: std::f64::consts::FRAC_PI_2,
        };
        let out = decode_landmarks(&d, &roi, &rows).unwrap();
        assert_eq!(out.keypoints.len(), 33);
        let k0 = out.keypoints[0];
        assert!((k0.x_px - 300.0).abs() < 1e-9 && (k0.y_px - 200.0).abs() < 1e-9 && k0.confidence > 0.99);
        // Crop top-left → image top-right of the ROI when turned by +90°.
        let k1 = out.keypoints[1];
        assert!(
            (k1.x_px - 556.0).abs() < 1e-9 && (k1.y_px + 56.0).abs() < 1e-9,
            "{k1:?}"
        );
        assert!(k1.confidence < 1e-4);
        // Tracking ROI: circle point 128 image px to the right → rotation +90°, size 2·128·1.25.
        let t = out.tracking_roi().unwrap();
        assert!((t.rotation_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-9 && (t.size_px - 320.0).abs() < 1e-9);
        // Only present keypoints (here keypoint 0 alone) enter the box.
        let b = out.person_box(1000, 1000, &roi.bounds());
        assert!(
            (b.x_min_px - 300.0).abs() < 1e-9 && (b.x_max_px - 300.0).abs() < 1e-9 && (b.y_max_px - 200.0).abs() < 1e-9,
            "{b:?}"
        );
        // None present: the fallback, clipped to the image.
        let none = DecodedLandmarks {
            presence: vec![0.0; 33],
            ..out.clone()
        };
        let b = none.person_box(400, 300, &roi.bounds());
        assert_eq!(
            (b.x_min_px, b.y_min_px, b.x_max_px, b.y_max_px),
            (44.0, -0.5, 399.5, 299.5)
        );
    }

    #[test]
    fn short_or_non_finite_output_is_an_error() {
        let d = desc();
        let roi = RotatedRoi {
            centre_x_px: 0.0,
            centre_y_px: 0.0,
            size_px: 10.0,
            rotation_rad: 0.0,
        };
        assert!(matches!(
            decode_landmarks(&d, &roi, &[0.0; 100]),
            Err(LandmarkDecodeError::Size { .. })
        ));
        let mut rows = vec![0.0f32; 195];
        rows[7 * 5] = f32::NAN;
        assert_eq!(
            decode_landmarks(&d, &roi, &rows),
            Err(LandmarkDecodeError::NonFinite { row: 7 })
        );
    }
}
