//! Formation MPC step cost: `cargo bench -p aircap-companion --bench formation_mpc`.
//! H = 16 (the default), three teammates' trajectories (one inside the avoidance field), the
//! person walking; the MAV flies each plan's first step, so the warm start sees what it sees in
//! flight. Reports median / p90 / p99 per call of: one planner step (goal + forces + fast-path
//! QP, warm), the fast path alone cold, and the clarabel reference. (A plain binary like the
//! crate's other benches: criterion is not a dependency of this crate.)

use std::hint::black_box;
use std::time::Instant;

use aircap_companion::formation::{
    AdmmSettings, AdmmSolver, ForceInputs, FormationMpcParams, MpcFormationPlanner, PlanInputs, SolverKind,
    TeammatePath, external_forces, solve_mpc, solve_mpc_fast,
};
use aircap_protocol::messages::{MavId, PlannedTrajectory, TrajectoryPoint};
use aircap_protocol::time::Timestamp;

fn stats(label: &str, mut samples_s: Vec<f64>) {
    samples_s.sort_by(f64::total_cmp);
    let q = |f: f64| samples_s[((samples_s.len() - 1) as f64 * f).round() as usize] * 1e6;
    println!(
        "{label}: median {:.1} µs, p90 {:.1} µs, p99 {:.1} µs, min {:.1} µs ({} calls)",
        q(0.5),
        q(0.9),
        q(0.99),
        q(0.0),
        samples_s.len()
    );
}

fn teammate(mav: u16, start: [f64; 3], v: [f64; 3], now: Timestamp) -> PlannedTrajectory {
    PlannedTrajectory {
        mav: MavId(mav),
        stamp: now.plus_secs(-0.1),
        dt_s: 0.1,
        points: (0..17)
            .map(|k| TrajectoryPoint {
                position_enu_m: [0, 1, 2].map(|a| start[a] + v[a] * 0.1 * k as f64),
                velocity_enu_mps: v,
            })
            .collect(),
    }
}

fn main() {
    let params = FormationMpcParams::default();
    assert_eq!(params.horizon_steps, 16);
    let mut planner = MpcFormationPlanner::new(params, MavId(1)).expect("params");
    let n = 2000;
    let dt = params.dt_s;
    let (mut p, mut v) = ([9.0, 1.0, 7.5], [0.8, -0.3, 0.1]);
    let mut step = vec![];
    let mut iters = vec![];
    let mut fallbacks = 0;
    for i in 0..n + 100 {
        let t = i as f64 * dt;
        let now = Timestamp::from_secs_f64(1_765_000_000.0 + t);
        // The person walks a slow circle; the teammates sit round it, one close to this MAV.
        let person = [3.0 * (0.05 * t).cos(), 3.0 * (0.05 * t).sin(), 0.0];
        let pv = [-0.15 * (0.05 * t).sin(), 0.15 * (0.05 * t).cos(), 0.0];
        planner.set_teammates(
            &[
                teammate(2, [p[0] - 3.0, p[1] + 3.5, 8.0], pv, now),
                teammate(3, [person[0] - 7.0, person[1] - 3.0, 8.0], pv, now),
                teammate(4, [person[0], person[1] + 8.0, 8.0], pv, now),
            ],
            now,
        );
        let inputs = PlanInputs {
            position_enu_m: p,
            velocity_enu_mps: v,
            yaw_ned_rad: 0.0,
            person_position_enu_m: person,
            person_velocity_enu_mps: pv,
        };
        let t0 = Instant::now();
        let plan = planner.plan(black_box(&inputs)).expect("plan");
        let el = t0.elapsed().as_secs_f64();
        if i >= 100 {
            step.push(el);
            iters.push(plan.solution.iterations);
            fallbacks += usize::from(plan.solution.solver == SolverKind::Clarabel);
        }
        p = plan.solution.positions_enu_m[1];
        v = plan.solution.velocities_enu_mps[1];
    }
    stats(
        "planner step (goal + forces + fast-path QP, warm, H = 16, 3 teammates)",
        step,
    );
    iters.sort();
    println!(
        "fast-path iterations: median {}, p99 {}, max {}; clarabel fallbacks {fallbacks} of {n}",
        iters[iters.len() / 2],
        iters[iters.len() * 99 / 100],
        iters[iters.len() - 1]
    );

    let plan = planner.last_plan().expect("plan").clone();
    let own: Vec<[f64; 3]> = plan.solution.positions_enu_m[..16].to_vec();
    let person: Vec<[f64; 3]> = (0..16).map(|k| [0.05 * k as f64, 0.02 * k as f64, 0.0]).collect();
    let mates: Vec<TeammatePath> = planner.teammates().to_vec();
    let mut forces = vec![];
    for _ in 0..n {
        let t = Instant::now();
        black_box(external_forces(&ForceInputs {
            params: &params,
            own_mav: 1,
            own_positions_enu_m: black_box(&own),
            person_positions_enu_m: &person,
            teammates: &mates,
            self_uncertainty_m: 0.3,
        }));
        forces.push(t.elapsed().as_secs_f64());
    }
    stats("forces only", forces);
    let mut cold = vec![];
    for _ in 0..n / 4 {
        let mut solver = AdmmSolver::new(AdmmSettings::default());
        let t = Instant::now();
        black_box(solve_mpc_fast(black_box(&plan.problem), &mut solver).expect("qp"));
        cold.push(t.elapsed().as_secs_f64());
    }
    stats("fast-path QP alone, cold start", cold);
    let mut qp = vec![];
    for _ in 0..n / 4 {
        let t = Instant::now();
        black_box(solve_mpc(black_box(&plan.problem)).expect("qp"));
        qp.push(t.elapsed().as_secs_f64());
    }
    stats(
        "clarabel reference (dense build + solve, 48 accelerations + 112 slacks)",
        qp,
    );
}
