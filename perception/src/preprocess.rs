//! Image → network input: crop, bilinear resize (stretch or letterbox), normalise, lay out.
//! Also the inverse mapping from normalised network coordinates back to full-image pixels.
//!
//! Pixel convention (protocol's): the centre of the top-left pixel is (0, 0), so a crop of
//! pixels `x0 .. x0 + w` covers the continuous interval `[x0 − ½, x0 + w − ½]`.

use aircap_protocol::PixelRect;

use super::model_description::{ChannelOrder, Layout, ModelDescription};

/// A packed 8-bit RGB image, row-major, no padding.
#[derive(Debug, Clone, Copy)]
pub struct RgbImage<'a> {
    pub width_px: u32,
    pub height_px: u32,
    pub data: &'a [u8],
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ImageError {
    #[error("RGB image {width_px}×{height_px} needs {expected} bytes, got {got}")]
    WrongSize {
        width_px: u32,
        height_px: u32,
        expected: usize,
        got: usize,
    },
    #[error("empty image")]
    Empty,
}

impl<'a> RgbImage<'a> {
    pub fn new(width_px: u32, height_px: u32, data: &'a [u8]) -> Result<Self, ImageError> {
        if width_px == 0 || height_px == 0 {
            return Err(ImageError::Empty);
        }
        let expected = width_px as usize * height_px as usize * 3;
        if data.len() != expected {
            return Err(ImageError::WrongSize {
                width_px,
                height_px,
                expected,
                got: data.len(),
            });
        }
        Ok(RgbImage {
            width_px,
            height_px,
            data,
        })
    }

    fn pixel(&self, x: usize, y: usize) -> [u8; 3] {
        let i = (y * self.width_px as usize + x) * 3;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }
}

/// A crop in whole pixels, inside the image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CropRect {
    pub x0_px: u32,
    pub y0_px: u32,
    pub width_px: u32,
    pub height_px: u32,
}

impl CropRect {
    pub fn full(width_px: u32, height_px: u32) -> Self {
        CropRect {
            x0_px: 0,
            y0_px: 0,
            width_px,
            height_px,
        }
    }

    /// The crop as a continuous pixel rectangle.
    pub fn as_pixel_rect(&self) -> PixelRect {
        PixelRect {
            x_min_px: self.x0_px as f64 - 0.5,
            y_min_px: self.y0_px as f64 - 0.5,
            x_max_px: (self.x0_px + self.width_px) as f64 - 0.5,
            y_max_px: (self.y0_px + self.height_px) as f64 - 0.5,
        }
    }

    /// Clamped into a `width × height` image; at least one pixel.
    pub fn clamped(&self, width_px: u32, height_px: u32) -> Self {
        let x0 = self.x0_px.min(width_px.saturating_sub(1));
        let y0 = self.y0_px.min(height_px.saturating_sub(1));
        CropRect {
            x0_px: x0,
            y0_px: y0,
            width_px: self.width_px.clamp(1, width_px - x0),
            height_px: self.height_px.clamp(1, height_px - y0),
        }
    }
}

/// Where the crop landed in the network input, to map outputs back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InputMapping {
    pub crop: CropRect,
    /// The crop's content inside the input, in normalised input coordinates (0..1).
    pub content_x0: f64,
    pub content_y0: f64,
    pub content_w: f64,
    pub content_h: f64,
}

impl InputMapping {
    /// Normalised input coordinates → full-image pixels.
    pub fn to_image_px(&self, xn: f64, yn: f64) -> (f64, f64) {
        let u = (xn - self.content_x0) / self.content_w;
        let v = (yn - self.content_y0) / self.content_h;
        (
            self.crop.x0_px as f64 - 0.5 + u * self.crop.width_px as f64,
            self.crop.y0_px as f64 - 0.5 + v * self.crop.height_px as f64,
        )
    }

