//! Axes of the after-the-flight plots: the data range of some series, "nice" tick values,
//! and the map from data to pixels. Pure, no egui.

/// The range a plot shows: x (seconds) and y (metres) spans, both non-empty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlotAxes {
    pub x_min: f64,
    pub x_max: f64,
    pub y_min: f64,
    pub y_max: f64,
}

impl PlotAxes {
    /// Spans all finite points of `series` (x, y); y starts at 0 (errors are ≥ 0). `None`
    /// when there is no finite point.
    pub fn of(series: &[(&[f64], &[f64])]) -> Option<PlotAxes> {
        let mut a: Option<PlotAxes> = None;
        for (xs, ys) in series {
            for (x, y) in xs.iter().zip(ys.iter()) {
                if !(x.is_finite() && y.is_finite()) {
                    continue;
                }
                let b = a.get_or_insert(PlotAxes {
                    x_min: *x,
                    x_max: *x,
                    y_min: 0.0f64.min(*y),
                    y_max: *y,
                });
                b.x_min = b.x_min.min(*x);
                b.x_max = b.x_max.max(*x);
                b.y_min = b.y_min.min(*y);
                b.y_max = b.y_max.max(*y);
            }
        }
        a.map(|mut b| {
            if b.x_max - b.x_min < 1e-9 {
                b.x_max = b.x_min + 1.0;
            }
            if b.y_max - b.y_min < 1e-9 {
                b.y_max = b.y_min + 1.0;
            }
            b.y_max += 0.05 * (b.y_max - b.y_min);
            b
        })
    }

    /// Data → pixel inside a rectangle (left, top, width, height); y grows upwards.
    pub fn to_px(&self, x: f64, y: f64, rect: [f64; 4]) -> [f64; 2] {
        let [l, t, w, h] = rect;
        [
            l + (x - self.x_min) / (self.x_max - self.x_min) * w,
            t + h - (y - self.y_min) / (self.y_max - self.y_min) * h,
        ]
    }
}

/// Tick values in [lo, hi] at a 1/2/5 × 10^k step giving about `target` ticks.
pub fn ticks(lo: f64, hi: f64, target: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo || target == 0 {
        return Vec::new();
    }
    let raw = (hi - lo) / target as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    (first..)
        .map(|k| k as f64 * step)
        .take_while(|x| *x <= hi + 1e-9 * step)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_span_the_finite_data_from_zero() {
        let (x1, y1) = (vec![1.0, 2.0, 3.0], vec![0.2, 0.5, f64::NAN]);
        let (x2, y2) = (vec![0.5, 4.0], vec![0.1, 0.3]);
        let a = PlotAxes::of(&[(&x1, &y1), (&x2, &y2)]).unwrap();
        assert_eq!((a.x_min, a.x_max, a.y_min), (0.5, 4.0, 0.0));
        assert!((a.y_max - 0.525).abs() < 1e-12, "{a:?}");
        let p = a.to_px(0.5, 0.0, [10.0, 20.0, 100.0, 50.0]);
        assert_eq!(p, [10.0, 70.0]);
        let q = a.to_px(4.0, a.y_max, [10.0, 20.0, 100.0, 50.0]);
        assert!((q[0] - 110.0).abs() < 1e-9 && (q[1] - 20.0).abs() < 1e-9);
        assert_eq!(PlotAxes::of(&[(&[f64::NAN][..], &[1.0][..])]), None);
        let one = PlotAxes::of(&[(&[2.0][..], &[0.0][..])]).unwrap();
        assert!(one.x_max > one.x_min && one.y_max > one.y_min);
    }

    #[test]
    fn ticks_are_round_and_inside() {
        let t = ticks(0.0, 1.0, 5);
        let want = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0];
        assert_eq!(t.len(), want.len(), "{t:?}");
        assert!(t.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-12), "{t:?}");
        // The step is the first 1/2/5 × 10^k at least (hi − lo) / target.
        assert_eq!(ticks(3.7, 47.2, 5), vec![10.0, 20.0, 30.0, 40.0]);
        assert_eq!(ticks(3.7, 47.2, 4), vec![20.0, 40.0]);
        assert!(ticks(1.0, 1.0, 4).is_empty());
        assert!(ticks(0.0, f64::INFINITY, 4).is_empty());
    }
}
