//! The formation MPC (companion/src/formation): a tiny double-integrator simulation stepping at
//! the planner's dt, applying each plan's first acceleration; soft constraints (the cases the
//! hard QP refused), the fast path against clarabel, the planner's rate and feed-forward.

use std::f64::consts::{PI, TAU};

use aircap_companion::formation::qp::KeepOut;
use aircap_companion::formation::{
    AdmmSettings, AdmmSolver, FlightArea, FormationError, FormationMpcParams, FormationPlan, MpcFormationPlanner,
    MpcProblem, ParamError, PlanInputs, SolverKind, sample_plan, solve_mpc, solve_mpc_fast,
};
use aircap_companion::mission::planner::{Planner, PlannerContext};
use aircap_companion::mission::{PersonSnapshot, VehicleSnapshot};
use aircap_protocol::messages::{FlightMode, MavId, PlannedTrajectory, TrajectoryPoint};
use aircap_protocol::time::Timestamp;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Floating-point slack on the hard limits (the QP already tightens them).
const EPS: f64 = 1e-9;
/// Slack on the soft position-type constraints where they can be kept: the fast path's ADMM
/// tolerance (1e-4) through the horizon.
const SOFT_EPS: f64 = 2e-3;

#[derive(Clone, Copy, Debug)]
struct Body {
    p: [f64; 3],
    v: [f64; 3],
}

impl Body {
    /// Exact double-integrator step with a constant acceleration over dt.
    fn step(&mut self, a: &[f64; 3], dt: f64) {
        for ((p, v), a) in self.p.iter_mut().zip(self.v.iter_mut()).zip(a) {
            *p += dt * *v + 0.5 * dt * dt * a;
            *v += dt * a;
        }
    }
}

