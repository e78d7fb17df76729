//! Non-maximum suppression over normalised boxes.

/// A candidate box in normalised input coordinates with its person score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    pub x_min: f64,
    pub y_min: f64,
    pub x_max: f64,
    pub y_max: f64,
    pub score: f64,
}

impl Candidate {
    fn area(&self) -> f64 {
        (self.x_max - self.x_min).max(0.0) * (self.y_max - self.y_min).max(0.0)
    }

    pub fn iou(&self, o: &Candidate) -> f64 {
        let ix = (self.x_max.min(o.x_max) - self.x_min.max(o.x_min)).max(0.0);
        let iy = (self.y_max.min(o.y_max) - self.y_min.max(o.y_min)).max(0.0);
        let inter = ix * iy;
        let union = self.area() + o.area() - inter;
        if union > 0.0 { inter / union } else { 0.0 }
    }
}

/// Greedy NMS; with `weighted`, each kept box is the score-weighted mean of the boxes it
/// suppressed (MediaPipe's "weighted" algorithm), which steadies box corners between frames.
/// Output is sorted by descending score.
pub fn suppress(mut candidates: Vec<Candidate>, iou_threshold: f64, weighted: bool) -> Vec<Candidate> {
    candidates.retain(|c| c.score.is_finite() && c.area() > 0.0);
    candidates.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut kept = Vec::new();
    let mut used = vec![false; candidates.len()];
    for i in 0..candidates.len() {
        if used[i] {
            continue;
        }
        let best = candidates[i];
        let (mut sx0, mut sy0, mut sx1, mut sy1, mut sw) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for j in i..candidates.len() {
            if used[j] || best.iou(&candidates[j]) < iou_threshold && j != i {
                continue;
            }
            used[j] = true;
            let c = candidates[j];
            sx0 += c.x_min * c.score;
            sy0 += c.y_min * c.score;
            sx1 += c.x_max * c.score;
            sy1 += c.y_max * c.score;
            sw += c.score;
        }
        if weighted && sw > 0.0 {
            kept.push(Candidate {
                x_min: sx0 / sw,
                y_min: sy0 / sw,
                x_max: sx1 / sw,
                y_max: sy1 / sw,
                score: best.score,
            });
        } else {
            kept.push(best);
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    fn c(x: f64, score: f64) -> Candidate {
        Candidate {
            x_min: x,
            y_min: 0.0,
            x_max: x + 0.2,
            y_max: 0.4,
            score,
        }
    }

    #[test]
    fn overlapping_boxes_collapse_and_distant_ones_survive() {
        let out = suppress(vec![c(0.0, 0.6), c(0.01, 0.9), c(0.5, 0.4)], 0.5, false);
        assert_eq!(out.len(), 2);
        assert_eq!(out[0], c(0.01, 0.9));
        assert_eq!(out[1], c(0.5, 0.4));
    }

    #[test]
    fn weighted_nms_averages_corners() {
        let out = suppress(vec![c(0.0, 0.5), c(0.02, 0.5)], 0.5, true);
        assert_eq!(out.len(), 1);
        assert!((out[0].x_min - 0.01).abs() < 1e-12 && out[0].score == 0.5);
    }
}
