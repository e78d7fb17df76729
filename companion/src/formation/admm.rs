//! The fast path of the formation MPC: ADMM whose equality-constrained step is an LQR solved
//! by a Riccati recursion (TinyMPC-style), warm-started from the previous step's solution.
//!
//! Same problem as the clarabel reference ([`super::qp::solve_mpc`]), uncondensed: state
//! x_k = (p_E, p_N, p_U, v_E, v_N, v_U), input u_k = a_k, x_{k+1} = A·x_k + B·u_k (exact
//! zero-order-hold double integrator). Splitting: every state x_k (k = 1..H) and input u_k gets
//! a copy (z_k, w_k) on which the constraints act by projection, one step at a time:
//! - inputs (hard): ‖(a_E, a_N)‖ ≤ a_h (ball), |a_U| ≤ a_z;
//! - velocities (hard): ‖(v_E, v_N)‖ ≤ braking funnel, |v_U| ≤ funnel;
//! - positions (soft, exact L1 penalty μ per metre): the flight-area box, and the keep-out as
//!   one half-plane n_k·p_k ≥ n_k·c_k + r (an eighth copy of the state, n_kᵀ(p_E, p_N)).
//!
//! The prox of μ·max(0, violation) is a clamp that gives way by at most μ/ρ, so a plan whose
//! start lies outside the box or the keep-out is planned back in rather than refused.
//! Per iteration: one backward pass for the linear terms, one forward roll-out, the
//! projections (O(H) with 6 states: ~3 k flops). The Riccati gains depend on ρ and the
//! keep-out normals and are recomputed per solve and when ρ adapts (O(H·6³), ~20 µs).

// Small dense kernels: one index runs over several matrices at once.
#![allow(clippy::needless_range_loop)]

use super::qp::{MpcProblem, MpcSolution, QpError, SolverKind, check_finite, finish, solve_mpc, speed_bound};

const NX: usize = 6;
const NU: usize = 3;
/// State copy: the 6 states + the keep-out projection n_kᵀ(p_E, p_N).
const NZ: usize = 7;
type Mat<const R: usize, const C: usize> = [[f64; C]; R];

/// Margin by which the fast path tightens the hard velocity limits, so that the plan
/// integrated from its (exactly feasible) inputs still meets the real limit although the
/// state copy agrees with the roll-out only to the ADMM tolerance.
pub const VELOCITY_MARGIN_MPS: f64 = 2e-3;
/// The fast path's braking funnel (the reference uses [`super::qp::FUNNEL_FRACTION`] = 0.99).
const FAST_FUNNEL_FRACTION: f64 = 0.995;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdmmSettings {
    pub max_iterations: usize,
    /// Bound on the primal residual (copy vs roll-out) and on the copies' change per
    /// iteration (max norm; metres, m/s, m/s²).
    pub tolerance: f64,
    pub rho_initial: f64,
    /// ρ is rebalanced every this many iterations (and the gains recomputed).
    pub adapt_every: usize,
    /// Over-relaxation α ∈ (0, 2) (1 = plain ADMM; 1.6 is OSQP's default).
    pub relaxation: f64,
}