fn hnorm(x: &[f64; 3]) -> f64 {
    x[0].hypot(x[1])
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

fn inputs(b: &Body, person: &Body) -> PlanInputs {
    PlanInputs {
        position_enu_m: b.p,
        velocity_enu_mps: b.v,
        yaw_ned_rad: 0.0,
        person_position_enu_m: person.p,
        person_velocity_enu_mps: person.v,
    }
}

/// Asserts the plan's limits: every planned acceleration and velocity (not just the first).
fn assert_plan_within_limits(plan: &FormationPlan, p: &FormationMpcParams, what: &str) {
    let s = &plan.solution;
    for (k, a) in s.accelerations_enu_mps2.iter().enumerate() {
        assert!(
            hnorm(a) <= p.max_horizontal_accel_mps2 + EPS,
            "{what}: |a_h[{k}]| = {}",
            hnorm(a)
        );
        assert!(
            a[2].abs() <= p.max_vertical_accel_mps2 + EPS,
            "{what}: |a_z[{k}]| = {}",
            a[2]
        );
    }
    // v_0 is the measured state; the limits bind from step 1 on.
    for (k, v) in s.velocities_enu_mps.iter().enumerate().skip(1) {
        assert!(
            hnorm(v) <= p.max_horizontal_speed_mps + EPS,
            "{what}: |v_h[{k}]| = {}",
            hnorm(v)
        );
        assert!(
            v[2].abs() <= p.max_vertical_speed_mps + EPS,
            "{what}: |v_z[{k}]| = {}",
            v[2]
        );
    }
    let fa = &p.flight_area;
    let inflated = FlightArea {
        east_min_m: fa.east_min_m - SOFT_EPS,
        east_max_m: fa.east_max_m + SOFT_EPS,
        north_min_m: fa.north_min_m - SOFT_EPS,
        north_max_m: fa.north_max_m + SOFT_EPS,
        up_min_m: fa.up_min_m - SOFT_EPS,
        up_max_m: fa.up_max_m + SOFT_EPS,
    };
    for (k, x) in s.positions_enu_m.iter().enumerate() {
        assert!(
            inflated.contains(x) || k == 0,
            "{what}: p[{k}] = {x:?} outside the flight area"
        );
    }
}

fn trajectory_of(planner: &MpcFormationPlanner, stamp: Timestamp) -> PlannedTrajectory {
    planner
        .planned_trajectory(stamp)
        .expect("a plan after a successful step")
}

// (1) ------------------------------------------------------------------------------------

#[test]
fn single_mav_converges_to_its_slot_within_the_limits() {
    let params = FormationMpcParams::default();
    let mut planner = MpcFormationPlanner::new(params, MavId(1)).unwrap();
    let person = Body {
        p: [0.0, 0.0, 0.0],
        v: [0.0; 3],
    };
    // Goal slot along the current bearing (east): (8, 0, 8). Start 10 m east and 2 m low of it.
    let mut mav = Body {
        p: [18.0, 0.0, 6.0],
        v: [0.0; 3],
    };
    let slot = [8.0, 0.0, 8.0];
    assert!((dist(&mav.p, &slot) - 104f64.sqrt()).abs() < 1e-12);
    let dt = params.dt_s;
    let mut first_within = None;
    for step in 0..400 {
        let plan = planner.plan(&inputs(&mav, &person)).unwrap();
        assert_plan_within_limits(&plan, &params, &format!("step {step}"));
        let a = plan.solution.accelerations_enu_mps2[0];
        mav.step(&a, dt);
        // The flown state, too (it equals the plan's first state: same model).
        assert!(hnorm(&mav.v) <= params.max_horizontal_speed_mps + EPS);
        assert!(mav.v[2].abs() <= params.max_vertical_speed_mps + EPS);
        if first_within.is_none() && dist(&mav.p, &slot) < 0.2 {
            first_within = Some(step as f64 * dt);
        }
    }
    let t = first_within.expect("never came within 0.2 m of the slot");
    // 10 m at ≤ 5 m/s and 2 m at ≤ 0.5 m/s: ≥ 4 s is physics; the bound leaves room for the
    // terminal-cost-only MPC's gentle approach.
    assert!(t < 25.0, "reached the slot after {t} s");
    assert!(dist(&mav.p, &slot) < 0.05, "final error {} m", dist(&mav.p, &slot));
    assert!(
        hnorm(&mav.v) < 0.05 && mav.v[2].abs() < 0.05,
        "still moving: {:?}",
        mav.v
    );
    eprintln!(
        "single MAV: within 0.2 m after {t:.1} s; final error {:.3} m",
        dist(&mav.p, &slot)
    );
}

// (2) ------------------------------------------------------------------------------------

#[test]
fn the_plan_starts_from_the_measured_velocity() {
    let params = FormationMpcParams::default();
    let person = Body {
        p: [0.0; 3],
        v: [0.0; 3],
    };
    // On the slot, but flying north at 4 m/s: the plan must brake from 4 m/s.
    let moving = Body {
        p: [8.0, 0.0, 8.0],
        v: [0.0, 4.0, 0.0],
    };
    let mut planner = MpcFormationPlanner::new(params, MavId(1)).unwrap();
    let plan = planner.plan(&inputs(&moving, &person)).unwrap();
    let s = &plan.solution;
    assert_eq!(s.velocities_enu_mps[0], moving.v);
    let a0 = s.accelerations_enu_mps2[0];
    // v_1 is reachable from v_0 with the allowed acceleration...
    let dv = [0, 1, 2].map(|i| s.velocities_enu_mps[1][i] - moving.v[i]);
    assert!(hnorm(&dv) <= params.max_horizontal_accel_mps2 * params.dt_s + EPS);
    // ...and the plan brakes: the first acceleration opposes the measured velocity, hard.
    assert!(
        a0[1] < -0.9 * params.max_horizontal_accel_mps2,
        "first acceleration {a0:?} does not brake the 4 m/s northward motion"
    );
    assert_plan_within_limits(&plan, &params, "moving start");

    // The reference's defect (v_0 := 0) plans as if at rest: essentially no braking at all.
    let mut at_rest = MpcFormationPlanner::new(params, MavId(1)).unwrap();
    let rest_plan = at_rest.plan(&inputs(&Body { v: [0.0; 3], ..moving }, &person)).unwrap();
    let a0_rest = rest_plan.solution.accelerations_enu_mps2[0];
    assert!(a0_rest[1].abs() < 0.5, "at rest the first acceleration is {a0_rest:?}");
    assert!((a0[1] - a0_rest[1]).abs() > 0.8 * params.max_horizontal_accel_mps2);

    // Faster than the limit (a gust): still a feasible plan that brakes at full acceleration.
    let too_fast = Body {
        v: [0.0, 6.0, 0.0],
        ..moving
    };
    let plan = planner.plan(&inputs(&too_fast, &person)).unwrap();
    let a0 = plan.solution.accelerations_enu_mps2[0];
    assert!(a0[1] < -0.99 * params.max_horizontal_accel_mps2, "{a0:?}");
    // Speed falls at (almost) the full braking rate until it is back under the limit.
    let v = &plan.solution.velocities_enu_mps;
    for k in 1..v.len() {
        assert!(hnorm(&v[k]) <= hnorm(&v[k - 1]) + EPS, "step {k}: {v:?}");
        let allowed = params
            .max_horizontal_speed_mps
            .max(6.0 - 0.99 * params.max_horizontal_accel_mps2 * params.dt_s * k as f64);
        assert!(hnorm(&v[k]) <= allowed + EPS, "step {k}: {:?}", v[k]);
    }
    // 1 m/s over the limit at 2.5 m/s²: back under it after 0.4 s (+ the funnel's margin).
    assert!(hnorm(&v[5]) <= params.max_horizontal_speed_mps + EPS);
}

// (3) + (4) ------------------------------------------------------------------------------

struct FleetRun {
    min_separation_m: f64,
    min_planned_keepout_m: f64,
    final_gaps_deg: Vec<f64>,
}

/// N MAVs around a person walking at constant velocity. Each MAV plans with the others'
/// trajectories from the previous step (stamped then, as the sharing layer would deliver).
fn run_fleet(params: FormationMpcParams, start: &[[f64; 3]], person0: Body, seconds: f64) -> FleetRun {
    let dt = params.dt_s;
    let n = start.len();
    let mut planners: Vec<_> = (0..n)
        .map(|i| MpcFormationPlanner::new(params, MavId(i as u16 + 1)).unwrap())
        .collect();
    let mut mavs: Vec<Body> = start.iter().map(|p| Body { p: *p, v: [0.0; 3] }).collect();
    let mut person = person0;
    let mut shared: Vec<PlannedTrajectory> = vec![];
    let mut min_sep = f64::INFINITY;
    let mut min_keep = f64::INFINITY;
    let steps = (seconds / dt).round() as usize;
    for step in 0..steps {
        let now = Timestamp::from_secs_f64(step as f64 * dt);
        let mut next_shared = vec![];
        let mut accs = vec![];
        for i in 0..n {
            planners[i].set_teammates(&shared, now);
            let plan = planners[i]
                .plan(&inputs(&mavs[i], &person))
                .unwrap_or_else(|e| panic!("mav {i} step {step}: {e}"));
            assert_plan_within_limits(&plan, &params, &format!("mav {i} step {step}"));
            // (4) no planned position enters the person's keep-out (the person's prediction
            // here is exact: constant velocity).
            for (k, x) in plan.solution.positions_enu_m.iter().enumerate() {
                let c = [0, 1, 2].map(|a| person.p[a] + person.v[a] * k as f64 * dt);
                let d = (x[0] - c[0]).hypot(x[1] - c[1]);
                min_keep = min_keep.min(d);
                assert!(
                    d >= params.person_keepout_m - SOFT_EPS,
                    "mav {i} step {step}: planned point {k} at {d} m"
                );
            }
            accs.push(plan.solution.accelerations_enu_mps2[0]);
            next_shared.push(trajectory_of(&planners[i], now));
        }
        for (m, a) in mavs.iter_mut().zip(&accs) {
            m.step(a, dt);
        }
        person.step(&[0.0; 3], dt);
        shared = next_shared;
        if std::env::var("FORMATION_TRACE").is_ok() && step % 20 == 0 {
            let b: Vec<f64> = mavs
                .iter()
                .map(|m| (m.p[1] - person.p[1]).atan2(m.p[0] - person.p[0]).to_degrees())
                .collect();
            let r: Vec<f64> = mavs
                .iter()
                .map(|m| (m.p[1] - person.p[1]).hypot(m.p[0] - person.p[0]))
                .collect();
            let f: Vec<[f64; 3]> = planners
                .iter()
                .map(|pl| pl.last_plan().unwrap().forces_enu_mps2[0])
                .collect();
            eprintln!("t={:.1} bearings {b:?} radii {r:?} f0 {f:?}", step as f64 * dt);
        }
        for i in 0..n {
            for j in i + 1..n {
                min_sep = min_sep.min(dist(&mavs[i].p, &mavs[j].p));
            }
        }
    }
    let mut bearings: Vec<f64> = mavs
        .iter()
        .map(|m| (m.p[1] - person.p[1]).atan2(m.p[0] - person.p[0]))
        .collect();
    bearings.sort_by(f64::total_cmp);
    let gaps = (0..n)
        .map(|i| {
            let next = if i + 1 < n { bearings[i + 1] } else { bearings[0] + TAU };
            (next - bearings[i]).to_degrees()
        })
        .collect();
    FleetRun {
        min_separation_m: min_sep,
        min_planned_keepout_m: min_keep,
        final_gaps_deg: gaps,
    }
}

#[test]
fn three_bunched_mavs_spread_evenly_around_a_walking_person() {
    let params = FormationMpcParams {
        // The person walks 45 m: a larger area than the reference's ±30 m fence.
        flight_area: FlightArea {
            east_min_m: -100.0,
            east_max_m: 100.0,
            north_min_m: -100.0,
            north_max_m: 100.0,
            up_min_m: 2.0,
            up_max_m: 20.0,
        },
        ..FormationMpcParams::default()
    };
    // All three on the north side of the slot circle, 2 m apart.
    let start = [[-22.0, 8.0, 8.0], [-20.0, 8.0, 8.0], [-18.0, 8.0, 8.0]];
    let person = Body {
        p: [-20.0, 0.0, 0.0],
        v: [1.0, 0.0, 0.0],
    };
    let r = run_fleet(params, &start, person, 45.0);
    eprintln!(
        "three MAVs: min separation {:.2} m, min planned keep-out distance {:.2} m, final gaps {:?} deg",
        r.min_separation_m, r.min_planned_keepout_m, r.final_gaps_deg
    );
    for g in &r.final_gaps_deg {
        assert!((g - 120.0).abs() < 1.0, "gaps {:?}", r.final_gaps_deg);
    }
    // Never closer than the neighbour field's inner radius (started at 2 m).
    assert!(
        r.min_separation_m >= params.neighbour_min_m,
        "min separation {}",
        r.min_separation_m
    );
}

#[test]
fn planned_positions_never_enter_the_person_keepout() {
    let params = FormationMpcParams::default();
    let mut planner = MpcFormationPlanner::new(params, MavId(1)).unwrap();
    // Flying at the person at 3.5 m/s from 10 m (stopping distance 2.45 m at 2.5 m/s²: it can
    // stop in time).
    let mut mav = Body {
        p: [10.0, 0.0, 8.0],
        v: [-3.5, 0.0, 0.0],
    };
    let mut person = Body {
        p: [0.0; 3],
        v: [0.0; 3],
    };
    let dt = params.dt_s;
    let mut min_d = f64::INFINITY;
    // (150 steps: the MAV backs off east and stays clear of the flight area's edge at 30 m,
    // where the box and the keep-out would squeeze it.)
    for step in 0..150 {
        // After 6 s (settled at the slot) the person starts walking at the MAV at 1.6 m/s.
        if step == 60 {
            person.v = [1.5, 0.5, 0.0];
        }
        let plan = planner.plan(&inputs(&mav, &person)).unwrap();
        for (k, x) in plan.solution.positions_enu_m.iter().enumerate() {
            let c = [0, 1, 2].map(|a| person.p[a] + person.v[a] * k as f64 * dt);
            let d = (x[0] - c[0]).hypot(x[1] - c[1]);
            assert!(
                d >= params.person_keepout_m - SOFT_EPS,
                "step {step}: planned point {k} at {d} m"
            );
            min_d = min_d.min(d);
        }
        mav.step(&plan.solution.accelerations_enu_mps2[0], dt);
        person.step(&[0.0; 3], dt);
    }
    eprintln!("keep-out: closest planned point {min_d:.4} m from the person");
    // The scenario does press against the keep-out (the constraint is active, not idle).
    assert!(min_d < params.person_keepout_m + 0.05, "closest {min_d}");
    // And it ends up back at the slot distance.
    let d = (mav.p[0] - person.p[0]).hypot(mav.p[1] - person.p[1]);
    assert!((d - params.radius_m).abs() < 0.5, "final distance {d}");
}

// (5) ------------------------------------------------------------------------------------

fn vehicle(p: [f64; 3]) -> VehicleSnapshot {
    VehicleSnapshot {
        position_enu_m: p,
        velocity_enu_mps: [0.0; 3],
        yaw_ned_rad: 0.3,
        armed: true,
        mode: FlightMode::Guided,
        battery_frac: None,
        battery_v: 16.0,
        landed: None,
        custom_mode: 0,
    }
}

#[test]
fn bad_inputs_give_a_typed_error_or_a_safe_hold() {
    let params = FormationMpcParams::default();
    let mut planner = MpcFormationPlanner::new(params, MavId(1)).unwrap();
    let mav = Body {
        p: [12.0, 3.0, 8.0],
        v: [1.0, 0.0, 0.0],
    };
    let nan_person = Body {
        p: [f64::NAN, 0.0, 0.0],
        v: [0.0; 3],
    };
    assert_eq!(
        planner.plan(&inputs(&mav, &nan_person)),
        Err(FormationError::BadInput("person_position_enu_m"))
    );
    assert!(
        planner.planned_trajectory(Timestamp::ZERO).is_none(),
        "no trajectory after a failed step"
    );

    // Through the Planner trait: a hold at the current position, zero velocity, current yaw.
    let v = vehicle(mav.p);
    let person = PersonSnapshot {
        position_enu_m: [f64::NAN, 0.0, 0.0],
        velocity_enu_mps: [0.0; 3],
        last_update: Timestamp::ZERO,
    };
    let ctx = PlannerContext {
        vehicle: &v,
        person: Some(&person),
        person_expected_enu_m: [0.0; 3],
    };
    let hold = planner.desired(&ctx).expect("a hold setpoint");
    assert_eq!(hold.position_enu_m, mav.p);
    assert_eq!(hold.velocity_enu_mps, [0.0; 3]);
    assert_eq!(hold.yaw_ned_rad, 0.3);
    assert!(matches!(planner.last_error(), Some(FormationError::BadInput(_))));

    // NaN person velocity, infinite vehicle velocity.
    let bad_vel = Body {
        p: [0.0; 3],
        v: [0.0, f64::INFINITY, 0.0],
    };
    assert_eq!(
        planner.plan(&inputs(&mav, &bad_vel)),
        Err(FormationError::BadInput("person_velocity_enu_mps"))
    );
    assert_eq!(
        planner.plan(&inputs(&bad_vel, &mav)),
        Err(FormationError::BadInput("velocity_enu_mps"))
    );

    // A vehicle state that is itself not finite: the mission's own hold (None).
    let v = vehicle([f64::NAN, 0.0, 8.0]);
    let ctx = PlannerContext {
        vehicle: &v,
        person: None,
        person_expected_enu_m: [0.0; 3],
    };
    assert_eq!(planner.desired(&ctx), None);

    // No person estimate: plans around where the person is expected.
    let v = vehicle([12.0, 0.0, 8.0]);
    let ctx = PlannerContext {
        vehicle: &v,
        person: None,
        person_expected_enu_m: [0.0; 3],
    };
    let sp = planner.desired(&ctx).unwrap();
    assert!(sp.is_finite());
    assert!(sp.position_enu_m[0] < 12.0, "moves toward the 8 m slot: {sp:?}");
    // Yaw points the camera at the person: atan2(ΔE, ΔN) = atan2(−12, 0) = −π/2 (west).
    assert!((sp.yaw_ned_rad + PI / 2.0).abs() < 1e-12);

    // The daemon's shared handle plans through the same trait.
    let shared = std::sync::Arc::new(std::sync::Mutex::new(
        MpcFormationPlanner::new(params, MavId(1)).unwrap(),
    ));
    let mut as_planner: Box<dyn Planner> = Box::new(shared.clone());
    assert_eq!(as_planner.desired(&ctx), Some(sp));
    assert!(shared.lock().unwrap().planned_trajectory(Timestamp::ZERO).is_some());

    // Teammate trajectories that are not finite, stale, or our own are ignored.
    let pt = |p: [f64; 3]| TrajectoryPoint {
        position_enu_m: p,
        velocity_enu_mps: [0.0; 3],
    };
    let now = Timestamp::from_secs_f64(100.0);
    let trajs = [
        PlannedTrajectory {
            mav: MavId(2),
            stamp: now,
            dt_s: 0.1,
            points: vec![pt([f64::NAN, 0.0, 8.0])],
        },
        PlannedTrajectory {
            mav: MavId(3),
            stamp: Timestamp::from_secs_f64(90.0),
            dt_s: 0.1,
            points: vec![pt([10.0, 0.0, 8.0])],
        },
        PlannedTrajectory {
            mav: MavId(1),
            stamp: now,
            dt_s: 0.1,
            points: vec![pt([10.0, 0.0, 8.0])],
        },
        PlannedTrajectory {
            mav: MavId(4),
            stamp: now,
            dt_s: 0.1,
            points: vec![pt([-10.0, 0.0, 8.0])],
        },
    ];
    planner.set_teammates(&trajs, now);
    assert_eq!(planner.teammates().len(), 1);
    assert_eq!(planner.teammates()[0].mav, 4);
}

#[test]
fn invalid_params_are_rejected_naming_the_field() {
    let d = FormationMpcParams::default();
    assert_eq!(d.validate(), Ok(()));
    let cases: Vec<(FormationMpcParams, ParamError)> = vec![
        (
            FormationMpcParams { dt_s: 0.0, ..d },
            ParamError::NotPositive {
                field: "dt_s",
                value: 0.0,
            },
        ),
        (FormationMpcParams { horizon_steps: 0, ..d }, ParamError::Horizon(0)),
        (
            FormationMpcParams {
                max_horizontal_speed_mps: -1.0,
                ..d
            },
            ParamError::NotPositive {
                field: "max_horizontal_speed_mps",
                value: -1.0,
            },
        ),
        (
            FormationMpcParams {
                neighbour_min_m: 8.0,
                ..d
            },
            ParamError::EmptyRange {
                field: "neighbour_min_m",
                min: 8.0,
                max: 7.0,
            },
        ),
        (
            FormationMpcParams {
                person_keepout_m: 9.0,
                ..d
            },
            ParamError::KeepoutInsideSlot {
                keepout: 9.0,
                radius: 8.0,
            },
        ),
        (
            FormationMpcParams {
                flight_area: FlightArea {
                    up_min_m: 20.0,
                    up_max_m: 2.0,
                    ..FlightArea::default()
                },
                ..d
            },
            ParamError::EmptyRange {
                field: "flight_area.up",
                min: 20.0,
                max: 2.0,
            },
        ),
    ];
    for (p, want) in cases {
        assert_eq!(p.validate(), Err(want.clone()));
        assert_eq!(MpcFormationPlanner::new(p, MavId(1)).err(), Some(want));
    }
    // NaN is not "positive".
    let nan = FormationMpcParams {
        energy_weight: f64::NAN,
        ..d
    };
    assert!(matches!(
        nan.validate(),
        Err(ParamError::NotPositive {
            field: "energy_weight",
            ..
        })
    ));
    assert!(format!("{}", nan.validate().unwrap_err()).contains("energy_weight"));

    // Deserialisation: missing fields take the reference's defaults; unknown ones are refused.
    let p: FormationMpcParams = toml::from_str("horizon_steps = 20\n[flight_area]\nup_max_m = 30.0\n").unwrap();
    assert_eq!(p.horizon_steps, 20);
    assert_eq!(p.flight_area.up_max_m, 30.0);
    assert_eq!(p.flight_area.up_min_m, 2.0);
    assert_eq!(p.terminal_weight, 100.0);
    assert_eq!(p.energy_weight, 10.0);
    assert!(toml::from_str::<FormationMpcParams>("horizon = 20\n").is_err());
}

// (6) ------------------------------------------------------------------------------------

/// Positions and velocities in closed form (the condensed double integrator,
/// p_k = p_0 + k·dt·v_0 + dt²·Σ_{j<k}(k − j − ½)·a_j, v_k = v_0 + dt·Σ_{j<k} a_j), written here
/// independently of the crate's step-by-step integration.
fn closed_form(pr: &MpcProblem, acc: &[[f64; 3]]) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
    let dt = pr.dt_s;
    let (p0, v0) = (pr.position_enu_m, pr.velocity_enu_mps);
    let pos = (0..=acc.len())
        .map(|k| {
            [0, 1, 2].map(|i| {
                p0[i]
                    + k as f64 * dt * v0[i]
                    + dt * dt * (0..k).map(|j| ((k - j) as f64 - 0.5) * acc[j][i]).sum::<f64>()
            })
        })
        .collect();
    let vel = (0..=acc.len())
        .map(|k| [0, 1, 2].map(|i| v0[i] + dt * (0..k).map(|j| acc[j][i]).sum::<f64>()))
        .collect();
    (pos, vel)
}