    /// A normalised box (x_min, y_min, x_max, y_max) → full-image pixels, clipped to the crop.
    pub fn rect_to_image(&self, xmin: f64, ymin: f64, xmax: f64, ymax: f64) -> PixelRect {
        let c = self.crop.as_pixel_rect();
        let (x0, y0) = self.to_image_px(xmin, ymin);
        let (x1, y1) = self.to_image_px(xmax, ymax);
        let cx = |x: f64| x.clamp(c.x_min_px, c.x_max_px);
        let cy = |y: f64| y.clamp(c.y_min_px, c.y_max_px);
        PixelRect {
            x_min_px: cx(x0.min(x1)),
            y_min_px: cy(y0.min(y1)),
            x_max_px: cx(x0.max(x1)),
            y_max_px: cy(y0.max(y1)),
        }
    }
}

/// Fill `out` with the network input for `crop` of `image` (resized, normalised, laid out as
/// the description says) and return the mapping back to image pixels.
pub fn prepare_input(
    image: &RgbImage<'_>,
    crop: CropRect,
    desc: &ModelDescription,
    out: &mut Vec<f32>,
) -> InputMapping {
    let crop = crop.clamped(image.width_px, image.height_px);
    let (out_w, out_h) = (desc.input_width as usize, desc.input_height as usize);
    let (cw, ch) = (crop.width_px as f64, crop.height_px as f64);
    let (scale_x, scale_y, pad_x, pad_y) = if desc.letterbox {
        let s = (out_w as f64 / cw).min(out_h as f64 / ch);
        (s, s, 0.5 * (out_w as f64 - cw * s), 0.5 * (out_h as f64 - ch * s))
    } else {
        (out_w as f64 / cw, out_h as f64 / ch, 0.0, 0.0)
    };
    let mapping = InputMapping {
        crop,
        content_x0: pad_x / out_w as f64,
        content_y0: pad_y / out_h as f64,
        content_w: cw * scale_x / out_w as f64,
        content_h: ch * scale_y / out_h as f64,
    };

    out.clear();
    out.resize(out_w * out_h * 3, 0.0);
    let order: [usize; 3] = match desc.channel_order {
        ChannelOrder::Rgb => [0, 1, 2],
        ChannelOrder::Bgr => [2, 1, 0],
    };
    let pad_value: [f32; 3] = std::array::from_fn(|k| (0.0 - desc.normalize_mean[k]) / desc.normalize_std[k]);
    let inv_std: [f32; 3] = std::array::from_fn(|k| 1.0 / desc.normalize_std[k]);

    // Source sample positions per output column / row (half-pixel centres), precomputed.
    let axis = |n_out: usize, scale: f64, pad: f64, n_src: u32, origin: u32| -> Vec<Option<(usize, usize, f32)>> {
        (0..n_out)
            .map(|j| {
                let s = (j as f64 + 0.5 - pad) / scale - 0.5;
                if s < -0.5 || s > n_src as f64 - 0.5 {
                    return None;
                }
                let s = s.clamp(0.0, (n_src - 1) as f64);
                let i0 = s.floor() as usize;
                let i1 = (i0 + 1).min(n_src as usize - 1);
                Some((origin as usize + i0, origin as usize + i1, (s - i0 as f64) as f32))
            })
            .collect()
    };
    let cols = axis(out_w, scale_x, pad_x, crop.width_px, crop.x0_px);
    let rows = axis(out_h, scale_y, pad_y, crop.height_px, crop.y0_px);

    for (y, row) in rows.iter().enumerate() {
        for (x, col) in cols.iter().enumerate() {
            let rgb: [f32; 3] = match (row, col) {
                (Some((y0, y1, fy)), Some((x0, x1, fx))) => {
                    let p00 = image.pixel(*x0, *y0);
                    let p01 = image.pixel(*x1, *y0);
                    let p10 = image.pixel(*x0, *y1);
                    let p11 = image.pixel(*x1, *y1);
                    std::array::from_fn(|k| {
                        let top = p00[k] as f32 + (p01[k] as f32 - p00[k] as f32) * fx;
                        let bottom = p10[k] as f32 + (p11[k] as f32 - p10[k] as f32) * fx;
                        top + (bottom - top) * fy
                    })
                }
                _ => [f32::NAN; 3],
            };
            for k in 0..3 {
                let src = rgb[order[k]];
                let v = if src.is_nan() {
                    pad_value[k]
                } else {
                    (src - desc.normalize_mean[k]) * inv_std[k]
                };
                let idx = match desc.layout {
                    Layout::Nhwc => (y * out_w + x) * 3 + k,
                    Layout::Nchw => k * out_w * out_h + y * out_w + x,
                };
                out[idx] = v;
            }
        }
    }
    mapping
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::model_description::{BoxCoder, ModelKind, ScoreActivation};

    pub(crate) fn desc(w: u32, h: u32, layout: Layout, letterbox: bool) -> ModelDescription {
        ModelDescription {
            name: "t".into(),
            file: "t.onnx".into(),
            kind: ModelKind::Yolo,
            input_name: "in".into(),
            input_width: w,
            input_height: h,
            layout,
            channel_order: ChannelOrder::Rgb,
            letterbox,
            normalize_mean: [0.0; 3],
            normalize_std: [1.0; 3],
            boxes_output: "out".into(),
            scores_output: None,
            score_activation: ScoreActivation::None,
            score_clipping_thresh: None,
            num_classes: 1,
            num_boxes: None,
            person_class: 0,
            box_coder: BoxCoder::YoloV5,
            box_scale: [1.0; 4],
            apply_exponential_on_box_size: false,
            box_coord_offset: 0,
            min_score_thresh: 0.3,
            nms_iou_threshold: 0.45,
            nms_algorithm: None,
            anchors: None,
            num_coords: None,
            keypoint_coord_offset: None,
            num_keypoints: None,
            num_values_per_keypoint: None,
        }
    }

    #[test]
    fn identity_resize_copies_pixels_and_layouts_agree() {
        let data: Vec<u8> = (0..4 * 2 * 3).map(|i| i as u8).collect();
        let img = RgbImage::new(4, 2, &data).unwrap();
        let mut nhwc = Vec::new();
        let m = prepare_input(&img, CropRect::full(4, 2), &desc(4, 2, Layout::Nhwc, false), &mut nhwc);
        assert_eq!(nhwc, data.iter().map(|&v| v as f32).collect::<Vec<_>>());
        let mut nchw = Vec::new();
        prepare_input(&img, CropRect::full(4, 2), &desc(4, 2, Layout::Nchw, false), &mut nchw);
        // channel 1 of pixel (x=2, y=1)
        assert_eq!(nchw[8 + 4 + 2], nhwc[(4 + 2) * 3 + 1]);
        assert_eq!(m.to_image_px(0.0, 0.0), (-0.5, -0.5));
        assert_eq!(m.to_image_px(1.0, 1.0), (3.5, 1.5));
    }

    #[test]
    fn letterbox_pads_and_maps_back() {
        let data = vec![200u8; 8 * 4 * 3];
        let img = RgbImage::new(8, 4, &data).unwrap();
        let mut out = Vec::new();
        let m = prepare_input(&img, CropRect::full(8, 4), &desc(4, 4, Layout::Nhwc, true), &mut out);
        // Content occupies rows 1..3 of 4; rows 0 and 3 are padding (0 after normalisation).
        assert_eq!(out[0], 0.0);
        assert_eq!(out[4 * 3], 200.0);
        assert!((m.content_y0 - 0.25).abs() < 1e-12 && (m.content_h - 0.5).abs() < 1e-12);
        let (x, y) = m.to_image_px(0.5, 0.5);
        assert!((x - 3.5).abs() < 1e-9 && (y - 1.5).abs() < 1e-9);
    }

    #[test]
    fn crop_offsets_map_to_full_image_pixels() {
        let data = vec![0u8; 100 * 50 * 3];
        let img = RgbImage::new(100, 50, &data).unwrap();
        let mut out = Vec::new();
        let crop = CropRect {
            x0_px: 20,
            y0_px: 10,
            width_px: 40,
            height_px: 30,
        };
        let m = prepare_input(&img, crop, &desc(8, 8, Layout::Nhwc, false), &mut out);
        let r = m.rect_to_image(0.25, 0.5, 0.75, 1.0);
        assert!((r.x_min_px - 29.5).abs() < 1e-9 && (r.x_max_px - 49.5).abs() < 1e-9);
        assert!((r.y_min_px - 24.5).abs() < 1e-9 && (r.y_max_px - 39.5).abs() < 1e-9);
        assert!(RgbImage::new(2, 2, &[0; 11]).is_err());
    }
}
