//! Pixel variance of a detected box's corners.

use serde::{Deserialize, Serialize};

use super::preprocess::CropRect;

/// Corner variances as fractions of the crop size²: the original's model (x with the crop
/// width, y with the crop height). The original loaded the y-max constant from the x-max key;
/// here each corner has its own field.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CornerVarianceModel {
    pub x_min_frac2: f64,
    pub y_min_frac2: f64,
    pub x_max_frac2: f64,
    pub y_max_frac2: f64,
    /// Floor, px², so that a tiny crop does not claim sub-pixel certainty.
    pub min_var_px2: f64,
}

impl Default for CornerVarianceModel {
    fn default() -> Self {
        CornerVarianceModel {
            x_min_frac2: 0.0039,
            y_min_frac2: 0.0014,
            x_max_frac2: 0.0035,
            y_max_frac2: 0.0045,
            min_var_px2: 1.0,
        }
    }
}

impl CornerVarianceModel {
    /// Variances of x_min, y_min, x_max, y_max in px² for a box found in `crop`.
    pub fn corner_var_px2(&self, crop: &CropRect) -> [f64; 4] {
        let w2 = (crop.width_px as f64).powi(2);
        let h2 = (crop.height_px as f64).powi(2);
        [
            (self.x_min_frac2 * w2).max(self.min_var_px2),
            (self.y_min_frac2 * h2).max(self.min_var_px2),
            (self.x_max_frac2 * w2).max(self.min_var_px2),
            (self.y_max_frac2 * h2).max(self.min_var_px2),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variances_scale_with_the_crop_and_each_corner_uses_its_own_constant() {
        let m = CornerVarianceModel::default();
        let v = m.corner_var_px2(&CropRect {
            x0_px: 0,
            y0_px: 0,
            width_px: 400,
            height_px: 300,
        });
        assert!((v[0] - 0.0039 * 160_000.0).abs() < 1e-9);
        assert!((v[3] - 0.0045 * 90_000.0).abs() < 1e-9);
        // Not the original's defect (y-max from the x-max constant).
        assert!((v[3] - 0.0035 * 90_000.0).abs() > 1.0);
        let small = m.corner_var_px2(&CropRect {
            x0_px: 0,
            y0_px: 0,
            width_px: 4,
            height_px: 3,
        });
        assert!(small.iter().all(|&x| x >= 1.0));
    }
}
