//! A simulated detector for hil runs: the frame's ground-truth box → detections with noise,
//! misses, false positives and latency. Seeded, so a run is reproducible.

use aircap_protocol::{BoxDetection, CameraFrame, PixelRect};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use super::detector::{DetectorError, PersonDetector};
use super::preprocess::CropRect;

/// Error model of the simulated detector.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimDetectorParams {
    /// Corner noise σ as a fraction of the true box height.
    pub corner_sigma_frac: f64,
    /// Probability of missing a visible person.
    pub miss_probability: f64,
    /// Expected false positives per frame (Bernoulli per frame, at most one).
    pub false_positive_rate: f64,
    /// People smaller than this are not found.
    pub min_height_px: f64,
    /// Processing latency: mean and σ, seconds (clamped at 0).
    pub latency_mean_s: f64,
    pub latency_sigma_s: f64,
}

impl Default for SimDetectorParams {
    /// Roughly what SSD-MobileNet does on 4:3 crops: corners within ~5 % of the box height,
    /// 10 % misses, one false positive every 20 frames, ~150 ms on a 2-core CPU.
    fn default() -> Self {
        SimDetectorParams {
            corner_sigma_frac: 0.05,
            miss_probability: 0.1,
            false_positive_rate: 0.05,
            min_height_px: 12.0,
            latency_mean_s: 0.15,
            latency_sigma_s: 0.03,
        }
    }
}

#[derive(Debug, Clone)]
pub struct SimDetector {
    params: SimDetectorParams,
    rng: ChaCha8Rng,
}

impl SimDetector {
    pub fn new(params: SimDetectorParams, seed: u64) -> Self {
        SimDetector {
            params,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// Detections for a true box (or none) inside `crop` of a `width × height` image.
    pub fn detect_truth(&mut self, truth: Option<&PixelRect>, crop: CropRect) -> Vec<BoxDetection> {
        let p = self.params;
        let c = crop.as_pixel_rect();
        let mut out = Vec::new();
        if let Some(t) = truth {
            let clipped = PixelRect {
                x_min_px: t.x_min_px.max(c.x_min_px),
                y_min_px: t.y_min_px.max(c.y_min_px),
                x_max_px: t.x_max_px.min(c.x_max_px),
                y_max_px: t.y_max_px.min(c.y_max_px),
            };
            let visible = clipped.width_px() > 0.0 && clipped.height_px() >= p.min_height_px;
            if visible && self.rng.random::<f64>() >= p.miss_probability {
                let sigma = (p.corner_sigma_frac * t.height_px()).max(0.5);
                let n = Normal::new(0.0, sigma).unwrap_or_else(|_| Normal::new(0.0, 1.0).expect("unit normal"));
                let mut corners = [clipped.x_min_px, clipped.y_min_px, clipped.x_max_px, clipped.y_max_px];
                for v in &mut corners {
                    *v += n.sample(&mut self.rng);
                }
                let rect = PixelRect {
                    x_min_px: corners[0].min(corners[2]).max(c.x_min_px),
                    y_min_px: corners[1].min(corners[3]).max(c.y_min_px),
                    x_max_px: corners[0].max(corners[2]).min(c.x_max_px),
                    y_max_px: corners[1].max(corners[3]).min(c.y_max_px),
                };
                if rect.width_px() > 0.0 && rect.height_px() > 0.0 {
                    out.push(BoxDetection {
                        rect,
                        score: self.rng.random_range(0.6..0.99),
                        corner_var_px2: [sigma * sigma; 4],
                    });
                }
            }
        }
        if self.rng.random::<f64>() < p.false_positive_rate {
            let h = self.rng.random_range(0.1..0.5) * c.height_px();
            let w = 0.4 * h;
            let x0 = self
                .rng
                .random_range(c.x_min_px..(c.x_max_px - w).max(c.x_min_px + 1.0));
            let y0 = self
                .rng
                .random_range(c.y_min_px..(c.y_max_px - h).max(c.y_min_px + 1.0));
            let rect = PixelRect {
                x_min_px: x0,
                y_min_px: y0,
                x_max_px: (x0 + w).min(c.x_max_px),
                y_max_px: (y0 + h).min(c.y_max_px),
            };
            let sigma = p.corner_sigma_frac * h;
            out.push(BoxDetection {
                rect,
                score: self.rng.random_range(0.3..0.7),
                corner_var_px2: [sigma * sigma; 4],
            });
        }
        out.sort_by(|a, b| b.score.total_cmp(&a.score));
        out
    }
}

impl PersonDetector for SimDetector {
    fn name(&self) -> &str {
        "sim"
    }

    fn detect(&mut self, frame: &CameraFrame, crop: CropRect) -> Result<Vec<BoxDetection>, DetectorError> {
        let truth = frame.truth.as_ref().ok_or(DetectorError::NoTruth)?;
        Ok(self.detect_truth(truth.person_box.as_ref(), crop))
    }

    fn simulated_latency_s(&mut self) -> f64 {
        let p = self.params;
        let n = Normal::new(p.latency_mean_s, p.latency_sigma_s.max(0.0))
            .unwrap_or_else(|_| Normal::new(0.0, 0.0).expect("zero normal"));
        n.sample(&mut self.rng).max(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn truth() -> PixelRect {
        PixelRect {
            x_min_px: 300.0,
            y_min_px: 200.0,
            x_max_px: 340.0,
            y_max_px: 300.0,
        }
    }

    #[test]
    fn same_seed_same_detections() {
        let crop = CropRect::full(640, 480);
        let mut a = SimDetector::new(SimDetectorParams::default(), 7);
        let mut b = SimDetector::new(SimDetectorParams::default(), 7);
        for _ in 0..50 {
            assert_eq!(
                a.detect_truth(Some(&truth()), crop),
                b.detect_truth(Some(&truth()), crop)
            );
        }
    }

    #[test]
    fn error_rates_match_the_parameters() {
        let crop = CropRect::full(640, 480);
        let mut d = SimDetector::new(
            SimDetectorParams {
                false_positive_rate: 0.0,
                ..SimDetectorParams::default()
            },
            1,
        );
        let n = 2000;
        let mut found = 0;
        let mut err2 = 0.0;
        for _ in 0..n {
            if let Some(b) = d.detect_truth(Some(&truth()), crop).first() {
                found += 1;
                err2 += (b.rect.y_min_px - 200.0).powi(2);
            }
        }
        let recall = found as f64 / n as f64;
        assert!((recall - 0.9).abs() < 0.03, "recall {recall}");
        let sigma = (err2 / found as f64).sqrt();
        assert!((sigma - 5.0).abs() < 0.5, "σ {sigma}");
        // Outside the crop: nothing.
        let off = CropRect {
            x0_px: 0,
            y0_px: 0,
            width_px: 100,
            height_px: 100,
        };
        assert!(d.detect_truth(Some(&truth()), off).is_empty());
        let mut fp = SimDetector::new(
            SimDetectorParams {
                false_positive_rate: 1.0,
                ..SimDetectorParams::default()
            },
            2,
        );
        let boxes = fp.detect_truth(None, crop);
        assert_eq!(boxes.len(), 1);
        assert!(boxes[0].rect.x_max_px <= 639.5 && boxes[0].rect.y_max_px <= 479.5);
    }
}
