//! MoveNet post-processing, pure: the graph's `[1, 1, 17, 3]` rows (`y, x` normalised to the
//! crop, score) → COCO-17 keypoints in full-image pixels through the crop's [`RotatedRoi`],
//! the box of the confident keypoints, and a person score.

use aircap_perception::landmark_description::COCO17_LEN;
use aircap_protocol::PixelRect;

use super::roi::RotatedRoi;
use super::types::Keypoint2d;

/// A keypoint counts for the person box at this score (the MoveNet examples' threshold).
pub const MOVENET_CONFIDENT: f64 = 0.3;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MovenetDecodeError {
    #[error("MoveNet output has {got} values, expected {expected} (17 keypoints × y, x, score)")]
    Size { got: usize, expected: usize },
    #[error("MoveNet returned a non-finite value for keypoint {keypoint}")]
    NonFinite { keypoint: usize },
}

/// Decoded MoveNet output.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodedMovenet {
    /// COCO-17 order; `confidence` is the model's score, clamped to 0..1.
    pub keypoints: Vec<Keypoint2d>,
}

/// Decode `rows` (17 × `[y, x, score]`, row-major) produced for `roi`.
pub fn decode_movenet(roi: &RotatedRoi, rows: &[f32]) -> Result<DecodedMovenet, MovenetDecodeError> {
    let expected = COCO17_LEN * 3;
    if rows.len() != expected {
        return Err(MovenetDecodeError::Size {
            got: rows.len(),
            expected,
        });
    }
    let keypoints = rows
        .chunks_exact(3)
        .enumerate()
        .map(|(i, r)| {
            if r.iter().any(|v| !v.is_finite()) {
                return Err(MovenetDecodeError::NonFinite { keypoint: i });
            }
            let [x_px, y_px] = roi.to_image_px(r[1] as f64, r[0] as f64);
            Ok(Keypoint2d {
                x_px,
                y_px,
                confidence: (r[2] as f64).clamp(0.0, 1.0),
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(DecodedMovenet { keypoints })
}

impl DecodedMovenet {
    /// The mean keypoint score: MoveNet's single-pose person score.
    pub fn person_score(&self) -> f64 {
        self.keypoints.iter().map(|k| k.confidence).sum::<f64>() / self.keypoints.len().max(1) as f64
    }

    /// The box of the keypoints scoring ≥ [`MOVENET_CONFIDENT`], clipped to a `width × height`
    /// image (continuous pixel bounds); `fallback` when none do.
    pub fn person_box(&self, width_px: u32, height_px: u32, fallback: &PixelRect) -> PixelRect {
        let confident = self.keypoints.iter().filter(|k| k.confidence >= MOVENET_CONFIDENT);
        let b = confident.fold(None::<PixelRect>, |acc, k| {
            Some(match acc {
                None => PixelRect {
                    x_min_px: k.x_px,
                    y_min_px: k.y_px,
                    x_max_px: k.x_px,
                    y_max_px: k.y_px,
                },
                Some(r) => PixelRect {
                    x_min_px: r.x_min_px.min(k.x_px),
                    y_min_px: r.y_min_px.min(k.y_px),
                    x_max_px: r.x_max_px.max(k.x_px),
                    y_max_px: r.y_max_px.max(k.y_px),
                },
            })
        });
        let b = b.unwrap_or(*fallback);
        let (w, h) = (width_px as f64 - 0.5, height_px as f64 - 0.5);
        PixelRect {
            x_min_px: b.x_min_px.clamp(-0.5, w),
            y_min_px: b.y_min_px.clamp(-0.5, h),
            x_max_px: b.x_max_px.clamp(-0.5, w),
            y_max_px: b.y_max_px.clamp(-0.5, h),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn roi() -> RotatedRoi {
        RotatedRoi {
            centre_x_px: 100.0,
            centre_y_px: 50.0,
            size_px: 40.0,
            rotation_rad: 0.0,
        }
    }

    #[test]
    fn rows_are_y_x_score_normalised_to_the_crop() {
        let mut rows = vec![0.0f32; 51];
        // Keypoint 0 at the crop centre, confident; keypoint 1 at the crop's top-left, y first.
        rows[..3].copy_from_slice(&[0.5, 0.5, 0.9]);
        rows[3..6].copy_from_slice(&[0.0, 0.25, 0.8]);
        rows[6..9].copy_from_slice(&[1.0, 1.0, 1.7]);
        let d = decode_movenet(&roi(), &rows).unwrap();
        assert_eq!(d.keypoints.len(), 17);
        let k0 = d.keypoints[0];
        assert!((k0.x_px - 100.0).abs() < 1e-9 && (k0.y_px - 50.0).abs() < 1e-9 && (k0.confidence - 0.9).abs() < 1e-6);
        let k1 = d.keypoints[1];
        assert!((k1.x_px - 90.0).abs() < 1e-9 && (k1.y_px - 30.0).abs() < 1e-9, "{k1:?}");
        assert_eq!(d.keypoints[2].confidence, 1.0, "scores are clamped");
        // Box of the three confident points; the rest (score 0) are ignored.
        let b = d.person_box(1000, 1000, &roi().bounds());
        assert_eq!(
            (b.x_min_px, b.y_min_px, b.x_max_px, b.y_max_px),
            (90.0, 30.0, 120.0, 70.0)
        );
        assert!((d.person_score() - (0.9 + 0.8 + 1.0) / 17.0).abs() < 1e-6);
    }

    #[test]
    fn a_wrong_size_or_nan_is_a_typed_error() {
        assert!(matches!(
            decode_movenet(&roi(), &[0.0; 50]),
            Err(MovenetDecodeError::Size { got: 50, expected: 51 })
        ));
        let mut rows = vec![0.0f32; 51];
        rows[7] = f32::NAN;
        assert_eq!(
            decode_movenet(&roi(), &rows),
            Err(MovenetDecodeError::NonFinite { keypoint: 2 })
        );
        // No confident keypoint: the fallback box, clipped to the image.
        let d = decode_movenet(&roi(), &[0.0; 51]).unwrap();
        let b = d.person_box(110, 60, &roi().bounds());
        assert_eq!(
            (b.x_min_px, b.y_min_px, b.x_max_px, b.y_max_px),
            (80.0, 30.0, 109.5, 59.5)
        );
    }
}
