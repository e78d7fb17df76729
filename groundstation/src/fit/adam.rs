//! Adam on the same objective: the paper's optimiser and schedule (first frame 1000 iterations
//! at lr 0.25, later frames 100 at lr 0.1), kept as the baseline to beat.

use nalgebra::DVector;

use super::lm::SolveReport;
use super::objective::Objective;

/// The paper's schedule, with an optional per-block step scale (the paper's parameters — VPoser
/// latent, β, camera r/p — all have unit-ish scale; ours are radians and metres, so the literal
/// schedule moves a camera 14° per step: [`AdamSchedule::scaled`] rescales the blocks).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamSchedule {
    pub iterations_first: usize,
    pub lr_first: f64,
    pub iterations: usize,
    pub lr: f64,
    /// Step multipliers: root (m), joint rotations (rad), β, camera rotation (rad), camera translation (m).
    pub scale_root: f64,
    pub scale_pose: f64,
    pub scale_shape: f64,
    pub scale_camera_rotation: f64,
    pub scale_camera_translation: f64,
    /// Step multiplier of the VPoser latent (unit scale, as in the paper).
    pub scale_latent: f64,
}

impl Default for AdamSchedule {
    /// Literal: every block at the paper's learning rate.
    fn default() -> Self {
        AdamSchedule {
            iterations_first: 1000,
            lr_first: 0.25,
            iterations: 100,
            lr: 0.1,
            scale_root: 1.0,
            scale_pose: 1.0,
            scale_shape: 1.0,
            scale_camera_rotation: 1.0,
            scale_camera_translation: 1.0,
            scale_latent: 1.0,
        }
    }
}

impl AdamSchedule {
    /// The paper's iteration counts and rates with steps scaled to each block's units (the
    /// strongest Adam baseline we found).
    pub fn scaled() -> Self {
        AdamSchedule {
            scale_root: 0.1,
            scale_pose: 0.2,
            scale_shape: 1.0,
            scale_camera_rotation: 0.02,
            scale_camera_translation: 0.1,
            ..Self::default()
        }
    }

    /// Step multiplier of each unknown.
    pub fn scales(&self, layout: &super::params::Layout) -> DVector<f64> {
        let mut s = DVector::from_element(layout.len(), self.scale_pose);
        for i in 0..3 {
            s[i] = self.scale_root;
        }
        for k in 0..layout.num_shape {
            s[layout.shape() + k] = self.scale_shape;
        }
        for c in 0..layout.num_cameras {
            for i in 0..3 {
                s[layout.camera(c) + i] = self.scale_camera_rotation;
                s[layout.camera(c) + 3 + i] = self.scale_camera_translation;
            }
        }
        s
    }
}

pub fn adam(
    problem: &impl Objective,
    x0: &DVector<f64>,
    iterations: usize,
    lr: f64,
    scales: &DVector<f64>,
) -> SolveReport {
    let (b1, b2, eps) = (0.9, 0.999, 1e-8);
    let n = x0.len();
    let mut x = x0.clone();
    let mut m = DVector::zeros(n);
    let mut v = DVector::zeros(n);
    let mut best = (problem.cost(&x), x.clone());
    for t in 1..=iterations {
        let ne = problem.evaluate(&x, false);
        if ne.cost < best.0 {
            best = (ne.cost, x.clone());
        }
        let mut g = ne.gradient();
        for (i, &f) in problem.fixed().iter().enumerate() {
            if f {
                g[i] = 0.0;
            }
        }
        m = b1 * &m + (1.0 - b1) * &g;
        v = b2 * &v + (1.0 - b2) * g.component_mul(&g);
        let bc1 = 1.0 - b1.powi(t as i32);
        let bc2 = 1.0 - b2.powi(t as i32);
        for i in 0..n {
            x[i] -= lr * scales[i] * (m[i] / bc1) / ((v[i] / bc2).sqrt() + eps);
        }
    }
    // Like the PyTorch loop: the final iterate is the answer (best seen reported only if final diverged).
    let final_cost = problem.cost(&x);
    if final_cost.is_finite() && final_cost <= best.0 * 1.5 {
        SolveReport {
            x,
            cost: final_cost,
            iterations,
            evaluations: iterations + 1,
        }
    } else {
        SolveReport {
            x: best.1,
            cost: best.0,
            iterations,
            evaluations: iterations + 1,
        }
    }
}
