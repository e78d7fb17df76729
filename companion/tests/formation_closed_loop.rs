//! The formation MPC in closed loop, in process, on a virtual clock: N MAVs, each planning with
//! its own `MpcFormationPlanner` against the teammates' shared plans, every setpoint through the
//! real `SafetyFilter`, each vehicle a position controller with the safety layer's acceleration
//! limit (not the MPC's perfect double integrator), the person estimate noisy (0.5 m, the
//! measured median error of the CDT estimate in the hil). Reports per run: hold (failed) steps
//! by cause, |distance − radius|, angular spacing error, minimum inter-MAV distance.
//!
//! `cargo test -p aircap-companion --test formation_closed_loop -- --nocapture` prints the table.

use std::collections::BTreeMap;
use std::f64::consts::TAU;

use aircap_companion::config::{GeofenceConfig, LimitsConfig};
use aircap_companion::formation::{FlightArea, FormationMpcParams, MpcFormationPlanner, PlanInputs};
use aircap_companion::safety::{Limits, SafetyFilter, SafetyInputs, Setpoint, Teammate};
use aircap_protocol::messages::{MavId, PlannedTrajectory};
use aircap_protocol::time::Timestamp;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

mod vehicle_model;
use vehicle_model::Vehicle;

#[derive(Debug, Clone, Copy)]
struct Run {
    mavs: usize,
    seed: u64,
    /// Seconds between planner calls.
    plan_period_s: f64,
    /// σ of the person-estimate error (m).
    person_noise_m: f64,
    params: FormationMpcParams,
    duration_s: f64,
    /// (MAV index, time s): from then on that MAV's companion is dead: no plan, no state
    /// shared, its autopilot holding the last reference's position.
    silent: Option<(usize, f64)>,
}

#[derive(Debug, Default, Clone)]
struct Report {
    plans: usize,
    holds: BTreeMap<String, usize>,
    /// Over the last 60 % of the run (after the formation has had time to form).
    max_radius_error_m: f64,
    median_radius_error_m: f64,
    max_spacing_error_rad: f64,
    min_separation_m: f64,
    /// Between the safety layer's outputs (the references) and the teammates, for the data:
    /// the references can keep the separation while the vehicles, lagging them, do not.
    min_reference_separation_m: f64,
    /// Control ticks at which some MAV's safety layer held for a silent teammate.
    silent_holds: usize,
    /// Each planner's formation size at the end.
    formation_sizes: Vec<usize>,
}

fn limits() -> Limits {
    Limits::from_config(&LimitsConfig {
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
    })
}

/// The person: walks north at 1.2 m/s for 20 s, stands 5 s, walks east at 1.5 m/s for 10 s,
/// turns back west (a sharp reversal) for 10 s, then stands.
fn person_at(t: f64) -> ([f64; 3], [f64; 3]) {
    let legs: [(f64, [f64; 2]); 5] = [
        (20.0, [0.0, 1.2]),
        (5.0, [0.0, 0.0]),
        (10.0, [1.5, 0.0]),
        (10.0, [-1.5, 0.0]),
        (f64::INFINITY, [0.0, 0.0]),
    ];
    let (mut p, mut t0) = ([0.0, 0.0], 0.0);
    for (len, v) in legs {
        let dt = (t - t0).min(len);
        if dt <= 0.0 {
            break;
        }
        p = [p[0] + v[0] * dt, p[1] + v[1] * dt];
        if t - t0 <= len {
            return ([p[0], p[1], 0.0], [v[0], v[1], 0.0]);
        }
        t0 += len;
    }
    ([p[0], p[1], 0.0], [0.0; 3])
}

fn hold_kind(e: &aircap_companion::formation::FormationError) -> String {
    let s = format!("{e:?}");
    s.split(['(', '{']).take(3).collect::<Vec<_>>().join("/")
}

