//! SSD anchors regenerated exactly as MediaPipe's `SsdAnchorsCalculator` does (f32 arithmetic,
//! same loop order), so that box encodings line up with the model's rows.

use super::model_description::AnchorOptions;

/// One anchor in normalised input coordinates (0..1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Anchor {
    pub x_center: f32,
    pub y_center: f32,
    pub w: f32,
    pub h: f32,
}

fn scale_of(o: &AnchorOptions, i: usize, n: usize) -> f32 {
    if n == 1 {
        (o.min_scale + o.max_scale) * 0.5
    } else {
        o.min_scale + (o.max_scale - o.min_scale) * i as f32 / (n as f32 - 1.0)
    }
}

/// All anchors, in the model's row order. Options are validated by the description.
pub fn ssd_anchors(o: &AnchorOptions) -> Vec<Anchor> {
    let mut anchors = Vec::new();
    let n_strides = o.strides.len();
    let mut layer = 0;
    while layer < o.num_layers {
        let mut ratios: Vec<f32> = Vec::new();
        let mut scales: Vec<f32> = Vec::new();
        let mut last = layer;
        while last < n_strides && o.strides[last] == o.strides[layer] {
            let scale = scale_of(o, last, n_strides);
            if last == 0 && o.reduce_boxes_in_lowest_layer {
                ratios.extend([1.0, 2.0, 0.5]);
                scales.extend([0.1, scale, scale]);
            } else {
                for &ar in &o.aspect_ratios {
                    ratios.push(ar);
                    scales.push(scale);
                }
                if o.interpolated_scale_aspect_ratio > 0.0 {
                    let next = if last == n_strides - 1 {
                        1.0
                    } else {
                        scale_of(o, last + 1, n_strides)
                    };
                    scales.push((scale * next).sqrt());
                    ratios.push(o.interpolated_scale_aspect_ratio);
                }
            }
            last += 1;
        }
        let sizes: Vec<(f32, f32)> = ratios
            .iter()
            .zip(&scales)
            .map(|(r, s)| {
                let rs = r.sqrt();
                (s * rs, s / rs)
            })
            .collect();
        let (fh, fw) = if !o.feature_map_height.is_empty() {
            (o.feature_map_height[layer], o.feature_map_width[layer])
        } else {
            let stride = o.strides[layer];
            (
                o.input_size_height.div_ceil(stride),
                o.input_size_width.div_ceil(stride),
            )
        };
        for y in 0..fh {
            for x in 0..fw {
                for &(w, h) in &sizes {
                    let x_center = (x as f32 + o.anchor_offset_x) / fw as f32;
                    let y_center = (y as f32 + o.anchor_offset_y) / fh as f32;
                    let (w, h) = if o.fixed_anchor_size { (1.0, 1.0) } else { (w, h) };
                    anchors.push(Anchor {
                        x_center,
                        y_center,
                        w,
                        h,
                    });
                }
            }
        }
        layer = last;
    }
    anchors
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ssd_options() -> AnchorOptions {
        AnchorOptions {
            num_layers: 6,
            min_scale: 0.2,
            max_scale: 0.95,
            input_size_width: 300,
            input_size_height: 300,
            anchor_offset_x: 0.5,
            anchor_offset_y: 0.5,
            strides: vec![16, 32, 64, 128, 256, 512],
            aspect_ratios: vec![1.0, 2.0, 0.5, 3.0, 0.3333],
            reduce_boxes_in_lowest_layer: true,
            interpolated_scale_aspect_ratio: 1.0,
            fixed_anchor_size: false,
            feature_map_width: vec![],
            feature_map_height: vec![],
        }
    }

    #[test]
    fn mediapipe_ssd_mobilenet_has_1917_anchors() {
        // 19² ·3 + (10² + 5² + 3² + 2² + 1²)·6 = 1083 + 834 = 1917, the model's row count.
        let a = ssd_anchors(&ssd_options());
        assert_eq!(a.len(), 1917);
        assert!((a[0].x_center - 0.5 / 19.0).abs() < 1e-6);
        assert!((a[0].w - 0.1).abs() < 1e-6 && (a[0].h - 0.1).abs() < 1e-6);
        // The last anchor sits in the centre of the 1×1 map.
        let last = a.last().unwrap();
        assert!((last.x_center - 0.5).abs() < 1e-6 && (last.y_center - 0.5).abs() < 1e-6);
    }

    #[test]
    fn blazepose_style_fixed_anchors() {
        let o = AnchorOptions {
            num_layers: 5,
            min_scale: 0.1484375,
            max_scale: 0.75,
            input_size_width: 224,
            input_size_height: 224,
            strides: vec![8, 16, 32, 32, 32],
            aspect_ratios: vec![1.0],
            reduce_boxes_in_lowest_layer: false,
            fixed_anchor_size: true,
            ..ssd_options()
        };
        let a = ssd_anchors(&o);
        // 28²·2 + 14²·2 + 7²·6 = 1568 + 392 + 294 = 2254.
        assert_eq!(a.len(), 2254);
        assert!(a.iter().all(|x| x.w == 1.0 && x.h == 1.0));
    }
}