/// The cost written out independently of the crate: energy + terminal + μ·(soft violations).
fn cost(pr: &MpcProblem, acc: &[[f64; 3]]) -> f64 {
    let (pos, vel) = closed_form(pr, acc);
    let h = acc.len();
    let mut j = 0.0;
    for (a, f) in acc.iter().zip(&pr.forces_enu_mps2) {
        j += pr.energy_weight * (0..3).map(|i| (a[i] - f[i]).powi(2)).sum::<f64>();
    }
    for i in 0..3 {
        j += pr.terminal_weight * (pos[h][i] - pr.goal_position_enu_m[i]).powi(2);
        j += pr.terminal_weight * (vel[h][i] - pr.goal_velocity_enu_mps[i]).powi(2);
    }
    let fa = &pr.flight_area;
    let (lo, hi) = (
        [fa.east_min_m, fa.north_min_m, fa.up_min_m],
        [fa.east_max_m, fa.north_max_m, fa.up_max_m],
    );
    for (k, p) in pos.iter().enumerate().skip(1) {
        for i in 0..3 {
            j += pr.soft_weight * ((p[i] - hi[i]).max(0.0) + (lo[i] - p[i]).max(0.0));
        }
        if let Some(ko) = &pr.keep_out {
            let (c, n) = (ko.centres_enu_m[k - 1], ko.normals_en[k - 1]);
            j += pr.soft_weight * (ko.radius_m - n[0] * (p[0] - c[0]) - n[1] * (p[1] - c[1])).max(0.0);
        }
    }
    j
}