impl Default for AdmmSettings {
    fn default() -> Self {
        AdmmSettings {
            max_iterations: 4000,
            tolerance: 1e-4,
            rho_initial: 20.0,
            adapt_every: 20,
            relaxation: 1.6,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct AdmmResult {
    /// a_0..a_{H−1}, exactly within the hard input limits (the projected copy).
    pub accelerations_enu_mps2: Vec<[f64; 3]>,
    pub iterations: u32,
    pub converged: bool,
    pub primal_residual: f64,
    pub dual_residual: f64,
    pub rho: f64,
}

/// The persistent solver: its slack and dual variables carry over from one step to the next
/// (shifted by the steps elapsed), which is what makes a warm start cheap.
#[derive(Debug, Clone)]
pub struct AdmmSolver {
    settings: AdmmSettings,
    z: Vec<[f64; NZ]>,
    y: Vec<[f64; NZ]>,
    w: Vec<[f64; NU]>,
    lam: Vec<[f64; NU]>,
    rho: f64,
    // Riccati cache for the current ρ and normals.
    quu_inv: Vec<Mat<NU, NU>>,
    qux: Vec<Mat<NU, NX>>,
    gain: Vec<Mat<NU, NX>>,
}

fn a_mat(dt: f64) -> Mat<NX, NX> {
    let mut a = [[0.0; NX]; NX];
    for i in 0..3 {
        a[i][i] = 1.0;
        a[i + 3][i + 3] = 1.0;
        a[i][i + 3] = dt;
    }
    a
}

fn b_mat(dt: f64) -> Mat<NX, NU> {
    let mut b = [[0.0; NU]; NX];
    for i in 0..3 {
        b[i][i] = 0.5 * dt * dt;
        b[i + 3][i] = dt;
    }
    b
}

fn inv3(m: &Mat<3, 3>) -> Mat<3, 3> {
    let c = |i: usize, j: usize| m[i][j];
    let det = c(0, 0) * (c(1, 1) * c(2, 2) - c(1, 2) * c(2, 1)) - c(0, 1) * (c(1, 0) * c(2, 2) - c(1, 2) * c(2, 0))
        + c(0, 2) * (c(1, 0) * c(2, 1) - c(1, 1) * c(2, 0));
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let (i1, i2) = ((j + 1) % 3, (j + 2) % 3);
            let (j1, j2) = ((i + 1) % 3, (i + 2) % 3);
            r[i][j] = (c(i1, j1) * c(i2, j2) - c(i1, j2) * c(i2, j1)) / det;
        }
    }
    r
}

fn project_ball2(v: &mut [f64], radius: f64) {
    let n = v[0].hypot(v[1]);
    if n > radius {
        let s = radius.max(0.0) / n;
        v[0] *= s;
        v[1] *= s;
    }
}

/// prox of μ·max(0, x − hi) + μ·max(0, lo − x) with step 1/ρ: the clamp, giving way by `give`.
fn soft_clamp(x: f64, lo: f64, hi: f64, give: f64) -> f64 {
    if x > hi {
        hi.max(x - give)
    } else if x < lo {
        lo.min(x + give)
    } else {
        x
    }
}

/// Per-step constraint data derived from the problem.
struct Bounds {
    v_h: Vec<f64>,
    v_z: Vec<f64>,
    /// Keep-out: unit normal and the lower bound on nᵀ(p_E, p_N), per k = 1..H.
    keep_out: Option<(Vec<[f64; 2]>, Vec<f64>)>,
}

impl AdmmSolver {
    pub fn new(settings: AdmmSettings) -> Self {
        AdmmSolver {
            settings,
            z: vec![],
            y: vec![],
            w: vec![],
            lam: vec![],
            rho: settings.rho_initial,
            quu_inv: vec![],
            qux: vec![],
            gain: vec![],
        }
    }

    pub fn settings(&self) -> &AdmmSettings {
        &self.settings
    }

    /// Forget the warm start (e.g. after a failed step or a long pause).
    pub fn reset(&mut self) {
        self.z.clear();
        self.y.clear();
        self.w.clear();
        self.lam.clear();
        self.rho = self.settings.rho_initial;
    }

    /// Shift the warm start by `steps` (the steps elapsed since the last solve): step k of the
    /// new problem is step k + steps of the old one; the tail repeats the last.
    pub fn shift(&mut self, steps: usize) {
        fn sh<T: Copy>(v: &mut [T], s: usize) {
            let n = v.len();
            if n == 0 || s == 0 {
                return;
            }
            for i in 0..n {
                v[i] = v[(i + s).min(n - 1)];
            }
        }
        sh(&mut self.z, steps);
        sh(&mut self.y, steps);
        sh(&mut self.w, steps);
        sh(&mut self.lam, steps);
    }

