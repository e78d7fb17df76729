//! Which part of the image the detector looks at: the tracker's predicted ROI made 4:3 and
//! clamped to the image, or the full frame when the feedback is missing or stale.

use aircap_protocol::{PixelRect, Timestamp};
use serde::{Deserialize, Serialize};

use super::preprocess::CropRect;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RoiPolicy {
    /// Feedback older than this is ignored (the original: 1 s).
    pub max_feedback_age_s: f64,
    /// Width / height of the crop (the original: 4:3).
    pub aspect: f64,
    /// Smallest crop height, px (a tiny crop upsampled to the network input helps no one).
    pub min_height_px: f64,
    /// After this many ROI crops in a row without a person, look at the full frame once: a
    /// track that drifted must not keep the detector looking at the wrong place.
    pub full_frame_after_misses: u32,
}

impl Default for RoiPolicy {
    fn default() -> Self {
        RoiPolicy {
            max_feedback_age_s: 1.0,
            aspect: 4.0 / 3.0,
            min_height_px: 96.0,
            full_frame_after_misses: 3,
        }
    }
}

/// The tracker's latest predicted ROI for this camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoiFeedback {
    pub stamp: Timestamp,
    pub rect: PixelRect,
}

impl RoiPolicy {
    /// The crop for an image taken at `image_stamp`, after `misses` ROI crops in a row that
    /// found nobody.
    pub fn crop(
        &self,
        width_px: u32,
        height_px: u32,
        image_stamp: Timestamp,
        feedback: Option<&RoiFeedback>,
        misses: u32,
    ) -> CropRect {
        let full = CropRect::full(width_px, height_px);
        let Some(fb) = feedback else { return full };
        if self.full_frame_after_misses > 0 && misses >= self.full_frame_after_misses {
            return full;
        }
        let age = image_stamp.seconds_since(fb.stamp).abs();
        let r = fb.rect;
        if age.is_nan()
            || age > self.max_feedback_age_s
            || ![r.x_min_px, r.y_min_px, r.x_max_px, r.y_max_px]
                .iter()
                .all(|v| v.is_finite())
        {
            return full;
        }
        let (iw, ih) = (width_px as f64, height_px as f64);
        let cx = 0.5 * (r.x_min_px + r.x_max_px);
        let cy = 0.5 * (r.y_min_px + r.y_max_px);
        let mut h = r.height_px().max(self.min_height_px).max(r.width_px() / self.aspect);
        let mut w = h * self.aspect;
        if w >= iw || h >= ih {
            // Keep the aspect while fitting inside the image; at the limit this is the image.
            let s = (iw / w).min(ih / h).min(1.0);
            w *= s;
            h *= s;
        }
        // Slide inside the image (continuous extent −½ .. size − ½).
        // (`max`: after the scaling above, w may exceed iw by a rounding error.)
        let x0 = (cx - 0.5 * w).clamp(-0.5, (iw - 0.5 - w).max(-0.5));
        let y0 = (cy - 0.5 * h).clamp(-0.5, (ih - 0.5 - h).max(-0.5));
        let px0 = (x0 + 0.5).round().max(0.0) as u32;
        let py0 = (y0 + 0.5).round().max(0.0) as u32;
        CropRect {
            x0_px: px0,
            y0_px: py0,
            width_px: w.round().max(1.0) as u32,
            height_px: h.round().max(1.0) as u32,
        }
        .clamped(width_px, height_px)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fb(t_s: f64, x0: f64, y0: f64, x1: f64, y1: f64) -> RoiFeedback {
        RoiFeedback {
            stamp: Timestamp::from_secs_f64(t_s),
            rect: PixelRect {
                x_min_px: x0,
                y_min_px: y0,
                x_max_px: x1,
                y_max_px: y1,
            },
        }
    }

    #[test]
    fn fresh_feedback_gives_a_4_to_3_crop_around_it() {
        let p = RoiPolicy::default();
        let c = p.crop(
            1280,
            720,
            Timestamp::from_secs_f64(10.5),
            Some(&fb(10.0, 600.0, 200.0, 650.0, 440.0)),
            0,
        );
        assert_eq!(c.height_px, 240);
        assert_eq!(c.width_px, 320);
        let r = c.as_pixel_rect();
        // Whole pixels: within one pixel of the continuous box.
        assert!(
            r.x_min_px <= 601.0 && r.x_max_px >= 649.0 && r.y_min_px <= 201.0 && r.y_max_px >= 439.0,
            "{r:?}"
        );
    }

    #[test]
    fn stale_or_missing_feedback_gives_the_full_frame() {
        let p = RoiPolicy::default();
        let full = CropRect::full(640, 480);
        assert_eq!(
            p.crop(
                640,
                480,
                Timestamp::from_secs_f64(12.0),
                Some(&fb(10.0, 10.0, 10.0, 50.0, 90.0)),
                0
            ),
            full
        );
        assert_eq!(p.crop(640, 480, Timestamp::ZERO, None, 0), full);
    }

    #[test]
    fn repeated_misses_in_the_roi_fall_back_to_the_full_frame() {
        let p = RoiPolicy::default();
        let fresh = fb(10.0, 600.0, 200.0, 650.0, 440.0);
        let t = Timestamp::from_secs_f64(10.1);
        let misses = p.full_frame_after_misses;
        assert_ne!(
            p.crop(1280, 720, t, Some(&fresh), misses - 1),
            CropRect::full(1280, 720)
        );
        assert_eq!(p.crop(1280, 720, t, Some(&fresh), misses), CropRect::full(1280, 720));
        let never = RoiPolicy {
            full_frame_after_misses: 0,
            ..p
        };
        assert_ne!(never.crop(1280, 720, t, Some(&fresh), 100), CropRect::full(1280, 720));
    }

    #[test]
    fn crops_at_the_border_slide_inside_and_huge_ones_fit_the_image() {
        let p = RoiPolicy::default();
        let c = p.crop(640, 480, Timestamp::ZERO, Some(&fb(0.0, -40.0, 400.0, 20.0, 520.0)), 0);
        assert!(
            c.x0_px == 0 && c.y0_px + c.height_px <= 480 && c.width_px * 3 == c.height_px * 4,
            "{c:?}"
        );
        let c = p.crop(
            640,
            480,
            Timestamp::ZERO,
            Some(&fb(0.0, -500.0, -500.0, 2000.0, 2000.0)),
            0,
        );
        assert_eq!(c, CropRect::full(640, 480));
    }

    #[test]
    fn roi_larger_than_the_image_never_panics_on_rounding() {
        // Found by the hil test: scaling a too-large 4:3 ROI down to 320×240 left w a few ulps
        // above the image width, and the slide's clamp bounds crossed.
        let p = RoiPolicy::default();
        for k in 0..2000 {
            let x1 = 320.0 + k as f64 * 0.37;
            let y1 = 240.0 + k as f64 * 0.29;
            let c = p.crop(
                320,
                240,
                Timestamp::ZERO,
                Some(&fb(0.0, -3.1 * k as f64 / 7.0, -1.0, x1, y1)),
                0,
            );
            assert!(c.x0_px + c.width_px <= 320 && c.y0_px + c.height_px <= 240, "{c:?}");
        }
    }
}