/// The hard limits only (positions are soft: in the cost).
fn feasible(pr: &MpcProblem, acc: &[[f64; 3]]) -> bool {
    let (_, vel) = closed_form(pr, acc);
    let v0h = hnorm(&pr.velocity_enu_mps);
    let funnel = |limit: f64, v0: f64, a: f64, k: usize| limit.max(v0 - 0.99 * a * pr.dt_s * k as f64);
    acc.iter()
        .all(|a| hnorm(a) <= pr.max_horizontal_accel_mps2 + EPS && a[2].abs() <= pr.max_vertical_accel_mps2 + EPS)
        && vel.iter().enumerate().skip(1).all(|(k, v)| {
            hnorm(v) <= funnel(pr.max_horizontal_speed_mps, v0h, pr.max_horizontal_accel_mps2, k) + EPS
                && v[2].abs()
                    <= funnel(
                        pr.max_vertical_speed_mps,
                        pr.velocity_enu_mps[2].abs(),
                        pr.max_vertical_accel_mps2,
                        k,
                    ) + EPS
        })
}

#[test]
fn the_plan_matches_closed_form_dynamics_and_the_reference_is_optimal() {
    let params = FormationMpcParams::default();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut planner = MpcFormationPlanner::new(params, MavId(1)).unwrap();
    // A teammate close by, so that forces are active too.
    let now = Timestamp::from_secs_f64(5.0);
    let teammate = PlannedTrajectory {
        mav: MavId(2),
        stamp: now,
        dt_s: 0.1,
        points: (0..17)
            .map(|k| TrajectoryPoint {
                position_enu_m: [9.0, 3.0 + 0.1 * k as f64, 8.0],
                velocity_enu_mps: [0.0, 1.0, 0.0],
            })
            .collect(),
    };
    planner.set_teammates(&[teammate], now);
    let mut checked = 0;
    for case in 0..20 {
        let mav = Body {
            p: [
                rng.random_range(9.0..20.0),
                rng.random_range(-10.0..10.0),
                rng.random_range(4.0..12.0),
            ],
            v: [
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
                rng.random_range(-0.4..0.4),
            ],
        };
        let person = Body {
            p: [rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0), 0.0],
            v: [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), 0.0],
        };
        let plan = planner.plan(&inputs(&mav, &person)).unwrap();
        let s = &plan.solution;
        let pr = &plan.problem;
        assert_eq!(s.positions_enu_m.len(), params.horizon_steps + 1);
        // The returned trajectory = the closed-form double integrator driven by its
        // accelerations (an independent formula, not the crate's recursion).
        let (pos, vel) = closed_form(pr, &s.accelerations_enu_mps2);
        for k in 0..=params.horizon_steps {
            for i in 0..3 {
                assert!(
                    (s.positions_enu_m[k][i] - pos[k][i]).abs() < 1e-9,
                    "case {case} step {k}"
                );
                assert!(
                    (s.velocities_enu_mps[k][i] - vel[k][i]).abs() < 1e-9,
                    "case {case} step {k}"
                );
            }
        }
        // The setpoint is the plan's state one step ahead; the feed-forward its first input.
        assert_eq!(plan.setpoint.position_enu_m, s.positions_enu_m[1]);
        assert_eq!(plan.setpoint.velocity_enu_mps, s.velocities_enu_mps[1]);
        assert_eq!(plan.feedforward_accel_enu_mps2, s.accelerations_enu_mps2[0]);
        // The reported cost is the true cost.
        let j = cost(pr, &s.accelerations_enu_mps2);
        assert!(
            (j - s.cost).abs() <= 1e-9 * j.max(1.0),
            "case {case}: {j} vs {}",
            s.cost
        );
        // The reference (clarabel) is optimal: no feasible random perturbation does better.
        let reference = solve_mpc(pr).unwrap();
        let jr = cost(pr, &reference.accelerations_enu_mps2);
        assert!(feasible(pr, &reference.accelerations_enu_mps2), "case {case}");
        // Feasible directions: toward another feasible plan b (the hard set is convex, so
        // (1 − t)·a* + t·b stays feasible); b = a small random plan, feasible since |v_0| is
        // within the limits here.
        for _ in 0..200 {
            let b: Vec<[f64; 3]> = (0..params.horizon_steps)
                .map(|_| [0, 1, 2].map(|_| rng.random_range(-0.3..0.3)))
                .collect();
            let t = 10f64.powf(rng.random_range(-4.0..-1.0));
            let acc: Vec<[f64; 3]> = reference
                .accelerations_enu_mps2
                .iter()
                .zip(&b)
                .map(|(a, b)| [0, 1, 2].map(|i| (1.0 - t) * a[i] + t * b[i]))
                .collect();
            if feasible(pr, &acc) {
                checked += 1;
                let jp = cost(pr, &acc);
                assert!(
                    jp >= jr - 1e-6 * jr.max(1.0),
                    "case {case}: perturbed cost {jp} < optimum {jr}"
                );
            }
        }
        // And the fast path's plan is as good, up to its tolerance.
        assert!(
            j <= jr * (1.0 + 1e-3) + 1e-3,
            "case {case}: fast path cost {j}, reference {jr}"
        );
    }
    assert!(checked > 200, "only {checked} feasible perturbations checked");
}