    fn bounds(prob: &MpcProblem) -> Bounds {
        let h = prob.forces_enu_mps2.len();
        let v0 = prob.velocity_enu_mps;
        let v0h = v0[0].hypot(v0[1]);
        let (mut v_h, mut v_z) = (Vec::with_capacity(h), Vec::with_capacity(h));
        // Tighter than the reference's bound (`speed_bound`) on both branches: the limit by
        // VELOCITY_MARGIN_MPS, the braking funnel by a steeper (still feasible) fraction.
        let bound = |limit: f64, v0: f64, accel: f64, k: usize| {
            let reference = speed_bound(limit, v0, accel, prob.dt_s, k);
            (limit - VELOCITY_MARGIN_MPS)
                .max(v0 - FAST_FUNNEL_FRACTION * accel * prob.dt_s * k as f64)
                .min(reference)
        };
        for k in 1..=h {
            v_h.push(bound(
                prob.max_horizontal_speed_mps,
                v0h,
                prob.max_horizontal_accel_mps2,
                k,
            ));
            v_z.push(bound(
                prob.max_vertical_speed_mps,
                v0[2].abs(),
                prob.max_vertical_accel_mps2,
                k,
            ));
        }
        let keep_out = prob.keep_out.as_ref().map(|ko| {
            let lb = (0..h)
                .map(|i| {
                    let (n, c) = (ko.normals_en[i], ko.centres_enu_m[i]);
                    n[0] * c[0] + n[1] * c[1] + ko.radius_m
                })
                .collect();
            (ko.normals_en.clone(), lb)
        });
        Bounds { v_h, v_z, keep_out }
    }

    /// Penalty weights (ρ_position, ρ_velocity) of the state copy at step k ≥ 1, equilibrated:
    /// ρ·‖∂(row)/∂(accelerations)‖⁻², so that every copy pulls on the accelerations alike. A
    /// single ρ lets the position rows of the first steps (which depend on the inputs only
    /// through dt²) converge orders of magnitude slower than the last ones.
    fn step_weights(rho: f64, dt: f64, k: usize) -> (f64, f64) {
        let g2: f64 = (0..k).map(|j| (dt * dt * ((k - j) as f64 - 0.5)).powi(2)).sum();
        let v2 = dt * dt * k as f64;
        (rho / g2, rho / v2)
    }

