//! Levenberg–Marquardt on the IRLS-reweighted objective, dense normal equations.

use nalgebra::DVector;

use super::objective::Objective;
use super::ordered_cholesky::OrderedCholesky;

/// Outcome of a solve.
#[derive(Debug, Clone, PartialEq)]
pub struct SolveReport {
    pub x: DVector<f64>,
    pub cost: f64,
    pub iterations: usize,
    pub evaluations: usize,
}

/// Applies the fixed-variable mask: the step of a fixed unknown is zero.
pub(crate) fn mask(h: &mut nalgebra::DMatrix<f64>, g: &mut DVector<f64>, fixed: &[bool]) {
    for (i, &f) in fixed.iter().enumerate() {
        if f {
            g[i] = 0.0;
            h.row_mut(i).fill(0.0);
            h.column_mut(i).fill(0.0);
            h[(i, i)] = 1.0;
        }
    }
}

/// Stops when a step lowers the cost by less than this fraction.
pub const DEFAULT_RELATIVE_TOLERANCE: f64 = 1e-4;

pub fn levenberg_marquardt(problem: &impl Objective, x0: &DVector<f64>, max_iterations: usize) -> SolveReport {
    levenberg_marquardt_tol(problem, x0, max_iterations, DEFAULT_RELATIVE_TOLERANCE)
}

/// [`levenberg_marquardt`] with the relative-improvement stop `tolerance`.
pub fn levenberg_marquardt_tol(
    problem: &impl Objective,
    x0: &DVector<f64>,
    max_iterations: usize,
    tolerance: f64,
) -> SolveReport {
    let mut x = x0.clone();
    let order = problem.elimination_order();
    let mut lambda = 1e-3;
    let mut evaluations = 0;
    let mut ne = problem.evaluate(&x, true);
    evaluations += 1;
    let mut cost = ne.cost;
    let mut iterations = 0;
    while iterations < max_iterations {
        iterations += 1;
        let mut h = ne.h.clone();
        let mut g = ne.g.clone();
        mask(&mut h, &mut g, problem.fixed());
        let mut accepted = false;
        for _ in 0..8 {
            let damping: Vec<f64> = (0..h.nrows()).map(|i| lambda * h[(i, i)].max(1e-6)).collect();
            let step = match &order {
                Some(order) => OrderedCholesky::factor(&h, &damping, order).map(|c| c.solve(&(-&g))),
                None => {
                    let mut a = h.clone();
                    for (i, d) in damping.iter().enumerate() {
                        a[(i, i)] += d;
                    }
                    a.cholesky().map(|c| c.solve(&(-&g)))
                }
            };
            let Some(step) = step else {
                lambda *= 10.0;
                continue;
            };
            let candidate = &x + &step;
            let c = problem.cost(&candidate);
            evaluations += 1;
            if c.is_finite() && c < cost {
                let improvement = (cost - c) / cost.max(1e-12);
                x = candidate;
                cost = c;
                lambda = (lambda / 3.0).max(1e-9);
                accepted = true;
                if improvement < tolerance || step.amax() < 1e-9 {
                    return SolveReport {
                        x,
                        cost,
                        iterations,
                        evaluations,
                    };
                }
                break;
            }
            lambda *= 4.0;
        }
        if !accepted {
            break;
        }
        ne = problem.evaluate(&x, true);
        evaluations += 1;
        cost = ne.cost;
    }
    SolveReport {
        x,
        cost,
        iterations,
        evaluations,
    }
}