// (7) soft constraints: the cases the hard QP refused ---------------------------------------

/// A problem as the planner builds it, with a keep-out round a person at `person` (standing)
/// whose normals point at the MAV's constant-velocity prediction.
fn problem(p0: [f64; 3], v0: [f64; 3], person: [f64; 3], goal: [f64; 3], params: &FormationMpcParams) -> MpcProblem {
    let h = params.horizon_steps;
    let dt = params.dt_s;
    let normals = (1..=h)
        .map(|k| {
            let d = [
                p0[0] + v0[0] * dt * k as f64 - person[0],
                p0[1] + v0[1] * dt * k as f64 - person[1],
            ];
            let n = d[0].hypot(d[1]).max(1e-9);
            [d[0] / n, d[1] / n]
        })
        .collect();
    MpcProblem {
        dt_s: dt,
        position_enu_m: p0,
        velocity_enu_mps: v0,
        forces_enu_mps2: vec![[0.0; 3]; h],
        goal_position_enu_m: goal,
        goal_velocity_enu_mps: [0.0; 3],
        energy_weight: params.energy_weight,
        terminal_weight: params.terminal_weight,
        max_horizontal_speed_mps: params.max_horizontal_speed_mps,
        max_vertical_speed_mps: params.max_vertical_speed_mps,
        max_horizontal_accel_mps2: params.max_horizontal_accel_mps2,
        max_vertical_accel_mps2: params.max_vertical_accel_mps2,
        flight_area: params.flight_area,
        keep_out: Some(KeepOut {
            centres_enu_m: vec![person; h],
            normals_en: normals,
            radius_m: params.person_keepout_m,
        }),
        soft_weight: params.soft_constraint_weight,
    }
}