    /// Riccati recursion for the current ρ: gains K_k, Quu⁻¹ and Qux for k = 0..H−1.
    fn factor(&mut self, prob: &MpcProblem, normals: Option<&[[f64; 2]]>) {
        let h = prob.forces_enu_mps2.len();
        let (a, b) = (a_mat(prob.dt_s), b_mat(prob.dt_s));
        let rho = self.rho;
        let dt = prob.dt_s;
        let q_of = |k: usize| -> Mat<NX, NX> {
            // Cᵀ·diag(ρ)·C (+ terminal weight at k = H).
            let (rp, rv) = Self::step_weights(rho, dt, k);
            let mut q = [[0.0; NX]; NX];
            for (i, row) in q.iter_mut().enumerate() {
                row[i] = if i < 3 { rp } else { rv };
            }
            if let Some(n) = normals {
                let nk = n[k - 1];
                for i in 0..2 {
                    for j in 0..2 {
                        q[i][j] += rp * nk[i] * nk[j];
                    }
                }
            }
            if k == h {
                for (i, row) in q.iter_mut().enumerate() {
                    row[i] += 2.0 * prob.terminal_weight;
                }
            }
            q
        };
        let r_diag = 2.0 * prob.energy_weight + rho;
        self.quu_inv.resize(h, [[0.0; NU]; NU]);
        self.qux.resize(h, [[0.0; NX]; NU]);
        self.gain.resize(h, [[0.0; NX]; NU]);
        let mut p = q_of(h);
        for k in (0..h).rev() {
            // PB (6×3), PA (6×6)
            let mut pb = [[0.0; NU]; NX];
            let mut pa = [[0.0; NX]; NX];
            for i in 0..NX {
                for j in 0..NU {
                    pb[i][j] = (0..NX).map(|l| p[i][l] * b[l][j]).sum();
                }
                for j in 0..NX {
                    pa[i][j] = (0..NX).map(|l| p[i][l] * a[l][j]).sum();
                }
            }
            let mut quu = [[0.0; NU]; NU];
            let mut qux = [[0.0; NX]; NU];
            for i in 0..NU {
                for j in 0..NU {
                    quu[i][j] = (0..NX).map(|l| b[l][i] * pb[l][j]).sum::<f64>() + if i == j { r_diag } else { 0.0 };
                }
                for j in 0..NX {
                    qux[i][j] = (0..NX).map(|l| b[l][i] * pa[l][j]).sum();
                }
            }
            let qi = inv3(&quu);
            let mut kk = [[0.0; NX]; NU];
            for i in 0..NU {
                for j in 0..NX {
                    kk[i][j] = (0..NU).map(|l| qi[i][l] * qux[l][j]).sum();
                }
            }
            self.quu_inv[k] = qi;
            self.qux[k] = qux;
            self.gain[k] = kk;
            if k >= 1 {
                let qk = q_of(k);
                let mut np = [[0.0; NX]; NX];
                for i in 0..NX {
                    for j in 0..NX {
                        let atpa: f64 = (0..NX).map(|l| a[l][i] * pa[l][j]).sum();
                        let qk_: f64 = (0..NU).map(|l| qux[l][i] * kk[l][j]).sum();
                        np[i][j] = qk[i][j] + atpa - qk_;
                    }
                }
                for i in 0..NX {
                    for j in 0..i {
                        let s = 0.5 * (np[i][j] + np[j][i]);
                        np[i][j] = s;
                        np[j][i] = s;
                    }
                }
                p = np;
            }
        }
    }

