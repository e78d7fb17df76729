//! Overlay drawing (the paper's Fig. 3): the fitted skeleton projected through a camera's
//! refined pose, and the 2D keypoints the fit used, drawn into that camera's frame. Pure:
//! pixels in, pixels out.

use aircap_protocol::camera::Intrinsics;
use aircap_protocol::frames::CameraPose;
use nalgebra::{Vector2, Vector3};

use crate::fit::observation::Detection;

pub type Rgb = [u8; 3];

/// The fitted skeleton's colour; keypoints get one colour per detector family.
pub const SKELETON_RGB: Rgb = [255, 40, 40];
pub const KEYPOINT_RGB: [Rgb; 2] = [[40, 220, 255], [255, 220, 40]];

/// An RGB8 image being drawn on.
pub struct Canvas<'a> {
    pub width_px: u32,
    pub height_px: u32,
    pub rgb: &'a mut [u8],
}

impl Canvas<'_> {
    fn put(&mut self, x: i64, y: i64, c: Rgb) {
        if x < 0 || y < 0 || x >= self.width_px as i64 || y >= self.height_px as i64 {
            return;
        }
        let i = 3 * (y as usize * self.width_px as usize + x as usize);
        if let Some(px) = self.rgb.get_mut(i..i + 3) {
            px.copy_from_slice(&c);
        }
    }

    /// A disc of `radius_px` around `p`.
    pub fn dot(&mut self, p: Vector2<f64>, radius_px: f64, c: Rgb) {
        if !(p.x.is_finite() && p.y.is_finite()) {
            return;
        }
        let r = radius_px.ceil() as i64;
        let (cx, cy) = (p.x.round() as i64, p.y.round() as i64);
        for dy in -r..=r {
            for dx in -r..=r {
                if ((dx * dx + dy * dy) as f64) <= radius_px * radius_px {
                    self.put(cx + dx, cy + dy, c);
                }
            }
        }
    }

    /// A line `width_px` wide from `a` to `b` (clipped to a sane length: a point projected from
    /// behind or beside the camera is not drawn across the image).
    pub fn line(&mut self, a: Vector2<f64>, b: Vector2<f64>, width_px: f64, c: Rgb) {
        let d = b - a;
        let len = d.norm();
        let diagonal = ((self.width_px as f64).powi(2) + (self.height_px as f64).powi(2)).sqrt();
        if !len.is_finite() || len > 2.0 * diagonal {
            return;
        }
        let steps = (len.ceil() as usize).max(1);
        for k in 0..=steps {
            self.dot(a + d * (k as f64 / steps as f64), width_px / 2.0, c);
        }
    }
}

/// The bones (parent → child joint) of the fitted skeleton as pixel segments in one camera;
/// bones with an end behind the camera are left out.
pub fn skeleton_segments(
    parents: &[Option<usize>],
    joints_enu_m: &[Vector3<f64>],
    intrinsics: &Intrinsics,
    pose: &CameraPose,
) -> Vec<(Vector2<f64>, Vector2<f64>)> {
    let px: Vec<Option<Vector2<f64>>> = joints_enu_m.iter().map(|j| intrinsics.project_world(pose, j)).collect();
    parents
        .iter()
        .enumerate()
        .filter_map(|(child, parent)| {
            let p = (*parent)?;
            Some((px.get(p).copied().flatten()?, px.get(child).copied().flatten()?))
        })
        .collect()
}

/// Draws one view: the detections' keypoints (≥ `min_confidence`), then the skeleton on top.
pub fn draw_view(
    canvas: &mut Canvas<'_>,
    segments: &[(Vector2<f64>, Vector2<f64>)],
    detections: &[Detection],
    min_confidence: f64,
) {
    for (k, d) in detections.iter().enumerate() {
        let c = KEYPOINT_RGB[k % KEYPOINT_RGB.len()];
        for kp in d.keypoints.iter().flatten() {
            if kp.confidence >= min_confidence {
                canvas.dot(kp.pixel_px, 2.5, c);
            }
        }
    }
    for (a, b) in segments {
        canvas.line(*a, *b, 2.0, SKELETON_RGB);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aircap_protocol::frames::Rot;
    use nalgebra::{Matrix3, Rotation3};

    fn camera() -> (Intrinsics, CameraPose) {
        let i = Intrinsics {
            width_px: 64,
            height_px: 48,
            fx_px: 50.0,
            fy_px: 50.0,
            cx_px: 32.0,
            cy_px: 24.0,
            distortion: [0.0; 5],
        };
        // Optical axis (z) along ENU north, x east, y down.
        // Columns: optical x, y, z in ENU.
        let m = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0);
        let pose = CameraPose {
            position_enu_m: Vector3::zeros(),
            enu_from_optical: Rot::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m)),
        };
        (i, pose)
    }

    #[test]
    fn a_bone_in_front_is_drawn_where_it_projects_and_one_behind_is_not() {
        let (i, pose) = camera();
        let joints = [
            Vector3::new(0.0, 5.0, 0.0),  // centre of the image
            Vector3::new(0.5, 5.0, 0.0),  // 5 px right of it
            Vector3::new(0.0, -5.0, 0.0), // behind the camera
        ];
        let parents = [None, Some(0), Some(0)];
        let seg = skeleton_segments(&parents, &joints, &i, &pose);
        assert_eq!(seg.len(), 1, "{seg:?}");
        assert!((seg[0].0 - Vector2::new(32.0, 24.0)).norm() < 1e-9);
        assert!((seg[0].1 - Vector2::new(37.0, 24.0)).norm() < 1e-9);
        let mut rgb = vec![0u8; 64 * 48 * 3];
        let mut c = Canvas {
            width_px: 64,
            height_px: 48,
            rgb: &mut rgb,
        };
        draw_view(&mut c, &seg, &[], 0.5);
        let at = |x: usize, y: usize| &rgb[3 * (y * 64 + x)..3 * (y * 64 + x) + 3];
        assert_eq!(at(34, 24), &SKELETON_RGB);
        assert_eq!(at(34, 10), &[0, 0, 0]);
    }

    #[test]
    fn points_off_the_image_and_non_finite_ones_are_ignored() {
        let mut rgb = vec![0u8; 8 * 8 * 3];
        let mut c = Canvas {
            width_px: 8,
            height_px: 8,
            rgb: &mut rgb,
        };
        c.dot(Vector2::new(f64::NAN, 1.0), 2.0, [1, 2, 3]);
        c.dot(Vector2::new(-50.0, 500.0), 2.0, [1, 2, 3]);
        c.line(Vector2::new(0.0, 0.0), Vector2::new(1e9, 0.0), 1.0, [1, 2, 3]);
        assert!(rgb.iter().all(|&v| v == 0));
    }
}
