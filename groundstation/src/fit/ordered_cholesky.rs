//! Cholesky factorisation of the LM system in a chosen elimination order, skipping the exact
//! zeros of the factor.
//!
//! The frame's normal matrix is sparse in a known way: a pose joint couples only with its
//! ancestors and descendants on the kinematic chain, and with the "border" (global
//! orientation, root, shape, cameras) that every keypoint touches. Eliminating the joints
//! leaves-first and the border last creates no fill among the joints, so a column-major
//! right-looking factorisation that skips zero multipliers does ≈ ¼ of the dense work
//! (103 unknowns, three cameras). The order changes only the rounding, not the solution.

use nalgebra::{DMatrix, DVector};

/// `P A Pᵀ = L Lᵀ` with `(P A Pᵀ)[i][j] = A[order[i]][order[j]]`, `L` lower, column-major.
#[derive(Debug, Clone)]
pub struct OrderedCholesky {
    order: Vec<usize>,
    /// Column-major `n × n`; only the lower triangle is meaningful.
    l: Vec<f64>,
}

impl OrderedCholesky {
    /// Factors the symmetric `a + diag(damping)` (only `a`'s lower triangle is read) in the
    /// elimination order `order` (a permutation of `0..n`). `None` when not positive definite.
    pub fn factor(a: &DMatrix<f64>, damping: &[f64], order: &[usize]) -> Option<Self> {
        let n = a.nrows();
        debug_assert_eq!(order.len(), n);
        debug_assert_eq!(damping.len(), n);
        let mut l = vec![0.0; n * n];
        for (j, &oj) in order.iter().enumerate() {
            let col = &mut l[j * n..(j + 1) * n];
            for (i, &oi) in order.iter().enumerate().skip(j) {
                // Lower triangle of `a` in the original indices.
                col[i] = if oi >= oj { a[(oi, oj)] } else { a[(oj, oi)] };
            }
            col[j] += damping[oj];
        }
        for k in 0..n {
            let (done, rest) = l.split_at_mut((k + 1) * n);
            let colk = &mut done[k * n..];
            let d = colk[k];
            if !(d > 0.0 && d.is_finite()) {
                return None;
            }
            let d = d.sqrt();
            colk[k] = d;
            for v in &mut colk[k + 1..] {
                *v /= d;
            }
            let colk = &colk[..];
            for j in k + 1..n {
                let ljk = colk[j];
                if ljk == 0.0 {
                    // No coupling: the structural zeros that make this cheap.
                    continue;
                }
                let colj = &mut rest[(j - k - 1) * n..(j - k) * n];
                for (v, &lik) in colj[j..].iter_mut().zip(&colk[j..]) {
                    *v -= ljk * lik;
                }
            }
        }
        Some(OrderedCholesky {
            order: order.to_vec(),
            l,
        })
    }

    /// Solves `(a + diag(damping)) x = b`.
    pub fn solve(&self, b: &DVector<f64>) -> DVector<f64> {
        let n = self.order.len();
        let mut y: Vec<f64> = self.order.iter().map(|&o| b[o]).collect();
        for k in 0..n {
            let col = &self.l[k * n..(k + 1) * n];
            let yk = y[k] / col[k];
            y[k] = yk;
            if yk != 0.0 {
                for (v, &lik) in y[k + 1..].iter_mut().zip(&col[k + 1..]) {
                    *v -= lik * yk;
                }
            }
        }
        for k in (0..n).rev() {
            let col = &self.l[k * n..(k + 1) * n];
            let dot: f64 = col[k + 1..].iter().zip(&y[k + 1..]).map(|(a, b)| a * b).sum();
            y[k] = (y[k] - dot) / col[k];
        }
        let mut x = DVector::zeros(n);
        for (i, &o) in self.order.iter().enumerate() {
            x[o] = y[i];
        }
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sparse SPD matrix shaped like the frame problem (a chain block and a dense border).
    fn sparse_spd(n: usize, border: usize) -> DMatrix<f64> {
        let mut j = DMatrix::<f64>::zeros(3 * n, n);
        for r in 0..3 * n {
            for c in 0..n {
                let chain = c < n - border && (r % (n - border)) >= c && (r * 7 + c) % 3 != 0;
                if chain || c >= n - border {
                    j[(r, c)] = ((r * 31 + c * 17) % 23) as f64 / 11.0 - 1.0;
                }
            }
        }
        j.transpose() * &j + DMatrix::identity(n, n) * 0.1
    }

    #[test]
    fn matches_the_dense_solution_in_any_order() {
        let n = 40;
        let a = sparse_spd(n, 8);
        let b = DVector::from_fn(n, |i, _| (i as f64 * 0.37).sin());
        let damping: Vec<f64> = (0..n).map(|i| 1e-3 * a[(i, i)]).collect();
        let mut damped = a.clone();
        for (i, d) in damping.iter().enumerate() {
            damped[(i, i)] += d;
        }
        let want = damped.clone().cholesky().expect("spd").solve(&b);
        let identity: Vec<usize> = (0..n).collect();
        let mut leaves_first: Vec<usize> = (0..n - 8).rev().collect();
        leaves_first.extend(n - 8..n);
        for order in [identity, leaves_first] {
            let x = OrderedCholesky::factor(&a, &damping, &order).expect("spd").solve(&b);
            assert!((&x - &want).amax() < 1e-9 * want.amax().max(1.0), "{order:?}");
        }
    }

    #[test]
    fn reads_only_the_lower_triangle() {
        let n = 12;
        let a = sparse_spd(n, 4);
        let mut lower_only = a.clone();
        for j in 0..n {
            for i in 0..j {
                lower_only[(i, j)] = f64::NAN;
            }
        }
        let b = DVector::from_element(n, 1.0);
        let order: Vec<usize> = (0..n).rev().collect();
        let x = OrderedCholesky::factor(&lower_only, &vec![0.0; n], &order)
            .expect("spd")
            .solve(&b);
        let want = a.cholesky().expect("spd").solve(&b);
        assert!((&x - &want).amax() < 1e-9);
    }

    #[test]
    fn indefinite_matrices_are_refused() {
        let mut a = DMatrix::<f64>::identity(3, 3);
        a[(1, 1)] = -1.0;
        assert!(OrderedCholesky::factor(&a, &[0.0; 3], &[0, 1, 2]).is_none());
        a[(1, 1)] = f64::NAN;
        assert!(OrderedCholesky::factor(&a, &[0.0; 3], &[2, 1, 0]).is_none());
    }
}