fn hard_limits_hold(pr: &MpcProblem, acc: &[[f64; 3]], what: &str) {
    assert!(feasible(pr, acc), "{what}: a hard limit is broken");
}

#[test]
fn cases_the_hard_qp_refused_are_planned_with_minimal_violation() {
    let params = FormationMpcParams::default();
    let ko = params.person_keepout_m;
    // (a) 0.1 m outside the keep-out, flying straight at the person at 3 m/s: at 2.5 m/s² it
    //     needs 1.8 m to stop, so every hard plan was infeasible from step 1.
    let a = problem([7.1, 0.0, 8.0], [-3.0, 0.0, 0.0], [0.0; 3], [8.0, 0.0, 8.0], &params);
    // (b) inside the keep-out (the person estimate jumped 1.5 m toward the MAV).
    let b = problem([5.5, 0.0, 8.0], [0.0; 3], [0.0; 3], [8.0, 0.0, 8.0], &params);
    // (c) 10 m outside the flight area (blown out, or the box edited): was refused outright.
    let c = problem([40.0, 0.0, 8.0], [0.0; 3], [20.0, 0.0, 0.0], [28.0, 0.0, 8.0], &params);
    // (d) 0.5 m from the box edge at 4 m/s outward: cannot stop inside.
    let d = problem(
        [29.5, 0.0, 8.0],
        [4.0, 0.0, 0.0],
        [20.0, 0.0, 0.0],
        [28.0, 0.0, 8.0],
        &params,
    );
    for (name, pr) in [("a", &a), ("b", &b), ("c", &c), ("d", &d)] {
        for (solver, sol) in [
            ("clarabel", solve_mpc(pr).unwrap()),
            (
                "fast path",
                solve_mpc_fast(pr, &mut AdmmSolver::new(AdmmSettings::default())).unwrap(),
            ),
        ] {
            let what = format!("case {name} ({solver})");
            hard_limits_hold(pr, &sol.accelerations_enu_mps2, &what);
            assert!(
                sol.max_soft_violation_m > 0.0,
                "{what}: the case must be one that needs slack"
            );
            let last = sol.positions_enu_m.last().unwrap();
            eprintln!(
                "{what}: max violation {:.3} m, last planned point {last:?}, first acceleration {:?}",
                sol.max_soft_violation_m, sol.accelerations_enu_mps2[0]
            );
            match name {
                "a" => {
                    // Brakes at the full limit and the violation is only what braking cannot avoid:
                    // (3 m/s)²/(2·2.5 m/s²) = 1.8 m of stopping distance from 7.1 m → ≤ 1.7 m in.
                    assert!(sol.accelerations_enu_mps2[0][0] > 0.99 * params.max_horizontal_accel_mps2 - 1e-3);
                    assert!(sol.max_soft_violation_m < 1.8, "{what}");
                    // Stopped 1.8 m in after 1.2 s, it is on its way out at the horizon's end.
                    let v_end = sol.velocities_enu_mps.last().unwrap();
                    assert!(v_end[0] > 0.5, "{what}: heading back out ({v_end:?})");
                    let _ = last;
                }
                "b" => {
                    assert!(sol.accelerations_enu_mps2[0][0] > 0.0, "{what}: pushes out");
                    assert!(sol.max_soft_violation_m <= ko - 5.5 + SOFT_EPS, "{what}");
                }
                "c" => {
                    assert!(last[0] < 40.0 - 3.0, "{what}: returns toward the box");
                    assert!(sol.max_soft_violation_m <= 10.0 + SOFT_EPS, "{what}");
                }
                _ => {
                    assert!(sol.accelerations_enu_mps2[0][0] < -0.99 * params.max_horizontal_accel_mps2 + 1e-3);
                    // 0.5 m left, (4 m/s)²/(2·2.5) = 3.2 m to stop: ≤ 2.7 m out, and back.
                    assert!(sol.max_soft_violation_m < 2.75, "{what}");
                }
            }
        }
    }
    // Through the planner: from 10 m outside the box, flown back inside.
    let mut planner = MpcFormationPlanner::new(params, MavId(1)).unwrap();
    let mut mav = Body {
        p: [40.0, 0.0, 8.0],
        v: [0.0; 3],
    };
    let person = Body {
        p: [22.0, 0.0, 0.0],
        v: [0.0; 3],
    };
    for _ in 0..100 {
        let plan = planner
            .plan(&inputs(&mav, &person))
            .expect("a MAV outside the box is planned back in");
        mav.step(&plan.solution.accelerations_enu_mps2[0], params.dt_s);
    }
    assert!(
        params.flight_area.contains(&mav.p),
        "after 10 s still outside: {:?}",
        mav.p
    );
}

