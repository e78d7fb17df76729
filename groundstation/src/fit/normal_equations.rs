//! Accumulates `H = Σ w JᵀJ`, `g = Σ w Jᵀr` and the objective from sparse residual rows.
//!
//! Convention: a quadratic term contributes `w·r²` to the cost, so the exact gradient is `2g`
//! and the Gauss–Newton step solves `H δ = −g`.

use nalgebra::{DMatrix, DVector};

#[derive(Debug, Clone)]
pub struct NormalEquations {
    pub h: DMatrix<f64>,
    pub g: DVector<f64>,
    pub cost: f64,
    with_hessian: bool,
}

impl NormalEquations {
    pub fn new(n: usize, with_hessian: bool) -> Self {
        let h = if with_hessian {
            DMatrix::zeros(n, n)
        } else {
            DMatrix::zeros(0, 0)
        };
        NormalEquations {
            h,
            g: DVector::zeros(n),
            cost: 0.0,
            with_hessian,
        }
    }

    /// One residual row: `r` with sparse Jacobian `(cols[i], jac[i])` (distinct columns) and
    /// IRLS weight `w`. The cost is added separately by the caller (robust terms are not `w·r²`).
    /// Only the upper triangle of `H` is accumulated; [`Self::symmetrize`] completes it.
    pub fn add_row(&mut self, cols: &[usize], jac: &[f64], r: f64, w: f64) {
        if w == 0.0 {
            return;
        }
        for (a, &ca) in cols.iter().enumerate() {
            let ja = w * jac[a];
            self.g[ca] += ja * r;
            if self.with_hessian {
                for (b, &cb) in cols.iter().enumerate() {
                    if ca <= cb {
                        self.h[(ca, cb)] += ja * jac[b];
                    }
                }
            }
        }
    }

    /// Two rows on the same columns (a keypoint's u and v), in one pass over `H`.
    pub fn add_row_pair(&mut self, cols: &[usize], jx: &[f64], jy: &[f64], r: (f64, f64), w: (f64, f64)) {
        for (a, &ca) in cols.iter().enumerate() {
            let (xa, ya) = (w.0 * jx[a], w.1 * jy[a]);
            self.g[ca] += xa * r.0 + ya * r.1;
            if self.with_hessian {
                for (b, &cb) in cols.iter().enumerate() {
                    if ca <= cb {
                        self.h[(ca, cb)] += xa * jx[b] + ya * jy[b];
                    }
                }
            }
        }
    }

    /// Copies the accumulated upper triangle of `H` into the lower one.
    pub fn symmetrize(&mut self) {
        if !self.with_hessian {
            return;
        }
        let n = self.h.nrows();
        for j in 0..n {
            for i in j + 1..n {
                self.h[(i, j)] = self.h[(j, i)];
            }
        }
    }

    /// A quadratic row: adds `w·r²` to the cost as well.
    pub fn add_quadratic(&mut self, cols: &[usize], jac: &[f64], r: f64, w: f64) {
        self.cost += w * r * r;
        self.add_row(cols, jac, r, w);
    }

    /// The exact gradient of the cost.
    pub fn gradient(&self) -> DVector<f64> {
        2.0 * &self.g
    }
}