    /// Solve `prob` (its keep-out and flight area soft with weight `soft_weight` per metre).
    pub fn solve(&mut self, prob: &MpcProblem, soft_weight: f64) -> AdmmResult {
        let h = prob.forces_enu_mps2.len();
        let dt = prob.dt_s;
        let half_dt2 = 0.5 * dt * dt;
        let bounds = Self::bounds(prob);
        let normals = bounds.keep_out.as_ref().map(|(n, _)| n.clone());
        let x0: [f64; NX] = [
            prob.position_enu_m[0],
            prob.position_enu_m[1],
            prob.position_enu_m[2],
            prob.velocity_enu_mps[0],
            prob.velocity_enu_mps[1],
            prob.velocity_enu_mps[2],
        ];
        if self.z.len() != h {
            // Cold start: the copies at the constant-velocity roll-out, duals zero.
            self.z = (1..=h)
                .map(|k| {
                    let mut z = [0.0; NZ];
                    for i in 0..3 {
                        z[i] = x0[i] + k as f64 * dt * x0[i + 3];
                        z[i + 3] = x0[i + 3];
                    }
                    z
                })
                .collect();
            self.y = vec![[0.0; NZ]; h];
            self.w = vec![[0.0; NU]; h];
            self.lam = vec![[0.0; NU]; h];
            self.rho = self.settings.rho_initial;
        }
        // The keep-out copy of the warm start follows this step's normals.
        if let Some(n) = &normals {
            for k in 0..h {
                self.z[k][6] = n[k][0] * self.z[k][0] + n[k][1] * self.z[k][1];
            }
        } else {
            for k in 0..h {
                self.z[k][6] = 0.0;
                self.y[k][6] = 0.0;
            }
        }
        self.factor(prob, normals.as_deref());
        let fa = &prob.flight_area;
        let lo = [fa.east_min_m, fa.north_min_m, fa.up_min_m];
        let hi = [fa.east_max_m, fa.north_max_m, fa.up_max_m];
        let goal: [f64; NX] = [
            prob.goal_position_enu_m[0],
            prob.goal_position_enu_m[1],
            prob.goal_position_enu_m[2],
            prob.goal_velocity_enu_mps[0],
            prob.goal_velocity_enu_mps[1],
            prob.goal_velocity_enu_mps[2],
        ];
        let mut xs = vec![[0.0; NX]; h + 1];
        let mut us = vec![[0.0; NU]; h];
        let mut d = vec![[0.0; NU]; h];
        let (mut prim, mut dual) = (f64::INFINITY, f64::INFINITY);
        let mut iterations = 0;
        let mut converged = false;
        let weights_of = |rho: f64| -> Vec<[f64; NZ]> {
            (1..=h)
                .map(|k| {
                    let (rp, rv) = Self::step_weights(rho, dt, k);
                    [rp, rp, rp, rv, rv, rv, rp]
                })
                .collect()
        };
        let mut weights = weights_of(self.rho);
        for it in 0..self.settings.max_iterations {
            iterations = it + 1;
            let rho = self.rho;
            // Linear terms: q_k = ρ·Cᵀ(y_k − z_k) (+ terminal), r_k = −2w_e·f_k + ρ(λ_k − w_k).
            let wts = &weights;
            let q_of = |k: usize, z: &[[f64; NZ]], y: &[[f64; NZ]]| -> [f64; NX] {
                let (zk, yk) = (&z[k - 1], &y[k - 1]);
                let wk = &wts[k - 1];
                let mut q = [0.0; NX];
                for i in 0..NX {
                    q[i] = wk[i] * (yk[i] - zk[i]);
                }
                if let Some(n) = &normals {
                    let e = wk[6] * (yk[6] - zk[6]);
                    q[0] += e * n[k - 1][0];
                    q[1] += e * n[k - 1][1];
                }
                if k == h {
                    for i in 0..NX {
                        q[i] -= 2.0 * prob.terminal_weight * goal[i];
                    }
                }
                q
            };
            let mut p = q_of(h, &self.z, &self.y);
            for k in (0..h).rev() {
                // Bᵀp, with B = [½dt²·I; dt·I].
                let mut bp = [0.0; NU];
                for (j, v) in bp.iter_mut().enumerate() {
                    *v = half_dt2 * p[j] + dt * p[j + 3] - 2.0 * prob.energy_weight * prob.forces_enu_mps2[k][j]
                        + rho * (self.lam[k][j] - self.w[k][j]);
                }
                for i in 0..NU {
                    d[k][i] = (0..NU).map(|l| self.quu_inv[k][i][l] * bp[l]).sum();
                }
                if k >= 1 {
                    let q = q_of(k, &self.z, &self.y);
                    // Aᵀp, with A = [I, dt·I; 0, I].
                    let mut np = [0.0; NX];
                    for i in 0..NX {
                        let atp = if i < 3 { p[i] } else { dt * p[i - 3] + p[i] };
                        let qx = &self.qux[k];
                        np[i] = q[i] + atp - (qx[0][i] * d[k][0] + qx[1][i] * d[k][1] + qx[2][i] * d[k][2]);
                    }
                    p = np;
                }
            }
            xs[0] = x0;
            for k in 0..h {
                let x = xs[k];
                for i in 0..NU {
                    let g = &self.gain[k][i];
                    us[k][i] =
                        -(g[0] * x[0] + g[1] * x[1] + g[2] * x[2] + g[3] * x[3] + g[4] * x[4] + g[5] * x[5]) - d[k][i];
                }
                let mut nx = [0.0; NX];
                for i in 0..3 {
                    nx[i] = x[i] + dt * x[i + 3] + half_dt2 * us[k][i];
                    nx[i + 3] = x[i + 3] + dt * us[k][i];
                }
                xs[k + 1] = nx;
            }
            // Projections and dual updates (the soft clamps give way by μ/ρ_i).
            let (mut rp, mut rd) = (0.0f64, 0.0f64);
            for k in 0..h {
                let x = &xs[k + 1];
                let mut cx = [0.0; NZ];
                cx[..NX].copy_from_slice(x);
                if let Some(n) = &normals {
                    cx[6] = n[k][0] * x[0] + n[k][1] * x[1];
                }
                let alpha = self.settings.relaxation;
                let mut relaxed = [0.0; NZ];
                let mut v = [0.0; NZ];
                for i in 0..NZ {
                    relaxed[i] = alpha * cx[i] + (1.0 - alpha) * self.z[k][i];
                    v[i] = relaxed[i] + self.y[k][i];
                }
                let mut zn = v;
                for i in 0..3 {
                    zn[i] = soft_clamp(v[i], lo[i], hi[i], soft_weight / weights[k][i]);
                }
                project_ball2(&mut zn[3..5], bounds.v_h[k]);
                zn[5] = zn[5].clamp(-bounds.v_z[k], bounds.v_z[k]);
                if let Some((_, lb)) = &bounds.keep_out {
                    zn[6] = soft_clamp(v[6], lb[k], f64::INFINITY, soft_weight / weights[k][6]);
                } else {
                    zn[6] = 0.0;
                }
                for i in 0..NZ {
                    rd = rd.max((zn[i] - self.z[k][i]).abs());
                    rp = rp.max((cx[i] - zn[i]).abs());
                    self.y[k][i] += relaxed[i] - zn[i];
                }
                self.z[k] = zn;

                let mut wv = [0.0; NU];
                let mut relaxed_u = [0.0; NU];
                for i in 0..NU {
                    relaxed_u[i] = alpha * us[k][i] + (1.0 - alpha) * self.w[k][i];
                    wv[i] = relaxed_u[i] + self.lam[k][i];
                }
                project_ball2(&mut wv[0..2], prob.max_horizontal_accel_mps2);
                wv[2] = wv[2].clamp(-prob.max_vertical_accel_mps2, prob.max_vertical_accel_mps2);
                for i in 0..NU {
                    rd = rd.max((wv[i] - self.w[k][i]).abs());
                    rp = rp.max((us[k][i] - wv[i]).abs());
                    self.lam[k][i] += relaxed_u[i] - wv[i];
                }
                self.w[k] = wv;
            }
            prim = rp;
            // "Dual": how far the copies still move per iteration (physical units, like prim).
            dual = rd;
            if prim < self.settings.tolerance && dual < self.settings.tolerance {
                converged = true;
                break;
            }
            // Residual balancing (scaled duals rescale with ρ).
            if (it + 1) % self.settings.adapt_every == 0 {
                let ratio = (prim / dual.max(1e-12)).sqrt();
                if !(0.2..=5.0).contains(&ratio) {
                    let new_rho = (rho * ratio).clamp(1e-2, 1e5);
                    let s = rho / new_rho;
                    for k in 0..h {
                        self.y[k].iter_mut().for_each(|x| *x *= s);
                        self.lam[k].iter_mut().for_each(|x| *x *= s);
                    }
                    self.rho = new_rho;
                    weights = weights_of(new_rho);
                    self.factor(prob, normals.as_deref());
                }
            }
        }
        AdmmResult {
            accelerations_enu_mps2: self.w.clone(),
            iterations: iterations as u32,
            converged,
            primal_residual: prim,
            dual_residual: dual,
            rho: self.rho,
        }
    }
}

/// The fast path with its safety net: ADMM (warm-started from `solver`'s last solution); when
/// it does not converge within its iteration budget, or its plan fails the hard-limit check,
/// clarabel solves the same problem from scratch (and the warm start is dropped).
pub fn solve_mpc_fast(prob: &MpcProblem, solver: &mut AdmmSolver) -> Result<MpcSolution, QpError> {
    check_finite(prob)?;
    let r = solver.solve(prob, prob.soft_weight);
    if r.converged
        && let Ok(sol) = finish(prob, r.accelerations_enu_mps2, r.iterations, SolverKind::Admm)
    {
        return Ok(sol);
    }
    solver.reset();
    solve_mpc(prob)
}