// (8) the fast path against the reference -------------------------------------------------------

#[test]
fn fast_path_matches_clarabel() {
    let params = FormationMpcParams::default();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (mut worst_a, mut worst_p, mut worst_cost, mut fallbacks) = (0.0f64, 0.0f64, 0.0f64, 0);
    let n = 100;
    for case in 0..n {
        let person = [rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0), 0.0];
        // Anywhere from inside the keep-out to outside the box, at any speed within the limit.
        let r = rng.random_range(3.0..20.0);
        let b: f64 = rng.random_range(0.0..TAU);
        let p0 = [
            person[0] + r * b.cos(),
            person[1] + r * b.sin(),
            rng.random_range(1.0..14.0),
        ];
        let sp: f64 = rng.random_range(0.0..4.9);
        let dir: f64 = rng.random_range(0.0..TAU);
        let v0 = [sp * dir.cos(), sp * dir.sin(), rng.random_range(-0.45..0.45)];
        let gb: f64 = b + rng.random_range(-1.0..1.0);
        let goal = [person[0] + 8.0 * gb.cos(), person[1] + 8.0 * gb.sin(), 8.0];
        let mut pr = problem(p0, v0, person, goal, &params);
        pr.forces_enu_mps2 = (0..params.horizon_steps)
            .map(|_| {
                [
                    rng.random_range(-2.0..2.0),
                    rng.random_range(-2.0..2.0),
                    rng.random_range(-0.5..0.5),
                ]
            })
            .collect();
        let reference = solve_mpc(&pr).unwrap();
        let fast = solve_mpc_fast(&pr, &mut AdmmSolver::new(AdmmSettings::default())).unwrap();
        if fast.solver == SolverKind::Clarabel {
            fallbacks += 1;
            continue;
        }
        hard_limits_hold(&pr, &fast.accelerations_enu_mps2, &format!("case {case}"));
        for k in 0..params.horizon_steps {
            for i in 0..3 {
                worst_a =
                    worst_a.max((fast.accelerations_enu_mps2[k][i] - reference.accelerations_enu_mps2[k][i]).abs());
            }
        }
        for k in 0..=params.horizon_steps {
            worst_p = worst_p.max(dist(&fast.positions_enu_m[k], &reference.positions_enu_m[k]));
        }
        worst_cost = worst_cost.max((fast.cost - reference.cost) / reference.cost.max(1.0));
    }
    eprintln!(
        "fast path vs clarabel over {n} problems: max |Δa| {worst_a:.2e} m/s², max |Δp| {worst_p:.2e} m, max relative cost excess {worst_cost:.2e}, {fallbacks} fallbacks"
    );
    // The stated tolerance of the fast path (docs/formation.md).
    assert!(worst_a <= 0.05, "accelerations differ by {worst_a} m/s²");
    assert!(worst_p <= 0.02, "positions differ by {worst_p} m");
    assert!(worst_cost <= 5e-3, "cost excess {worst_cost}");
    assert!(fallbacks <= n / 20, "{fallbacks} of {n} fell back to clarabel");
}

// (9) rate: one solve per dt, the plan sampled in between ---------------------------------------

#[test]
fn the_planner_solves_once_per_dt_and_samples_its_plan_in_between() {
    let params = FormationMpcParams::default();
    let mut planner = MpcFormationPlanner::new(params, MavId(1)).unwrap();
    let mut v = vehicle([14.0, 3.0, 7.0]);
    let person = PersonSnapshot {
        position_enu_m: [0.0; 3],
        velocity_enu_mps: [0.5, 0.0, 0.0],
        last_update: Timestamp::ZERO,
    };
    let t0 = 100.0;
    let control_dt = 0.05;
    for tick in 0..40 {
        let now = Timestamp::from_secs_f64(t0 + tick as f64 * control_dt);
        planner.set_teammates(&[], now);
        let solves_before = planner.stats().solves;
        let sp = planner
            .desired(&PlannerContext {
                vehicle: &v,
                person: Some(&person),
                person_expected_enu_m: [0.0; 3],
            })
            .unwrap();
        let solved = planner.stats().solves > solves_before;
        // 20 Hz control, dt = 0.1 s: a solve on every second tick, none in between.
        assert_eq!(solved, tick % 2 == 0, "tick {tick}");
        let plan = planner.last_plan().unwrap();
        let t_plan = plan.planned_at.unwrap();
        let e = now.seconds_since(t_plan);
        let (p, vel, _) = sample_plan(&plan.solution, params.dt_s, e + params.dt_s);
        for i in 0..3 {
            assert!((sp.position_enu_m[i] - p[i]).abs() < 1e-9, "tick {tick}");
            assert!((sp.velocity_enu_mps[i] - vel[i]).abs() < 1e-9, "tick {tick}");
        }
        let (_, _, ff) = sample_plan(&plan.solution, params.dt_s, e);
        assert_eq!(planner.feedforward_accel_enu_mps2(), ff, "tick {tick}");
        // The shared trajectory is stamped with the plan's start, not with this tick.
        assert_eq!(planner.planned_trajectory(now).unwrap().stamp, t_plan);
        // The vehicle flies the plan exactly (sampled at the control rate).
        let (pn, vn, _) = sample_plan(&plan.solution, params.dt_s, e + control_dt);
        v.position_enu_m = pn;
        v.velocity_enu_mps = vn;
    }
    assert_eq!(planner.stats().solves, 20);
    assert_eq!(planner.stats().failures, 0);
}

// (10) MPC limits against the safety layer's ---------------------------------------------------

