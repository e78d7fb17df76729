//! The safety layer's minimum separation holds between the *vehicles*, not only between the
//! references it outputs, whatever the planner asks: each MAV's setpoints pass its own
//! `SafetyFilter` (teammates = their measured positions), and each vehicle flies them with a
//! multicopter position controller that lags the reference (P on position, P on velocity with
//! feed-forward, the safety layer's acceleration limit, 100 Hz: the model of
//! `formation_closed_loop.rs`). The planners here are adversarial: they steer MAVs straight at
//! each other at full speed.

use aircap_companion::safety::{Fence, Limits, SafetyFilter, SafetyInputs, Setpoint, Teammate};
use aircap_protocol::Timestamp;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

mod vehicle_model;
use vehicle_model::Vehicle;

const SEPARATION_M: f64 = 3.0;

fn limits() -> Limits {
    Limits {
        fence: Fence::Cylinder { radius_m: 40.0 },
        min_altitude_m: 2.0,
        max_altitude_m: 20.0,
        max_horizontal_speed_mps: 5.0,
        max_vertical_speed_mps: 1.0,
        max_acceleration_mps2: 3.0,
        min_separation_m: SEPARATION_M,
        teammate_stale_s: 2.0,
        plan_stale_s: 1.0,
    }
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

/// Flies `starts` for `duration_s` with the planner `desired(i, t, vehicles)` behind each MAV's
/// safety filter (20 Hz); returns the smallest distance between any two vehicles.
fn fly(starts: &[[f64; 3]], duration_s: f64, desired: impl Fn(usize, f64, &[Vehicle]) -> Setpoint) -> f64 {
    let lim = limits();
    let n = starts.len();
    let mut vehicles: Vec<Vehicle> = starts.iter().map(|&p| Vehicle { p, v: [0.0; 3] }).collect();
    let mut filters: Vec<SafetyFilter> = (0..n).map(|_| SafetyFilter::new(lim)).collect();
    let mut targets: Vec<Setpoint> = starts
        .iter()
        .map(|&p| Setpoint {
            position_enu_m: p,
            velocity_enu_mps: [0.0; 3],
            yaw_ned_rad: 0.0,
        })
        .collect();
    let mut min_d = f64::INFINITY;
    let sim_dt = 0.01;
    for step in 0..(duration_s / sim_dt).round() as usize {
        let t = step as f64 * sim_dt;
        let now = Timestamp::from_secs_f64(100.0 + t);
        if step % 5 == 0 {
            for i in 0..n {
                let mates: Vec<Teammate> = (0..n)
                    .filter(|&j| j != i)
                    .map(|j| Teammate {
                        position_enu_m: vehicles[j].p,
                        stamp: now,
                    })
                    .collect();
                let out = filters[i].step(&SafetyInputs {
                    now,
                    desired: Some((desired(i, t, &vehicles), now)),
                    vehicle_position_enu_m: vehicles[i].p,
                    vehicle_velocity_enu_mps: vehicles[i].v,
                    vehicle_yaw_ned_rad: 0.0,
                    teammates: &mates,
                });
                if let Some(o) = out {
                    targets[i] = o.setpoint;
                }
            }
        }
        for (v, sp) in vehicles.iter_mut().zip(&targets) {
            v.step(sp, lim.max_acceleration_mps2, sim_dt);
        }
        for i in 0..n {
            for j in i + 1..n {
                min_d = min_d.min(dist(&vehicles[i].p, &vehicles[j].p));
            }
        }
    }
    min_d
}

/// A setpoint at `goal` with the full 5 m/s toward it from where the vehicle is.
fn charge(from: &[f64; 3], goal: &[f64; 3]) -> Setpoint {
    let d = dist(from, goal).max(1e-9);
    Setpoint {
        position_enu_m: *goal,
        velocity_enu_mps: [0, 1, 2].map(|a| 5.0 * (goal[a] - from[a]) / d),
        yaw_ned_rad: 0.0,
    }
}

/// Two MAVs told to swap places through each other at full speed.
#[test]
fn head_on_mavs_keep_the_separation() {
    let starts = [[-15.0, 0.0, 8.0], [15.0, 0.0, 8.0]];
    let min_d = fly(&starts, 20.0, |i, _, v| charge(&v[i].p, &starts[1 - i]));
    assert!(
        min_d >= SEPARATION_M,
        "head-on: vehicles {min_d:.2} m apart (limit {SEPARATION_M} m)"
    );
}

/// Eight MAVs on a ring told to fly to its centre, and random fleets told to fly at each other.
#[test]
fn converging_fleets_keep_the_separation() {
    let ring: Vec<[f64; 3]> = (0..8)
        .map(|k| {
            let b = k as f64 * std::f64::consts::TAU / 8.0;
            [12.0 * b.cos(), 12.0 * b.sin(), 8.0]
        })
        .collect();
    let min_d = fly(&ring, 20.0, |i, _, v| charge(&v[i].p, &[0.0, 0.0, 8.0]));
    assert!(min_d >= SEPARATION_M, "ring to centre: vehicles {min_d:.2} m apart");

    for seed in 0..10 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let n = rng.random_range(2..7usize);
        // Starts at least 4 m apart, 6–10 m up.
        let mut starts: Vec<[f64; 3]> = vec![];
        while starts.len() < n {
            let p = [
                rng.random_range(-15.0..15.0),
                rng.random_range(-15.0..15.0),
                rng.random_range(6.0..10.0),
            ];
            if starts.iter().all(|q| dist(&p, q) >= 4.0) {
                starts.push(p);
            }
        }
        // Each MAV chases another one's current position (a pursuit cycle).
        let min_d = fly(&starts, 20.0, |i, _, v| charge(&v[i].p, &v[(i + 1) % v.len()].p));
        assert!(
            min_d >= SEPARATION_M,
            "seed {seed}, {n} MAVs in pursuit: vehicles {min_d:.2} m apart"
        );
    }
}

/// The closing-speed bound is the inverse of the stopping distance it is built on.
#[test]
fn closing_speed_stops_within_its_budget() {
    use aircap_companion::safety::closing::{max_closing_mps, stopping_m};
    for b in [0.0, 0.3, 1.0, 4.0, 20.0] {
        let c = max_closing_mps(b, 1.5);
        assert!((stopping_m(c, 1.5) - b).abs() < 1e-9, "{b} m → {c} m/s");
    }
    assert_eq!(max_closing_mps(-2.0, 1.5), 0.0);
}
