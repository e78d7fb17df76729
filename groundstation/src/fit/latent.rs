//! The VPoser pose parameterisation: body joints 1…21 are `decoder(z)`, z ∈ R³², with the
//! paper's latent prior λ_z‖z‖² instead of the Gaussian/limit prior on those joints.
//!
//! The solver sees `y = [every unknown of x except joints 1…21 | z]`; the objective is the
//! ordinary per-frame one on `x = expand(y)`, chain-ruled: `g_y = Jᵀ g_x`, `H_y ≈ Jᵀ H_x J`
//! (Gauss–Newton: the decoder's curvature is dropped, like every other second derivative here).

use nalgebra::{DMatrix, DVector};

use super::normal_equations::NormalEquations;
use super::objective::{FrameProblem, Objective};
use super::prior::vposer::{LATENT_DIM, NUM_BODY_JOINTS, VPoserDecoder};

/// VPoser as the active pose prior (only when the user supplies decoder weights).
#[derive(Debug, Clone, Copy)]
pub struct LatentPose<'a> {
    pub decoder: &'a VPoserDecoder,
    /// λ_z of the latent L2 prior, per unit of ‖z‖².
    pub weight_latent: f64,
}

/// A frame problem re-parameterised in the latent space.
pub struct LatentProblem<'p, 'a> {
    pub inner: &'p FrameProblem<'a>,
    pub latent: LatentPose<'a>,
    /// Indices of `x` carried directly by `y` (in order); z follows them.
    kept: Vec<usize>,
    fixed: Vec<bool>,
}

impl<'p, 'a> LatentProblem<'p, 'a> {
    /// `inner` should skip its own pose prior on joints 1…21 (`FrameProblem::use_latent_pose`).
    pub fn new(inner: &'p FrameProblem<'a>, latent: LatentPose<'a>) -> Self {
        let l = inner.layout;
        let decoded = l.pose(1)..l.pose(1 + NUM_BODY_JOINTS.min(l.num_joints.saturating_sub(1)));
        let kept: Vec<usize> = (0..l.len()).filter(|i| !decoded.contains(i)).collect();
        let mut fixed: Vec<bool> = kept.iter().map(|&i| inner.fixed[i]).collect();
        fixed.extend(std::iter::repeat_n(false, LATENT_DIM));
        LatentProblem {
            inner,
            latent,
            kept,
            fixed,
        }
    }

    pub fn len(&self) -> usize {
        self.kept.len() + LATENT_DIM
    }

    pub fn is_empty(&self) -> bool {
        false
    }

    /// `y` from a full `x` and a latent code.
    pub fn reduce(&self, x: &DVector<f64>, z: &[f64]) -> DVector<f64> {
        let mut y = DVector::zeros(self.len());
        for (k, &i) in self.kept.iter().enumerate() {
            y[k] = x[i];
        }
        for k in 0..LATENT_DIM {
            y[self.kept.len() + k] = z.get(k).copied().unwrap_or(0.0);
        }
        y
    }

    pub fn latent_of(&self, y: &DVector<f64>) -> [f64; LATENT_DIM] {
        std::array::from_fn(|k| y[self.kept.len() + k])
    }

    fn expand_inner(&self, y: &DVector<f64>, with_jacobian: bool) -> (DVector<f64>, Option<DMatrix<f64>>) {
        let l = self.inner.layout;
        let mut x = DVector::zeros(l.len());
        for (k, &i) in self.kept.iter().enumerate() {
            x[i] = y[k];
        }
        let z = self.latent_of(y);
        let n_dec = NUM_BODY_JOINTS.min(l.num_joints.saturating_sub(1));
        let (theta, jac) = if with_jacobian {
            let (t, j) = self.latent.decoder.decode_with_jacobian(&z);
            (t, Some(j))
        } else {
            (self.latent.decoder.decode(&z), None)
        };
        for (j, w) in theta.iter().enumerate().take(n_dec) {
            x.fixed_rows_mut::<3>(l.pose(1 + j)).copy_from(w);
        }
        (x, jac)
    }

    /// The full unknown vector for `y`.
    pub fn expand(&self, y: &DVector<f64>) -> DVector<f64> {
        self.expand_inner(y, false).0
    }
}

impl Objective for LatentProblem<'_, '_> {
    fn evaluate(&self, y: &DVector<f64>, with_hessian: bool) -> NormalEquations {
        let l = self.inner.layout;
        let (x, jac) = self.expand_inner(y, true);
        let jac = jac.unwrap_or_else(|| DMatrix::zeros(0, 0));
        let inner = self.inner.evaluate(&x, with_hessian);
        // J (n_x × n_y): identity on the kept unknowns, ∂θ/∂z on the decoded joints.
        let n_dec = NUM_BODY_JOINTS.min(l.num_joints.saturating_sub(1));
        let mut j_full = DMatrix::zeros(l.len(), self.len());
        for (k, &i) in self.kept.iter().enumerate() {
            j_full[(i, k)] = 1.0;
        }
        let z0 = self.kept.len();
        j_full
            .view_mut((l.pose(1), z0), (3 * n_dec, LATENT_DIM))
            .copy_from(&jac.rows(0, 3 * n_dec));
        let mut ne = NormalEquations::new(self.len(), with_hessian);
        ne.cost = inner.cost;
        ne.g = j_full.tr_mul(&inner.g);
        if with_hessian {
            ne.h = j_full.tr_mul(&(&inner.h * &j_full));
        }
        let z = self.latent_of(y);
        for (k, zk) in z.iter().enumerate() {
            ne.add_quadratic(&[z0 + k], &[1.0], *zk, self.latent.weight_latent);
        }
        ne
    }

    fn cost(&self, y: &DVector<f64>) -> f64 {
        let x = self.expand(y);
        let z = self.latent_of(y);
        self.inner.cost(&x) + self.latent.weight_latent * z.iter().map(|v| v * v).sum::<f64>()
    }

    fn fixed(&self) -> &[bool] {
        &self.fixed
    }
}
