//! The formation MPC (companion/src/formation) in closed loop: a tiny double-integrator
//! simulation stepping at the planner's dt, applying each plan's first acceleration.

use std::f64::consts::{PI, TAU};

use aircap_companion::formation::qp::integrate;
use aircap_companion::formation::{
    FlightArea, FormationError, FormationMpcParams, FormationPlan, MpcFormationPlanner, ParamError, PlanInputs, QpError,
};
use aircap_companion::mission::planner::{Planner, PlannerContext};
use aircap_companion::mission::{PersonSnapshot, VehicleSnapshot};
use aircap_protocol::messages::{FlightMode, MavId, PlannedTrajectory, TrajectoryPoint};
use aircap_protocol::time::Timestamp;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Floating-point slack on the limits (the QP already tightens them by 1e-6).
const EPS: f64 = 1e-9;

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
    for (k, x) in s.positions_enu_m.iter().enumerate() {
        assert!(
            p.flight_area.contains(x) || k == 0,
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
        a0[1] < -3.0,
        "first acceleration {a0:?} does not brake the 4 m/s northward motion"
    );
    assert_plan_within_limits(&plan, &params, "moving start");

    // The reference's defect (v_0 := 0) plans as if at rest: essentially no braking at all.
    let mut at_rest = MpcFormationPlanner::new(params, MavId(1)).unwrap();
    let rest_plan = at_rest.plan(&inputs(&Body { v: [0.0; 3], ..moving }, &person)).unwrap();
    let a0_rest = rest_plan.solution.accelerations_enu_mps2[0];
    assert!(a0_rest[1].abs() < 0.5, "at rest the first acceleration is {a0_rest:?}");
    assert!((a0[1] - a0_rest[1]).abs() > 2.5);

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
            .max(6.0 - 0.999 * params.max_horizontal_accel_mps2 * params.dt_s * k as f64);
        assert!(hnorm(&v[k]) <= allowed + EPS, "step {k}: {:?}", v[k]);
    }
    assert!(hnorm(&v[3]) <= params.max_horizontal_speed_mps + EPS);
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
                    d >= params.person_keepout_m - EPS,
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
    // Flying at the person at 4 m/s from 10 m (stopping distance 1.6 m: it can stop in time).
    let mut mav = Body {
        p: [10.0, 0.0, 8.0],
        v: [-4.0, 0.0, 0.0],
    };
    let mut person = Body {
        p: [0.0; 3],
        v: [0.0; 3],
    };
    let dt = params.dt_s;
    let mut min_d = f64::INFINITY;
    for step in 0..150 {
        // After 3 s the person starts walking at the MAV at 1.5 m/s.
        if step == 30 {
            person.v = [1.5, 0.5, 0.0];
        }
        let plan = planner.plan(&inputs(&mav, &person)).unwrap();
        for (k, x) in plan.solution.positions_enu_m.iter().enumerate() {
            let c = [0, 1, 2].map(|a| person.p[a] + person.v[a] * k as f64 * dt);
            let d = (x[0] - c[0]).hypot(x[1] - c[1]);
            assert!(
                d >= params.person_keepout_m - EPS,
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

    // Outside the flight area: the QP cannot satisfy the box; typed error and a hold.
    let outside = Body {
        p: [40.0, 0.0, 8.0],
        v: [0.0; 3],
    };
    let still = Body {
        p: [30.0, 0.0, 0.0],
        v: [0.0; 3],
    };
    assert_eq!(
        planner.plan(&inputs(&outside, &still)),
        Err(FormationError::Qp(QpError::OutsideFlightArea))
    );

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

/// The cost written out independently of the crate.
fn cost(plan: &FormationPlan, acc: &[[f64; 3]]) -> f64 {
    let pr = &plan.problem;
    let (pos, vel) = integrate(pr.dt_s, &pr.position_enu_m, &pr.velocity_enu_mps, acc);
    let h = acc.len();
    let mut j = 0.0;
    for (a, f) in acc.iter().zip(&pr.forces_enu_mps2) {
        j += pr.energy_weight * (0..3).map(|i| (a[i] - f[i]).powi(2)).sum::<f64>();
    }
    for i in 0..3 {
        j += pr.terminal_weight * (pos[h][i] - pr.goal_position_enu_m[i]).powi(2);
        j += pr.terminal_weight * (vel[h][i] - pr.goal_velocity_enu_mps[i]).powi(2);
    }
    j
}

fn feasible(plan: &FormationPlan, params: &FormationMpcParams, acc: &[[f64; 3]]) -> bool {
    let pr = &plan.problem;
    let (pos, vel) = integrate(pr.dt_s, &pr.position_enu_m, &pr.velocity_enu_mps, acc);
    acc.iter()
        .all(|a| hnorm(a) <= params.max_horizontal_accel_mps2 && a[2].abs() <= params.max_vertical_accel_mps2)
        && vel[1..]
            .iter()
            .all(|v| hnorm(v) <= params.max_horizontal_speed_mps && v[2].abs() <= params.max_vertical_speed_mps)
        && pos[1..].iter().all(|p| params.flight_area.contains(p))
        && pr.keep_out.as_ref().is_none_or(|ko| {
            pos[1..]
                .iter()
                .zip(&ko.centres_enu_m)
                .all(|(p, c)| (p[0] - c[0]).hypot(p[1] - c[1]) >= ko.radius_m)
        })
}

#[test]
fn the_solution_obeys_the_dynamics_exactly_and_is_locally_optimal() {
    let params = FormationMpcParams::default();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut planner = MpcFormationPlanner::new(params, MavId(1)).unwrap();
    // A teammate close by, so that forces are active too.
    let now = Timestamp::from_secs_f64(5.0);
    let teammate = PlannedTrajectory {
        mav: MavId(2),
        stamp: now,
        dt_s: 0.1,
        points: (0..16)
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
        let dt = params.dt_s;
        assert_eq!(s.positions_enu_m[0], mav.p);
        assert_eq!(s.velocities_enu_mps[0], mav.v);
        assert_eq!(s.positions_enu_m.len(), params.horizon_steps + 1);
        for k in 0..params.horizon_steps {
            let (p, v, a) = (
                s.positions_enu_m[k],
                s.velocities_enu_mps[k],
                s.accelerations_enu_mps2[k],
            );
            for i in 0..3 {
                let p_next = p[i] + dt * v[i] + 0.5 * dt * dt * a[i];
                let v_next = v[i] + dt * a[i];
                assert!(
                    (s.positions_enu_m[k + 1][i] - p_next).abs() < 1e-9,
                    "case {case} step {k}"
                );
                assert!(
                    (s.velocities_enu_mps[k + 1][i] - v_next).abs() < 1e-9,
                    "case {case} step {k}"
                );
            }
        }
        // The setpoint is the plan's state one step ahead.
        assert_eq!(plan.setpoint.position_enu_m, s.positions_enu_m[1]);
        assert_eq!(plan.setpoint.velocity_enu_mps, s.velocities_enu_mps[1]);
        // The reported cost is the true cost.
        let j = cost(&plan, &s.accelerations_enu_mps2);
        assert!((j - s.cost).abs() <= 1e-9 * j.max(1.0));
        // Optimality: no feasible random perturbation does better (up to the solver's tolerance).
        for _ in 0..200 {
            let scale = 10f64.powf(rng.random_range(-4.0..-1.0));
            let acc: Vec<[f64; 3]> = s
                .accelerations_enu_mps2
                .iter()
                .map(|a| a.map(|x| x + scale * rng.random_range(-1.0..1.0)))
                .collect();
            if feasible(&plan, &params, &acc) {
                checked += 1;
                let jp = cost(&plan, &acc);
                assert!(
                    jp >= j - 1e-6 * j.max(1.0),
                    "case {case}: perturbed cost {jp} < optimum {j}"
                );
            }
        }
    }
    assert!(checked > 200, "only {checked} feasible perturbations checked");
}