fn run(r: &Run) -> Report {
    let mut rng = ChaCha8Rng::seed_from_u64(r.seed);
    let lim = limits();
    let n = r.mavs;
    // The circle grows with N so that neighbouring slots are a comfortable distance apart.
    let radius = r.params.formation_radius_m(r.mavs);
    let mut planners: Vec<MpcFormationPlanner> = (0..n)
        .map(|i| MpcFormationPlanner::new(r.params, MavId(i as u16 + 1)).unwrap())
        .collect();
    let mut safety: Vec<SafetyFilter> = (0..n).map(|_| SafetyFilter::new(lim)).collect();
    // Take-off spots on a 10 m circle round the person's start, 8 m up, bearings off even
    // spacing by up to ±30 % of the gap (never closer than 40 % of it, > 3 m for 8 MAVs).
    let mut vehicles: Vec<Vehicle> = (0..n)
        .map(|i| {
            let gap = TAU / n as f64;
            let b = gap * i as f64 + rng.random_range(-0.3..0.3) * gap;
            Vehicle {
                p: [10.0 * b.cos(), 10.0 * b.sin() - 2.0, 8.0],
                v: [0.0; 3],
            }
        })
        .collect();
    let mut setpoints: Vec<Option<Setpoint>> = vec![None; n];
    // The safety layer's output: what each vehicle's controller tracks.
    let mut targets: Vec<Setpoint> = vehicles
        .iter()
        .map(|v| Setpoint {
            position_enu_m: v.p,
            velocity_enu_mps: [0.0; 3],
            yaw_ned_rad: 0.0,
        })
        .collect();
    let mut plans: Vec<Option<PlannedTrajectory>> = vec![None; n];
    let is_silent = |i: usize, t: f64| r.silent.is_some_and(|(k, at)| k == i && t >= at);
    // The states as last shared (a silent MAV's stop being refreshed).
    let mut shared: Vec<Teammate> = vehicles
        .iter()
        .map(|v| Teammate::hovering(v.p, Timestamp::ZERO))
        .collect();
    let noise = Normal::new(0.0, r.person_noise_m.max(1e-12)).unwrap();
    let vel_noise = Normal::new(0.0, 0.5 * r.person_noise_m.max(1e-12)).unwrap();
    let mut rep = Report {
        min_separation_m: f64::INFINITY,
        min_reference_separation_m: f64::INFINITY,
        ..Default::default()
    };
    let mut radius_errors = vec![];
    let sim_dt = 0.01;
    let control_dt = 0.05;
    let steps = (r.duration_s / sim_dt).round() as usize;
    let plan_every = (r.plan_period_s / sim_dt).round() as usize;
    let control_every = (control_dt / sim_dt).round() as usize;
    let t0 = 1_000.0;
    for step in 0..steps {
        let t = step as f64 * sim_dt;
        let now = Timestamp::from_secs_f64(t0 + t);
        let (person_p, person_v) = person_at(t);
        if step % plan_every == 0 {
            let all: Vec<PlannedTrajectory> = plans.iter().flatten().cloned().collect();
            for i in (0..n).filter(|&i| !is_silent(i, t)) {
                let est_p = [0, 1, 2].map(|a| person_p[a] + if a < 2 { noise.sample(&mut rng) } else { 0.0 });
                let est_v = [0, 1, 2].map(|a| person_v[a] + if a < 2 { vel_noise.sample(&mut rng) } else { 0.0 });
                planners[i].set_teammates(&all, now);
                let inp = PlanInputs {
                    position_enu_m: vehicles[i].p,
                    velocity_enu_mps: vehicles[i].v,
                    yaw_ned_rad: 0.0,
                    person_position_enu_m: est_p,
                    person_velocity_enu_mps: est_v,
                };
                rep.plans += 1;
                match planners[i].plan(&inp) {
                    Ok(plan) => setpoints[i] = Some(plan.setpoint),
                    Err(e) => {
                        *rep.holds.entry(hold_kind(&e)).or_default() += 1;
                        setpoints[i] = Some(Setpoint {
                            position_enu_m: vehicles[i].p,
                            velocity_enu_mps: [0.0; 3],
                            yaw_ned_rad: 0.0,
                        });
                    }
                }
            }
            for i in 0..n {
                plans[i] = if is_silent(i, t) {
                    None
                } else {
                    planners[i].planned_trajectory(now)
                };
            }
        }
        if step % control_every == 0 {
            for j in (0..n).filter(|&j| !is_silent(j, t)) {
                shared[j] = Teammate {
                    velocity_enu_mps: vehicles[j].v,
                    ..Teammate::hovering(vehicles[j].p, now)
                };
            }
            let mut held = false;
            for i in 0..n {
                if is_silent(i, t) {
                    targets[i].velocity_enu_mps = [0.0; 3];
                    continue;
                }
                let mates: Vec<Teammate> = (0..n).filter(|&j| j != i).map(|j| shared[j]).collect();
                let out = safety[i].step(&SafetyInputs {
                    now,
                    receipt_now_s: now.as_secs_f64(),
                    desired: setpoints[i].map(|s| (s, now)),
                    vehicle_position_enu_m: vehicles[i].p,
                    vehicle_velocity_enu_mps: vehicles[i].v,
                    vehicle_yaw_ned_rad: 0.0,
                    teammates: &mates,
                });
                if let Some(o) = out {
                    held |= o.has(aircap_companion::safety::Intervention::TeammateSilent);
                    targets[i] = o.setpoint;
                }
            }
            rep.silent_holds += held as usize;
        }
        for (v, sp) in vehicles.iter_mut().zip(&targets) {
            v.step(sp, lim.max_acceleration_mps2, sim_dt);
        }
        if std::env::var("FORMATION_TRACE").is_ok() && step % 500 == 0 {
            eprintln!(
                "t {t:.1} person {person_p:?} mavs {:?} targets {:?}",
                vehicles.iter().map(|v| v.p).collect::<Vec<_>>(),
                setpoints
                    .iter()
                    .map(|s| s.map(|s| s.position_enu_m))
                    .collect::<Vec<_>>()
            );
        }
        // Metrics over the last 60 % of the run.
        if t > 0.4 * r.duration_s {
            let mut bearings = vec![];
            for v in &vehicles {
                let (de, dn) = (v.p[0] - person_p[0], v.p[1] - person_p[1]);
                radius_errors.push((de.hypot(dn) - radius).abs());
                bearings.push(dn.atan2(de).rem_euclid(TAU));
            }
            bearings.sort_by(f64::total_cmp);
            if n >= 2 {
                for k in 0..n {
                    let gap = if k + 1 < n {
                        bearings[k + 1] - bearings[k]
                    } else {
                        bearings[0] + TAU - bearings[k]
                    };
                    rep.max_spacing_error_rad = rep.max_spacing_error_rad.max((gap - TAU / n as f64).abs());
                }
            }
        }
        for i in 0..n {
            for j in i + 1..n {
                let d = (0..3)
                    .map(|a| (vehicles[i].p[a] - vehicles[j].p[a]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                rep.min_separation_m = rep.min_separation_m.min(d);
            }
            for j in (0..n).filter(|&j| j != i) {
                let d = (0..3)
                    .map(|a| (targets[i].position_enu_m[a] - vehicles[j].p[a]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                rep.min_reference_separation_m = rep.min_reference_separation_m.min(d);
            }
        }
    }
    radius_errors.sort_by(f64::total_cmp);
    rep.median_radius_error_m = radius_errors[radius_errors.len() / 2];
    rep.max_radius_error_m = *radius_errors.last().unwrap();
    rep.formation_sizes = planners.iter().map(|p| p.formation_size()).collect();
    rep
}

/// The MPC's flight area: ±28 m (inside the 40 m geofence cylinder), or ±`FORMATION_AREA_M`
/// for a diagnosis (the walk ends 24 m north, where the north slots of a 10 m circle lie
/// outside ±28 m).
fn area() -> FlightArea {
    let half_m: f64 = std::env::var("FORMATION_AREA_M")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(28.0);
    FlightArea {
        east_min_m: -half_m,
        east_max_m: half_m,
        north_min_m: -half_m,
        north_max_m: half_m,
        up_min_m: 2.0,
        up_max_m: 20.0,
    }
}

fn print(name: &str, r: &Run, rep: &Report) {
    eprintln!(
        "{name} | {} MAVs | seed {} | {} plans | holds {:?} | |d−r| median {:.2} max {:.2} m | spacing err max {:.1}° | min sep {:.2} m (reference–teammate {:.2} m)",
        r.mavs,
        r.seed,
        rep.plans,
        rep.holds,
        rep.median_radius_error_m,
        rep.max_radius_error_m,
        rep.max_spacing_error_rad.to_degrees(),
        rep.min_separation_m,
        rep.min_reference_separation_m
    );
}

/// Runs seeds `seeds` of `mavs` MAVs on two threads; the reports in seed order.
fn sweep(mavs: usize, seeds: std::ops::Range<u64>) -> Vec<(Run, Report)> {
    let runs: Vec<Run> = seeds.map(|s| base_run(mavs, s)).collect();
    let mut out: Vec<Option<(Run, Report)>> = vec![None; runs.len()];
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get()).min(4);
    std::thread::scope(|scope| {
        for (k, chunk) in out.chunks_mut(runs.len().div_ceil(threads).max(1)).enumerate() {
            let runs = &runs;
            let base = k * runs.len().div_ceil(threads).max(1);
            scope.spawn(move || {
                for (i, slot) in chunk.iter_mut().enumerate() {
                    let r = runs[base + i];
                    let rep = run(&r);
                    // At once, so that a sweep cut short still leaves its seeds.
                    print("sweep", &r, &rep);
                    *slot = Some((r, rep));
                }
            });
        }
    });
    out.into_iter().flatten().collect()
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

/// One markdown row over seeds: held steps (sum / plans), |d−r| median (median over seeds) and
/// max (worst seed), spacing error max (median seed / worst seed), min inter-MAV distance
/// (worst seed / median seed), seeds under the safety layer's separation.
fn summary_row(mavs: usize, reps: &[(Run, Report)], separation_m: f64) -> String {
    let held: usize = reps.iter().map(|(_, r)| r.holds.values().sum::<usize>()).sum();
    let plans: usize = reps.iter().map(|(_, r)| r.plans).sum();
    let med = median(reps.iter().map(|(_, r)| r.median_radius_error_m).collect());
    let max = reps.iter().map(|(_, r)| r.max_radius_error_m).fold(0.0, f64::max);
    let sp: Vec<f64> = reps.iter().map(|(_, r)| r.max_spacing_error_rad.to_degrees()).collect();
    let sp_max = sp.iter().copied().fold(0.0, f64::max);
    let seps: Vec<f64> = reps.iter().map(|(_, r)| r.min_separation_m).collect();
    let worst = seps.iter().copied().fold(f64::INFINITY, f64::min);
    let under = seps.iter().filter(|&&d| d < separation_m).count();
    format!(
        "| {mavs} | {} | {:.2} m | {held} / {plans} | {med:.2} m | {max:.2} m | {:.1}° / {sp_max:.1}° | **{worst:.2} m** / {:.2} m | {under} |",
        reps.len(),
        reps[0].0.params.formation_radius_m(mavs),
        median(sp),
        median(seps),
    )
}

fn base_run(mavs: usize, seed: u64) -> Run {
    Run {
        mavs,
        seed,
        plan_period_s: 0.1,
        person_noise_m: 0.5,
        params: FormationMpcParams {
            flight_area: area(),
            ..FormationMpcParams::default()
        },
        duration_s: 60.0,
        silent: None,
    }
}

/// The planner as the daemon runs it (20 Hz control, 0.1 s plans), 3 MAVs, two seeds: never a
/// hold, on the circle, apart. `FORMATION_SWEEP=N` adds N seeds (100..100+N) each of 3, 6
/// and 8 MAVs (`FORMATION_SWEEP_MAVS=6,8` to choose) and prints the table (docs/formation.md).
#[test]
fn formation_holds_in_closed_loop() {
    for seed in 1..=2 {
        let r = base_run(3, seed);
        let rep = run(&r);
        print("daemon rate", &r, &rep);
        assert!(rep.holds.is_empty(), "seed {seed}: holds {:?}", rep.holds);
        assert!(rep.median_radius_error_m < 0.5, "seed {seed}: {rep:?}");
        assert!(rep.max_radius_error_m < 3.0, "seed {seed}: {rep:?}");
        // The safety layer's separation (3 m) is never needed: the formation keeps them apart.
        assert!(rep.min_separation_m > 3.0, "seed {seed}: {rep:?}");
        // 120° ± the transients of the walk's sharp turns.
        assert!(rep.max_spacing_error_rad.to_degrees() < 45.0, "seed {seed}: {rep:?}");
    }
    // Called at the control rate (every 50 ms) it still holds: the shift follows the time.
    let r = Run {
        plan_period_s: 0.05,
        ..base_run(3, 3)
    };
    let rep = run(&r);
    print("20 Hz calls", &r, &rep);
    assert!(rep.holds.is_empty() && rep.median_radius_error_m < 0.5, "{rep:?}");
    let seeds: u64 = std::env::var("FORMATION_SWEEP")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    if seeds == 0 {
        return;
    }
    // `FORMATION_SWEEP_MAVS=6,8` picks the fleet sizes (default 3, 6, 8).
    let sizes: Vec<usize> = std::env::var("FORMATION_SWEEP_MAVS")
        .ok()
        .map(|v| v.split(',').filter_map(|x| x.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![3, 6, 8]);
    let mut rows = vec![];
    for mavs in sizes {
        let reps = sweep(mavs, 100..100 + seeds);
        let row = summary_row(mavs, &reps, limits().min_separation_m);
        eprintln!("summary {row}");
        rows.push(row);
    }
    eprintln!(
        "\n| MAVs | seeds | radius | held steps | |d−r| median (median seed) | |d−r| max (worst seed) | spacing error max (median / worst seed) | min inter-MAV distance (worst / median seed) | seeds < 3 m |"
    );
    eprintln!("|---|---|---|---|---|---|---|---|---|");
    for row in rows {
        eprintln!("{row}");
    }
}

/// 6 and 8 MAVs: the circle grows with N (slots ≥ the teammate field's reach apart) and the
/// safety layer keeps the vehicles (not only its references) 3 m apart. Before: 8 MAVs on the
/// 8 m circle came within 0.37 m of each other (docs/formation.md).
#[test]
fn six_and_eight_mavs_keep_the_separation() {
    for (mavs, seed) in [(6, 1), (8, 1), (8, 2)] {
        let r = base_run(mavs, seed);
        let rep = run(&r);
        print("large fleet", &r, &rep);
        assert!(rep.holds.is_empty(), "{mavs} MAVs seed {seed}: holds {:?}", rep.holds);
        assert!(
            rep.min_separation_m >= limits().min_separation_m,
            "{mavs} MAVs seed {seed}: vehicles {:.2} m apart (limit 3 m): {rep:?}",
            rep.min_separation_m
        );
        // The walk ends 24 m north, the ±28 m flight area cuts the north slots of the grown
        // circle (10.5 m for 8) by up to 6.5 m: the soft box, not the spacing, sets |d − r|
        // here (with ±38 m: median 0.45 / 0.67 / 0.62 m for these runs).
        assert!(rep.median_radius_error_m < 3.0, "{mavs} MAVs seed {seed}: {rep:?}");
    }
}

/// One MAV of six falls silent in formation while the person walks (its companion dead, its
/// autopilot hovering): the others keep its place in the formation (the circle keeps N = 6,
/// nobody is spaced into its slot), their safety layers hold (the operator is alerted, see
/// `control_loop`), and no vehicle comes within the separation.
#[test]
fn a_silent_mav_keeps_its_place_and_is_not_flown_into() {
    let r = Run {
        silent: Some((0, 15.0)),
        duration_s: 30.0,
        ..base_run(6, 1)
    };
    let rep = run(&r);
    print("one silent", &r, &rep);
    assert!(
        rep.min_separation_m >= limits().min_separation_m,
        "vehicles {:.2} m apart: {rep:?}",
        rep.min_separation_m
    );
    assert_eq!(rep.formation_sizes, vec![6; 6], "{rep:?}");
    // Held from `teammate_stale_s` after the silence to the end, at 20 Hz.
    let expected = ((30.0 - 15.0 - limits().teammate_stale_s) * 20.0) as usize;
    assert!(
        rep.silent_holds + 2 >= expected,
        "held {} of {expected} ticks: {rep:?}",
        rep.silent_holds
    );
}
