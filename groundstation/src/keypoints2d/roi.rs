//! The landmark model's region of interest: a rotated square in full-image pixels, built the way
//! MediaPipe's pose graph builds it (`AlignmentPointsRectsCalculator` +
//! `RectTransformationCalculator`), but computed in pixels so the rotation stays rigid on
//! non-square images.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use aircap_protocol::PixelRect;

/// MediaPipe's pose ROI enlargement (`scale_x = scale_y = 1.25`).
pub const POSE_ROI_SCALE: f64 = 1.25;

/// A rotated square: ROI-normalised `(u, v)` in 0..1 maps to the image by
/// [`RotatedRoi::to_image_px`]; `rotation_rad` turns the crop's "up" clockwise on the image
/// (y down), so a person lying with the head to the right has +90°.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotatedRoi {
    pub centre_x_px: f64,
    pub centre_y_px: f64,
    pub size_px: f64,
    pub rotation_rad: f64,
}

fn wrap_pi(a: f64) -> f64 {
    a - TAU * ((a + PI) / TAU).floor()
}

impl RotatedRoi {
    /// From two alignment points: `centre` (hip centre) and `scale_point` (on the circle around
    /// the body). The square has side `2·|scale_point − centre|·scale`, and is turned so that
    /// `scale_point` is straight "up" in the crop (MediaPipe's target angle of 90°).
    pub fn from_alignment(centre: [f64; 2], scale_point: [f64; 2], scale: f64) -> Option<Self> {
        let (dx, dy) = (scale_point[0] - centre[0], scale_point[1] - centre[1]);
        let radius = dx.hypot(dy);
        if !(radius.is_finite() && radius > 0.0 && centre.iter().all(|c| c.is_finite())) {
            return None;
        }
        let rotation_rad = wrap_pi(FRAC_PI_2 - (-dy).atan2(dx));
        Some(RotatedRoi {
            centre_x_px: centre[0],
            centre_y_px: centre[1],
            size_px: 2.0 * radius * scale,
            rotation_rad,
        })
    }

    /// An upright square around a person box: side = the box's longer side × `scale`.
    pub fn from_box(rect: &PixelRect, scale: f64) -> Option<Self> {
        let size_px = rect.width_px().max(rect.height_px()) * scale;
        let finite = [rect.x_min_px, rect.y_min_px, rect.x_max_px, rect.y_max_px]
            .iter()
            .all(|v| v.is_finite());
        if !(finite && size_px > 0.0 && size_px.is_finite()) {
            return None;
        }
        Some(RotatedRoi {
            centre_x_px: 0.5 * (rect.x_min_px + rect.x_max_px),
            centre_y_px: 0.5 * (rect.y_min_px + rect.y_max_px),
            size_px,
            rotation_rad: 0.0,
        })
    }

    /// ROI-normalised coordinates (0..1, (0, 0) = the crop's top-left corner) → image pixels.
    pub fn to_image_px(&self, u: f64, v: f64) -> [f64; 2] {
        let (x, y) = ((u - 0.5) * self.size_px, (v - 0.5) * self.size_px);
        let (s, c) = self.rotation_rad.sin_cos();
        [self.centre_x_px + c * x - s * y, self.centre_y_px + s * x + c * y]
    }

    /// The axis-aligned box around the rotated square.
    pub fn bounds(&self) -> PixelRect {
        let corners = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)].map(|(u, v)| self.to_image_px(u, v));
        let fold = |f: fn(f64, f64) -> f64, k: usize, init: f64| corners.iter().map(|p| p[k]).fold(init, f);
        PixelRect {
            x_min_px: fold(f64::min, 0, f64::INFINITY),
            y_min_px: fold(f64::min, 1, f64::INFINITY),
            x_max_px: fold(f64::max, 0, f64::NEG_INFINITY),
            y_max_px: fold(f64::max, 1, f64::NEG_INFINITY),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upright_person_gives_no_rotation_and_the_mediapipe_size() {
        let roi = RotatedRoi::from_alignment([100.0, 200.0], [100.0, 120.0], POSE_ROI_SCALE).unwrap();
        assert!(roi.rotation_rad.abs() < 1e-12);
        assert!((roi.size_px - 200.0).abs() < 1e-9);
        // The crop's top centre is straight above the hips.
        let top = roi.to_image_px(0.5, 0.0);
        assert!((top[0] - 100.0).abs() < 1e-9 && (top[1] - 100.0).abs() < 1e-9);
    }

    #[test]
    fn head_to_the_right_turns_the_crop_clockwise() {
        let roi = RotatedRoi::from_alignment([0.0, 0.0], [50.0, 0.0], 1.0).unwrap();
        assert!((roi.rotation_rad - FRAC_PI_2).abs() < 1e-12);
        // The crop's "up" lands on the scale point side.
        let top = roi.to_image_px(0.5, 0.0);
        assert!((top[0] - 50.0).abs() < 1e-9 && top[1].abs() < 1e-9, "{top:?}");
        // Upside down: head below the hips.
        let roi = RotatedRoi::from_alignment([0.0, 0.0], [0.0, 10.0], 1.0).unwrap();
        assert!((roi.rotation_rad.abs() - PI).abs() < 1e-12);
        assert!(RotatedRoi::from_alignment([0.0, 0.0], [0.0, 0.0], 1.0).is_none());
    }

    #[test]
    fn box_roi_is_an_upright_square_and_bounds_cover_the_rotation() {
        let r = PixelRect {
            x_min_px: 10.0,
            y_min_px: 0.0,
            x_max_px: 50.0,
            y_max_px: 100.0,
        };
        let roi = RotatedRoi::from_box(&r, 1.0).unwrap();
        let b = roi.bounds();
        assert!(
            (b.x_min_px + 20.0).abs() < 1e-9
                && (b.x_max_px - 80.0).abs() < 1e-9
                && (b.height_px() - 100.0).abs() < 1e-9
        );
        let turned = RotatedRoi {
            rotation_rad: PI / 4.0,
            ..roi
        };
        assert!((turned.bounds().width_px() - 100.0 * 2f64.sqrt()).abs() < 1e-9);
        let nan = PixelRect {
            x_min_px: f64::NAN,
            ..r
        };
        assert!(RotatedRoi::from_box(&nan, 1.0).is_none());
    }
}
