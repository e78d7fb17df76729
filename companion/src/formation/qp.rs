//! The condensed formation MPC as one convex QP, solved with clarabel: the reference solution
//! (and the fallback) of the fast path in [`super::admm`].
//!
//! Model per ENU axis: double integrator with zero-order-hold acceleration a_k over dt,
//!   v_{k+1} = v_k + dt·a_k,   p_{k+1} = p_k + dt·v_k + ½dt²·a_k,
//! starting from the MEASURED position and velocity (the reference hard-coded v_0 = 0, so its
//! first step ignored the MAV's momentum). Condensed: the only variables are the H
//! accelerations per axis (3H in all) and one slack per soft row; positions and velocities
//! are affine in the accelerations:
//!   v_k = v_0 + dt·Σ_{j<k} a_j,   p_k = p_0 + k·dt·v_0 + dt²·Σ_{j<k} (k − j − ½)·a_j.
//!
//! Cost: w_e·Σ_k ‖a_k − f_k‖² + w_T·(‖p_H − g_p‖² + ‖v_H − g_v‖²) + μ·Σ slack, with f_k the
//! external forces (accelerations the plan gets "for free"), g the goal state at step H.
//!
//! Hard constraints (what the vehicle physically cannot exceed, always feasible from any
//! state thanks to the braking funnel): ‖(a_E, a_N)_k‖ ≤ a_h, |a_U| ≤ a_z, ‖(v_E, v_N)_k‖ and
//! |v_U| within the funnel. Soft (exact L1 penalty μ per metre): positions inside the flight
//! area, and the person keep-out as half-planes tangent to the keep-out disc. Soft, because a
//! person estimate that jumps by its noise, or a MAV blown outside the box, made the hard
//! version infeasible in flight (docs/formation.md); with the penalty the plan returns.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

use super::params::FlightArea;

/// Tightening of every limit in the QP, so that the solver's feasibility tolerance (~1e-8)
/// cannot put the returned plan over the real limit.
const LIMIT_MARGIN: f64 = 1e-6;

