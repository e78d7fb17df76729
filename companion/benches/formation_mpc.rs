//! Formation MPC step cost: `cargo bench -p aircap-companion --bench formation_mpc`.
//! One planner step (goal + forces + condensed QP with clarabel, 45 variables) with two
//! teammates' trajectories, one of them close enough for the avoidance field to be active;
//! also the forces alone and the QP alone. Prints the median and p90 per call. (A plain
//! binary like the crate's other benches: criterion is not a dependency of this crate.)

use std::hint::black_box;
use std::time::Instant;

use aircap_companion::formation::{
    ForceInputs, FormationMpcParams, MpcFormationPlanner, PlanInputs, TeammatePath, external_forces, solve_mpc,
};
use aircap_protocol::messages::{MavId, PlannedTrajectory, TrajectoryPoint};
use aircap_protocol::time::Timestamp;

fn stats(label: &str, mut samples_s: Vec<f64>) {
    samples_s.sort_by(f64::total_cmp);
    let q = |f: f64| samples_s[((samples_s.len() - 1) as f64 * f).round() as usize] * 1e6;
    println!(
        "{label}: median {:.1} µs, p90 {:.1} µs, min {:.1} µs ({} calls)",
        q(0.5),
        q(0.9),
        q(0.0),
        samples_s.len()
    );
}

fn teammate(mav: u16, start: [f64; 3], v: [f64; 3], now: Timestamp) -> PlannedTrajectory {
    PlannedTrajectory {
        mav: MavId(mav),
        stamp: now.plus_secs(-0.1),
        dt_s: 0.1,
        points: (0..16)
            .map(|k| TrajectoryPoint {
                position_enu_m: [0, 1, 2].map(|a| start[a] + v[a] * 0.1 * k as f64),
                velocity_enu_mps: v,
            })
            .collect(),
    }
}

fn main() {
    let params = FormationMpcParams::default();
    let now = Timestamp::from_secs_f64(1_765_000_000.0);
    let mut planner = MpcFormationPlanner::new(params, MavId(1)).expect("params");
    planner.set_teammates(
        &[
            teammate(2, [6.0, 5.0, 8.0], [0.5, 0.5, 0.0], now),
            teammate(3, [-7.0, -3.0, 8.0], [0.5, 0.0, 0.0], now),
        ],
        now,
    );
    let inputs = |i: usize| {
        let s = (i % 100) as f64 * 0.01;
        PlanInputs {
            position_enu_m: [9.0 + s, 1.0 - s, 7.5],
            velocity_enu_mps: [0.8, -0.3, 0.1],
            yaw_ned_rad: 0.0,
            person_position_enu_m: [0.0, 0.0, 0.0],
            person_velocity_enu_mps: [0.5, 0.2, 0.0],
        }
    };
    let n = 2000;
    let mut step = vec![];
    let mut iters = vec![];
    for i in 0..n + 100 {
        let t = Instant::now();
        let plan = planner.plan(black_box(&inputs(i))).expect("plan");
        let el = t.elapsed().as_secs_f64();
        if i >= 100 {
            step.push(el);
            iters.push(plan.solution.iterations);
        }
    }
    stats("planner step (goal + forces + QP)", step);
    iters.sort();
    println!(
        "QP iterations: median {}, max {}",
        iters[iters.len() / 2],
        iters[iters.len() - 1]
    );

    let plan = planner.plan(&inputs(0)).expect("plan");
    let own: Vec<[f64; 3]> = plan.solution.positions_enu_m[..15].to_vec();
    let person: Vec<[f64; 3]> = (0..15).map(|k| [0.05 * k as f64, 0.02 * k as f64, 0.0]).collect();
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
    let mut qp = vec![];
    for _ in 0..n {
        let t = Instant::now();
        black_box(solve_mpc(black_box(&plan.problem)).expect("qp"));
        qp.push(t.elapsed().as_secs_f64());
    }
    stats("QP only (build + clarabel solve)", qp);
}
