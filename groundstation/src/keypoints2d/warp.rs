//! Rotated crop → landmark-model input: bilinear sampling of a [`RotatedRoi`] into a square
//! NHWC float tensor, pixels outside the image black (MediaPipe's `BORDER_ZERO`).

use aircap_perception::RgbImage;

use super::roi::RotatedRoi;

/// Per-channel `(x − mean) / std` with `x` in 0..255.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Normalisation {
    pub mean: [f32; 3],
    pub std: [f32; 3],
}

/// Fill `out` (resized to `side × side × 3`, NHWC, RGB) with the ROI's content.
/// Output pixel `(i, j)` samples the image at `roi.to_image_px((i + ½)/side, (j + ½)/side)`.
pub fn sample_roi(image: &RgbImage<'_>, roi: &RotatedRoi, side: usize, norm: &Normalisation, out: &mut Vec<f32>) {
    out.clear();
    out.resize(side * side * 3, 0.0);
    let (w, h) = (image.width_px as i64, image.height_px as i64);
    let inv_std = norm.std.map(|s| 1.0 / s);
    // A texel outside the image reads as black.
    let texel = |x: i64, y: i64| -> [f32; 3] {
        if x < 0 || y < 0 || x >= w || y >= h {
            return [0.0; 3];
        }
        let i = ((y * w + x) * 3) as usize;
        [image.data[i] as f32, image.data[i + 1] as f32, image.data[i + 2] as f32]
    };
    // The mapping is affine: step along the ROI's axes instead of recomputing sin/cos per pixel.
    let origin = roi.to_image_px(0.5 / side as f64, 0.5 / side as f64);
    let right = roi.to_image_px(1.5 / side as f64, 0.5 / side as f64);
    let down = roi.to_image_px(0.5 / side as f64, 1.5 / side as f64);
    let du = [right[0] - origin[0], right[1] - origin[1]];
    let dv = [down[0] - origin[0], down[1] - origin[1]];
    for j in 0..side {
        for i in 0..side {
            let x = origin[0] + du[0] * i as f64 + dv[0] * j as f64;
            let y = origin[1] + du[1] * i as f64 + dv[1] * j as f64;
            let (x0, y0) = (x.floor(), y.floor());
            let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
            let (xi, yi) = (x0 as i64, y0 as i64);
            let (p00, p01, p10, p11) = (
                texel(xi, yi),
                texel(xi + 1, yi),
                texel(xi, yi + 1),
                texel(xi + 1, yi + 1),
            );
            let o = (j * side + i) * 3;
            for k in 0..3 {
                let top = p00[k] + (p01[k] - p00[k]) * fx;
                let bottom = p10[k] + (p11[k] - p10[k]) * fx;
                out[o + k] = (top + (bottom - top) * fy - norm.mean[k]) * inv_std[k];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const UNIT: Normalisation = Normalisation {
        mean: [0.0; 3],
        std: [1.0; 3],
    };

    #[test]
    fn an_axis_aligned_roi_over_the_whole_image_copies_it() {
        let data: Vec<u8> = (0..4 * 4 * 3).map(|i| (i * 5) as u8).collect();
        let img = RgbImage::new(4, 4, &data).unwrap();
        // Pixel centres at integers: the image covers [-0.5, 3.5]².
        let roi = RotatedRoi {
            centre_x_px: 1.5,
            centre_y_px: 1.5,
            size_px: 4.0,
            rotation_rad: 0.0,
        };
        let mut out = Vec::new();
        sample_roi(&img, &roi, 4, &UNIT, &mut out);
        assert_eq!(out, data.iter().map(|&v| v as f32).collect::<Vec<_>>());
    }

    #[test]
    fn rotation_by_90_degrees_turns_the_picture_and_outside_is_black() {
        // A 2×2 image: top-left pixel bright.
        let mut data = vec![0u8; 2 * 2 * 3];
        data[..3].copy_from_slice(&[255, 255, 255]);
        let img = RgbImage::new(2, 2, &data).unwrap();
        let roi = RotatedRoi {
            centre_x_px: 0.5,
            centre_y_px: 0.5,
            size_px: 2.0,
            rotation_rad: std::f64::consts::FRAC_PI_2,
        };
        let mut out = Vec::new();
        sample_roi(&img, &roi, 2, &UNIT, &mut out);
        // Crop "up" points to image +x; the image's top-left lands in the crop's bottom-left.
        let at = |i: usize, j: usize| out[(j * 2 + i) * 3];
        assert!((at(0, 1) - 255.0).abs() < 1e-3, "{out:?}");
        assert!(at(0, 0).abs() < 1e-3 && at(1, 0).abs() < 1e-3 && at(1, 1).abs() < 1e-3);
        // Entirely outside: all black, normalised.
        let far = RotatedRoi {
            centre_x_px: 100.0,
            ..roi
        };
        let norm = Normalisation {
            mean: [0.0; 3],
            std: [255.0; 3],
        };
        sample_roi(&img, &far, 2, &norm, &mut out);
        assert!(out.iter().all(|v| *v == 0.0));
    }
}