/// The person keep-out as one half-plane per step k = 1..H: n_k·(p_k − c_k) ≥ radius (horizontal).
#[derive(Debug, Clone, PartialEq)]
pub struct KeepOut {
    /// Person's predicted position at steps 1..H.
    pub centres_enu_m: Vec<[f64; 3]>,
    /// Unit horizontal normals (E, N), pointing from the person toward where this MAV will be.
    pub normals_en: Vec<[f64; 2]>,
    pub radius_m: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct MpcProblem {
    pub dt_s: f64,
    pub position_enu_m: [f64; 3],
    pub velocity_enu_mps: [f64; 3],
    /// External force per step, length H.
    pub forces_enu_mps2: Vec<[f64; 3]>,
    pub goal_position_enu_m: [f64; 3],
    pub goal_velocity_enu_mps: [f64; 3],
    pub energy_weight: f64,
    pub terminal_weight: f64,
    pub max_horizontal_speed_mps: f64,
    pub max_vertical_speed_mps: f64,
    pub max_horizontal_accel_mps2: f64,
    pub max_vertical_accel_mps2: f64,
    pub flight_area: FlightArea,
    pub keep_out: Option<KeepOut>,
    /// μ: exact L1 penalty per metre of position-type violation per step.
    pub soft_weight: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct MpcSolution {
    /// a_0..a_{H−1}.
    pub accelerations_enu_mps2: Vec<[f64; 3]>,
    /// p_0..p_H (p_0 = the measured position), integrated exactly from the accelerations.
    pub positions_enu_m: Vec<[f64; 3]>,
    /// v_0..v_H.
    pub velocities_enu_mps: Vec<[f64; 3]>,
    pub iterations: u32,
    /// The cost above (without constants dropped: the true value, penalty included).
    pub cost: f64,
    /// The largest position-type violation of the plan (m): 0 unless the flight area or the
    /// keep-out could not be kept within the hard limits (e.g. starting outside).
    pub max_soft_violation_m: f64,
    /// Which solver produced it.
    pub solver: SolverKind,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolverKind {
    /// The Riccati-ADMM fast path ([`super::admm`]).
    Admm,
    /// clarabel (the reference; the fallback when ADMM does not converge).
    Clarabel,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum QpError {
    #[error("MPC input `{0}` is not finite")]
    NonFinite(&'static str),
    #[error("clarabel refused the problem: {0}")]
    Setup(String),
    #[error("QP not solved: {0}")]
    NotSolved(String),
    #[error("solution violates `{0}` after integration")]
    Violation(&'static str),
}

/// Upper-bound of the horizontal speed at step k: the limit, or, when the MAV is already
/// faster (a gust, a mode change), the fastest it could have braked to by then, so that the
/// QP stays feasible and brakes as hard as allowed.
pub(crate) fn speed_bound(limit: f64, v0: f64, accel: f64, dt: f64, k: usize) -> f64 {
    limit.max(v0 - FUNNEL_FRACTION * accel * dt * k as f64) - LIMIT_MARGIN
}

/// The braking funnel assumes this fraction of the acceleration limit, leaving the rest as
/// margin (the fast path's funnel is tighter still, see [`super::admm`]).
pub(crate) const FUNNEL_FRACTION: f64 = 0.99;

/// The cost of a plan, evaluated directly from the accelerations (used for the reported cost
/// and by tests as an independent check).
pub fn plan_cost(prob: &MpcProblem, accelerations_enu_mps2: &[[f64; 3]]) -> f64 {
    let (pos, vel) = integrate(
        prob.dt_s,
        &prob.position_enu_m,
        &prob.velocity_enu_mps,
        accelerations_enu_mps2,
    );
    let h = accelerations_enu_mps2.len();
    let mut j = 0.0;
    for (a, f) in accelerations_enu_mps2.iter().zip(&prob.forces_enu_mps2) {
        j += prob.energy_weight * (0..3).map(|i| (a[i] - f[i]).powi(2)).sum::<f64>();
    }
    j += prob.terminal_weight
        * (0..3)
            .map(|i| {
                (pos[h][i] - prob.goal_position_enu_m[i]).powi(2) + (vel[h][i] - prob.goal_velocity_enu_mps[i]).powi(2)
            })
            .sum::<f64>();
    j + prob.soft_weight * soft_violations(prob, &pos).iter().sum::<f64>()
}

/// Per step k = 1..H: the summed position-type violations (m) of the plan `pos` (p_0..p_H):
/// how far outside the flight area (per axis) plus how far inside the keep-out half-plane.
#[allow(clippy::needless_range_loop)] // the axis indexes the point and the area's bounds
pub fn soft_violations(prob: &MpcProblem, pos: &[[f64; 3]]) -> Vec<f64> {
    (1..pos.len())
        .map(|k| {
            let p = pos[k];
            let mut v = 0.0;
            for axis in 0..3 {
                let (lo, hi) = prob.flight_area.bounds_m(axis);
                v += (p[axis] - hi).max(0.0) + (lo - p[axis]).max(0.0);
            }
            if let Some(ko) = &prob.keep_out {
                let (c, n) = (ko.centres_enu_m[k - 1], ko.normals_en[k - 1]);
                v += (ko.radius_m - n[0] * (p[0] - c[0]) - n[1] * (p[1] - c[1])).max(0.0);
            }
            v
        })
        .collect()
}

/// Exact forward integration of the double integrator.
pub fn integrate(
    dt: f64,
    p0: &[f64; 3],
    v0: &[f64; 3],
    accelerations_enu_mps2: &[[f64; 3]],
) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
    let mut pos = vec![*p0];
    let mut vel = vec![*v0];
    for a in accelerations_enu_mps2 {
        let (p, v) = (*pos.last().unwrap_or(p0), *vel.last().unwrap_or(v0));
        pos.push([0, 1, 2].map(|i| p[i] + dt * v[i] + 0.5 * dt * dt * a[i]));
        vel.push([0, 1, 2].map(|i| v[i] + dt * a[i]));
    }
    (pos, vel)
}

/// Dense → CSC (`upper` keeps only the upper triangle, as clarabel wants for P).
fn to_csc(rows: &[Vec<f64>], ncols: usize, upper: bool) -> CscMatrix<f64> {
    let mut colptr = vec![0];
    let mut rowval = vec![];
    let mut nzval = vec![];
    for c in 0..ncols {
        for (r, row) in rows.iter().enumerate() {
            if upper && r > c {
                break;
            }
            if row[c] != 0.0 {
                rowval.push(r);
                nzval.push(row[c]);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows.len(), ncols, colptr, rowval, nzval)
}

pub(crate) fn check_finite(prob: &MpcProblem) -> Result<(), QpError> {
    let vecs: [(&'static str, &[f64]); 4] = [
        ("position_enu_m", &prob.position_enu_m),
        ("velocity_enu_mps", &prob.velocity_enu_mps),
        ("goal_position_enu_m", &prob.goal_position_enu_m),
        ("goal_velocity_enu_mps", &prob.goal_velocity_enu_mps),
    ];
    for (name, v) in vecs {
        if !v.iter().all(|x| x.is_finite()) {
            return Err(QpError::NonFinite(name));
        }
    }
    if !prob.forces_enu_mps2.iter().flatten().all(|x| x.is_finite()) {
        return Err(QpError::NonFinite("forces_enu_mps2"));
    }
    if let Some(k) = &prob.keep_out
        && !(k
            .centres_enu_m
            .iter()
            .flatten()
            .chain(k.normals_en.iter().flatten())
            .all(|x| x.is_finite())
            && k.radius_m.is_finite())
    {
        return Err(QpError::NonFinite("keep_out"));
    }
    Ok(())
}

pub fn solve_mpc(prob: &MpcProblem) -> Result<MpcSolution, QpError> {
    check_finite(prob)?;
    let h = prob.forces_enu_mps2.len();
    let dt = prob.dt_s;
    // Soft rows per step: 6 box rows, + 1 keep-out row.
    let soft_per_step = 6 + usize::from(prob.keep_out.is_some());
    let n_acc = 3 * h;
    let n = n_acc + soft_per_step * h;
    let mut next_slack = n_acc;
    let idx = |axis: usize, j: usize| axis * h + j;
    let (p0, v0) = (prob.position_enu_m, prob.velocity_enu_mps);
    // dp_k/da_j
    let g = |k: usize, j: usize| if j < k { dt * dt * ((k - j) as f64 - 0.5) } else { 0.0 };
    let c = |k: usize, axis: usize| p0[axis] + k as f64 * dt * v0[axis];

    // Cost: ½xᵀPx + qᵀx = the cost above minus its constant.
    let (we, wt) = (prob.energy_weight, prob.terminal_weight);
    let mut p_dense = vec![vec![0.0; n]; n];
    let mut q = vec![0.0; n];
    for qs in q.iter_mut().skip(n_acc) {
        *qs = prob.soft_weight;
    }
    for axis in 0..3 {
        for i in 0..h {
            for j in 0..h {
                let mut v = wt * (g(h, i) * g(h, j) + dt * dt);
                if i == j {
                    v += we;
                }
                p_dense[idx(axis, i)][idx(axis, j)] = 2.0 * v;
            }
            q[idx(axis, i)] = 2.0
                * (-we * prob.forces_enu_mps2[i][axis]
                    + wt * (g(h, i) * (c(h, axis) - prob.goal_position_enu_m[axis])
                        + dt * (v0[axis] - prob.goal_velocity_enu_mps[axis])));
        }
    }

    // Constraints s = b − A·x ∈ cone: nonnegative rows first, then the 3-D second-order cones.
    let mut a_rows: Vec<Vec<f64>> = vec![];
    let mut b = vec![];
    fn push_row(a_rows: &mut Vec<Vec<f64>>, b: &mut Vec<f64>, row: Vec<f64>, rhs: f64) {
        a_rows.push(row);
        b.push(rhs);
    }
    macro_rules! push {
        ($row:expr, $rhs:expr $(,)?) => {
            push_row(&mut a_rows, &mut b, $row, $rhs)
        };
    }
    let v0h = v0[0].hypot(v0[1]);
    for k in 1..=h {
        // Vertical speed: ±v_U,k ≤ bound.
        let vb = speed_bound(
            prob.max_vertical_speed_mps,
            v0[2].abs(),
            prob.max_vertical_accel_mps2,
            dt,
            k,
        );
        let mut row = vec![0.0; n];
        for j in 0..k {
            row[idx(2, j)] = dt;
        }
        push!(row.clone(), vb - v0[2]);
        push!(row.iter().map(|x| -x).collect(), vb + v0[2]);
        // Flight area (soft: each row with its own slack ≥ 0).
        for axis in 0..3 {
            let (lo, hi) = prob.flight_area.bounds_m(axis);
            let mut row = vec![0.0; n];
            for j in 0..k {
                row[idx(axis, j)] = g(k, j);
            }
            let mut neg: Vec<f64> = row.iter().map(|x| -x).collect();
            row[next_slack] = -1.0;
            push!(row, hi - c(k, axis));
            neg[next_slack + 1] = -1.0;
            push!(neg, c(k, axis) - lo);
            next_slack += 2;
        }
        if let Some(ko) = &prob.keep_out {
            let (cen, nrm) = (ko.centres_enu_m[k - 1], ko.normals_en[k - 1]);
            let mut row = vec![0.0; n];
            for j in 0..k {
                row[idx(0, j)] = -nrm[0] * g(k, j);
                row[idx(1, j)] = -nrm[1] * g(k, j);
            }
            row[next_slack] = -1.0;
            next_slack += 1;
            push!(
                row,
                nrm[0] * (c(k, 0) - cen[0]) + nrm[1] * (c(k, 1) - cen[1]) - ko.radius_m - LIMIT_MARGIN,
            );
        }
    }
    for j in 0..h {
        let mut row = vec![0.0; n];
        row[idx(2, j)] = 1.0;
        push!(row.clone(), prob.max_vertical_accel_mps2 - LIMIT_MARGIN);
        push!(
            row.iter().map(|x| -x).collect(),
            prob.max_vertical_accel_mps2 - LIMIT_MARGIN
        );
    }
    for sl in n_acc..n {
        let mut row = vec![0.0; n];
        row[sl] = -1.0;
        push!(row, 0.0);
    }
    let n_nonneg = b.len();
    for k in 1..=h {
        let vb = speed_bound(
            prob.max_horizontal_speed_mps,
            v0h,
            prob.max_horizontal_accel_mps2,
            dt,
            k,
        );
        push!(vec![0.0; n], vb);
        for axis in 0..2 {
            let mut row = vec![0.0; n];
            for j in 0..k {
                row[idx(axis, j)] = -dt;
            }
            push!(row, v0[axis]);
        }
    }
    for j in 0..h {
        push!(vec![0.0; n], prob.max_horizontal_accel_mps2 - LIMIT_MARGIN);
        for axis in 0..2 {
            let mut row = vec![0.0; n];
            row[idx(axis, j)] = -1.0;
            push!(row, 0.0);
        }
    }
    let mut cones = vec![SupportedConeT::NonnegativeConeT(n_nonneg)];
    cones.extend(std::iter::repeat_n(SupportedConeT::SecondOrderConeT(3), 2 * h));

    let p_csc = to_csc(&p_dense, n, true);
    let a_csc = to_csc(&a_rows, n, false);
    let settings = DefaultSettings::<f64> {
        verbose: false,
        max_iter: 100,
        ..DefaultSettings::default()
    };
    let mut solver =
        DefaultSolver::new(&p_csc, &q, &a_csc, &b, &cones, settings).map_err(|e| QpError::Setup(format!("{e:?}")))?;
    solver.solve();
    let sol = &solver.solution;
    if !matches!(sol.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
        return Err(QpError::NotSolved(format!("{:?}", sol.status)));
    }
    let acc: Vec<[f64; 3]> = (0..h).map(|j| [0, 1, 2].map(|axis| sol.x[idx(axis, j)])).collect();
    if !acc.iter().flatten().all(|x| x.is_finite()) {
        return Err(QpError::NotSolved("non-finite solution".into()));
    }
    finish(prob, acc, sol.iterations, SolverKind::Clarabel)
}

/// Integrate, check the hard limits, and report cost and soft violations.
pub(crate) fn finish(
    prob: &MpcProblem,
    acc: Vec<[f64; 3]>,
    iterations: u32,
    solver: SolverKind,
) -> Result<MpcSolution, QpError> {
    let (positions, velocities) = integrate(prob.dt_s, &prob.position_enu_m, &prob.velocity_enu_mps, &acc);
    verify(prob, &acc, &velocities)?;
    let max_soft_violation_m = soft_violations(prob, &positions).into_iter().fold(0.0, f64::max);
    Ok(MpcSolution {
        cost: plan_cost(prob, &acc),
        accelerations_enu_mps2: acc,
        positions_enu_m: positions,
        velocities_enu_mps: velocities,
        iterations,
        max_soft_violation_m,
        solver,
    })
}

/// The integrated plan against the real hard limits (not the tightened ones): an "almost
/// solved" answer that breaks one is refused rather than flown. Positions are soft: their
/// violation is reported, not refused.
fn verify(prob: &MpcProblem, acc: &[[f64; 3]], vel: &[[f64; 3]]) -> Result<(), QpError> {
    const TOL: f64 = 1e-9;
    let (dt, v0) = (prob.dt_s, prob.velocity_enu_mps);
    for a in acc {
        if a[0].hypot(a[1]) > prob.max_horizontal_accel_mps2 + TOL {
            return Err(QpError::Violation("max_horizontal_accel_mps2"));
        }
        if a[2].abs() > prob.max_vertical_accel_mps2 + TOL {
            return Err(QpError::Violation("max_vertical_accel_mps2"));
        }
    }
    for (k, v) in vel.iter().enumerate().skip(1) {
        let vh = speed_bound(
            prob.max_horizontal_speed_mps,
            v0[0].hypot(v0[1]),
            prob.max_horizontal_accel_mps2,
            dt,
            k,
        );
        if v[0].hypot(v[1]) > vh + LIMIT_MARGIN + TOL {
            return Err(QpError::Violation("max_horizontal_speed_mps"));
        }
        let vz = speed_bound(
            prob.max_vertical_speed_mps,
            v0[2].abs(),
            prob.max_vertical_accel_mps2,
            dt,
            k,
        );
        if v[2].abs() > vz + LIMIT_MARGIN + TOL {
            return Err(QpError::Violation("max_vertical_speed_mps"));
        }
    }
    Ok(())
}
