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
    /// Only the lower triangle of `H` is accumulated (column-major: a column's entries below the
    /// diagonal are contiguous); [`Self::symmetrize`] completes it.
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
                        self.h[(cb, ca)] += ja * jac[b];
                    }
                }
            }
        }
    }

    /// Two rows on the same columns (a keypoint's u and v), in one pass over `H`. Fastest with
    /// ascending `cols` (each column's update is then one forward sweep).
    pub fn add_row_pair(&mut self, cols: &[usize], jx: &[f64], jy: &[f64], r: (f64, f64), w: (f64, f64)) {
        if !self.with_hessian || !cols.windows(2).all(|p| p[0] < p[1]) {
            return self.add_row_pair_any_order(cols, jx, jy, r, w);
        }
        let n = self.h.nrows();
        let h = self.h.as_mut_slice();
        for (a, &ca) in cols.iter().enumerate() {
            let (xa, ya) = (w.0 * jx[a], w.1 * jy[a]);
            self.g[ca] += xa * r.0 + ya * r.1;
            let column = &mut h[ca * n..(ca + 1) * n];
            for ((&cb, &x), &y) in cols[a..].iter().zip(&jx[a..]).zip(&jy[a..]) {
                column[cb] += xa * x + ya * y;
            }
        }
    }

    fn add_row_pair_any_order(&mut self, cols: &[usize], jx: &[f64], jy: &[f64], r: (f64, f64), w: (f64, f64)) {
        for (a, &ca) in cols.iter().enumerate() {
            let (xa, ya) = (w.0 * jx[a], w.1 * jy[a]);
            self.g[ca] += xa * r.0 + ya * r.1;
            if self.with_hessian {
                for (b, &cb) in cols.iter().enumerate() {
                    if ca <= cb {
                        self.h[(cb, ca)] += xa * jx[b] + ya * jy[b];
                    }
                }
            }
        }
    }

    /// Copies the accumulated lower triangle of `H` into the upper one.
    pub fn symmetrize(&mut self) {
        if !self.with_hessian {
            return;
        }
        let n = self.h.nrows();
        for j in 0..n {
            for i in j + 1..n {
                self.h[(j, i)] = self.h[(i, j)];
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