#[test]
fn mpc_limits_beyond_the_safety_layer_are_refused() {
    use aircap_companion::config::{GeofenceConfig, LimitsConfig};
    use aircap_companion::safety::Limits;
    let limits = Limits::from_config(&LimitsConfig {
        geofence: GeofenceConfig::Cylinder { radius_m: 40.0 },
        min_altitude_m: 2.0,
        max_altitude_m: 20.0,
        max_horizontal_speed_mps: 5.0,
        max_vertical_speed_mps: 1.0,
        max_acceleration_mps2: 3.0,
        min_separation_m: 3.0,
        teammate_stale_s: 2.0,
        plan_stale_s: 1.0,
        teammate_max_speed_mps: 13.0,
    });
    let d = FormationMpcParams {
        flight_area: FlightArea {
            east_min_m: -28.0,
            east_max_m: 28.0,
            north_min_m: -28.0,
            north_max_m: 28.0,
            up_min_m: 2.0,
            up_max_m: 20.0,
        },
        ..FormationMpcParams::default()
    };
    assert_eq!(d.check_within_safety(&limits), Ok(()));
    let field_of = |p: FormationMpcParams| match p.check_within_safety(&limits) {
        Err(ParamError::ExceedsSafety { field, .. }) => field,
        other => panic!("expected a refusal, got {other:?}"),
    };
    // The reference's 5 m/s² horizontal / 11 m/s² vertical: beyond the 3 m/s² the safety allows.
    assert_eq!(
        field_of(FormationMpcParams {
            max_horizontal_accel_mps2: 5.0,
            max_vertical_accel_mps2: 11.0,
            ..d
        }),
        "max_horizontal_accel_mps2"
    );
    assert_eq!(
        field_of(FormationMpcParams {
            max_horizontal_speed_mps: 6.0,
            ..d
        }),
        "max_horizontal_speed_mps"
    );
    assert_eq!(
        field_of(FormationMpcParams {
            max_vertical_speed_mps: 1.5,
            ..d
        }),
        "max_vertical_speed_mps"
    );
    // A ±40 m box in a 40 m cylinder: its corners are 56.6 m out.
    let wide = FlightArea {
        east_min_m: -40.0,
        east_max_m: 40.0,
        north_min_m: -40.0,
        north_max_m: 40.0,
        ..d.flight_area
    };
    assert_eq!(
        field_of(FormationMpcParams { flight_area: wide, ..d }),
        "flight_area (farthest corner)"
    );
    let low = FlightArea {
        up_min_m: 1.0,
        ..d.flight_area
    };
    assert_eq!(
        field_of(FormationMpcParams { flight_area: low, ..d }),
        "flight_area.up_min_m"
    );
    let msg = FormationMpcParams {
        max_horizontal_speed_mps: 6.0,
        ..d
    }
    .check_within_safety(&limits)
    .unwrap_err()
    .to_string();
    assert!(
        msg.contains("max_horizontal_speed_mps") && msg.contains("limits.max_horizontal_speed_mps"),
        "{msg}"
    );
}

/// (11) The circle grows with N so that neighbouring slots lie beyond the teammate field
/// (`neighbour_max_m` + the 1 m margin for its dilation): 8 MAVs on the fixed 8 m circle were
/// 6.1 m apart, inside each other's 7 m field (docs/formation.md, "Sweep").
#[test]
fn the_circle_grows_so_that_neighbouring_slots_are_apart() {
    let p = FormationMpcParams::default();
    for n in [1, 2, 3, 4, 5, 6] {
        let r = p.formation_radius_m(n);
        assert!(
            (r - p.radius_m).abs() < 1e-9,
            "{n} MAVs fit the configured circle: {r} m"
        );
    }
    for n in 2..=16 {
        let r = p.formation_radius_m(n);
        let chord_m = 2.0 * r * (std::f64::consts::PI / n as f64).sin();
        assert!(
            r >= p.radius_m && chord_m >= p.neighbour_max_m + 1.0 - 1e-9,
            "{n} MAVs: r {r} m, chord {chord_m} m"
        );
    }
    let r8 = p.formation_radius_m(8);
    assert!(
        (r8 - 4.0 / (std::f64::consts::PI / 8.0).sin()).abs() < 1e-9,
        "8 MAVs: {r8} m"
    );
}

/// (12) A teammate whose plan stops (link or companion lost) keeps its place: the circle keeps
/// the fleet's size and the neighbours are not spaced into its slot (review s6, M1/m6); a
/// teammate that left on purpose (`forget_teammate`) is spaced without.
#[test]
fn a_lost_plan_does_not_re_space_the_formation() {
    let p = FormationMpcParams::default();
    let r8 = p.formation_radius_m(8);
    let on_circle = |b: f64| [r8 * b.cos(), r8 * b.sin(), 8.0];
    let plan_of = |mav: u16, stamp: Timestamp| PlannedTrajectory {
        mav: MavId(mav),
        stamp,
        dt_s: p.dt_s,
        points: vec![TrajectoryPoint {
            position_enu_m: on_circle((mav - 1) as f64 * TAU / 8.0),
            velocity_enu_mps: [0.0; 3],
        }],
    };
    let person = Body {
        p: [0.0; 3],
        v: [0.0; 3],
    };
    let own = Body {
        p: on_circle(0.0),
        v: [0.0; 3],
    };
    let mut planner = MpcFormationPlanner::new(p, MavId(1)).unwrap();
    let goal_of = |planner: &mut MpcFormationPlanner, now: Timestamp, mates: &[u16]| {
        let plans: Vec<PlannedTrajectory> = mates.iter().map(|&m| plan_of(m, now)).collect();
        planner.set_teammates(&plans, now);
        let g = planner.plan(&inputs(&own, &person)).unwrap().goal;
        (g.position_enu_m[0].hypot(g.position_enu_m[1]), g.bearing_rad)
    };
    let t0 = Timestamp::from_secs_f64(100.0);
    let (r, b) = goal_of(&mut planner, t0, &[2, 3, 4, 5, 6, 7, 8]);
    assert!(
        (r - r8).abs() < 1e-9 && b.abs() < 1e-9,
        "full fleet: r {r} m, bearing {b} rad"
    );
    // MAV 2, the neighbour ahead (45°), falls silent: its plan goes stale, then is gone.
    let t1 = t0.plus_secs(p.teammate_stale_s + 1.0);
    let (r, b) = goal_of(&mut planner, t1, &[3, 4, 5, 6, 7, 8]);
    assert_eq!(planner.formation_size(), 8);
    assert!(
        (r - r8).abs() < 1e-9 && b.abs() < 1e-6,
        "MAV 2 silent: the slot moved to r {r} m (8 MAVs: {r8} m), bearing {b} rad (was 0)"
    );
    // MAV 2 landed (the daemon saw it disarmed): 7 MAVs re-space.
    planner.forget_teammate(MavId(2));
    assert_eq!(planner.formation_size(), 7);
    let (r, b) = goal_of(&mut planner, t1.plus_secs(0.1), &[3, 4, 5, 6, 7, 8]);
    assert!(
        (r - p.formation_radius_m(7)).abs() < 1e-9 && b > 0.01,
        "MAV 2 gone: r {r} m, bearing {b} rad (toward the free slot)"
    );
}
