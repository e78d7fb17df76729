//! The safety layer's minimum separation holds between the *vehicles*, not only between the
//! references it outputs, whatever the planner asks: each MAV's setpoints pass its own
//! `SafetyFilter` (teammates = their shared states as the link delivers them), and each
//! vehicle flies them with a multicopter position controller that lags the reference (P on
//! position, P on velocity with feed-forward, the safety layer's acceleration limit, 100 Hz:
//! the model of `formation_closed_loop.rs`). The planners here are adversarial: they steer
//! MAVs straight at each other at full speed. The link is ideal (20 Hz, no latency, no loss)
//! or degraded (10 Hz, 100–300 ms latency, loss bursts); teammates may go silent (companion
//! or link dead, autopilot hovering) or fly without the filter (Land/RTL, a pilot, a failsafe).
//!
//! `cargo test --workspace --test safety_separation_flown -- --nocapture` prints every
//! minimum distance.

use std::collections::VecDeque;

use aircap_companion::safety::{Fence, Intervention, Limits, SafetyFilter, SafetyInputs, Setpoint, Teammate};
use aircap_protocol::Timestamp;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

mod vehicle_model;
use vehicle_model::Vehicle;

const SEPARATION_M: f64 = 3.0;
/// The design point on the ideal link: separation + `closing::MARGIN_M`, less what the
/// vehicle's lag may eat (measured 3.45–3.50 m).
const IDEAL_M: f64 = 3.4;
const SIM_DT_S: f64 = 0.01;

fn limits() -> Limits {
    Limits {
        fence: Fence::Cylinder { radius_m: 40.0 },
        min_altitude_m: 2.0,
        max_altitude_m: 20.0,
        max_horizontal_speed_mps: 5.0,
        max_vertical_speed_mps: 1.0,
        max_acceleration_mps2: 3.0,
        min_separation_m: SEPARATION_M,
        // The config's default.
        teammate_stale_s: 1.0,
        plan_stale_s: 1.0,
        teammate_max_speed_mps: 13.0,
    }
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

/// How the teammates' states reach each MAV.
#[derive(Debug, Clone, Copy)]
struct Link {
    name: &'static str,
    rate_hz: f64,
    latency_s: f64,
    /// Seeded loss bursts: per link and sample, a burst starts with probability 2 %, lasting
    /// 0.1–0.6 s.
    bursts: Option<u64>,
    /// MAV i's clock (its states' stamps) runs i × this ahead of MAV 0's, s.
    clock_offset_s: f64,
}

const IDEAL: Link = Link {
    name: "ideal 20 Hz",
    rate_hz: 20.0,
    latency_s: 0.0,
    bursts: None,
    clock_offset_s: 0.0,
};

const DEGRADED: [Link; 4] = [
    Link {
        name: "10 Hz",
        rate_hz: 10.0,
        latency_s: 0.0,
        bursts: None,
        clock_offset_s: 0.0,
    },
    Link {
        name: "10 Hz, 100 ms",
        rate_hz: 10.0,
        latency_s: 0.1,
        bursts: None,
        clock_offset_s: 0.0,
    },
    Link {
        name: "10 Hz, 300 ms",
        rate_hz: 10.0,
        latency_s: 0.3,
        bursts: None,
        clock_offset_s: 0.0,
    },
    Link {
        name: "10 Hz, 300 ms, loss bursts",
        rate_hz: 10.0,
        latency_s: 0.3,
        bursts: Some(7),
        clock_offset_s: 0.0,
    },
];

/// Who flies a MAV.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Pilot {
    /// Its companion: the planner behind the safety filter.
    Companion,
    /// No filter (Land/RTL, a pilot, a failsafe): flies `velocity_enu_mps` from its start,
    /// whatever is in the way; shares its state with `filtered = false`.
    Unfiltered { velocity_enu_mps: [f64; 3] },
}

#[derive(Debug, Clone, Copy)]
struct Mav {
    start: [f64; 3],
    pilot: Pilot,
    /// From this time its companion is dead and its states stop: the autopilot holds the last
    /// reference's position.
    silent_after_s: Option<f64>,
}

fn companions(starts: &[[f64; 3]]) -> Vec<Mav> {
    starts
        .iter()
        .map(|&start| Mav {
            start,
            pilot: Pilot::Companion,
            silent_after_s: None,
        })
        .collect()
}

/// When a MAV went silent, and where its reference was and how fast: (s, position, velocity).
type SilentAt = (f64, [f64; 3], [f64; 3]);

/// What goes wrong besides the link, and what to measure.
#[derive(Debug, Clone, Copy, Default)]
struct Faults {
    /// A silent MAV's autopilot keeps flying its last reference's velocity this long, then
    /// brakes to a stop (ArduPilot Guided `GUID_TIMEOUT` 3 s, PX4 `COM_OF_LOSS_T` 1 s); 0: it
    /// holds the last reference's position at once.
    keeps_velocity_s: f64,
    /// From this time no state crosses between any two MAVs (a network partition); every
    /// companion stays alive.
    partition_after_s: Option<f64>,
    /// Each vehicle's drift is measured from where it is at this time.
    drift_from_s: f64,
}

#[derive(Debug, Default)]
struct Flight {
    min_distance_m: f64,
    /// The closest pair at the end.
    final_distance_m: f64,
    /// Where the vehicles are at the end.
    final_positions_enu_m: Vec<[f64; 3]>,
    /// Every intervention each MAV's filter reported, once.
    interventions: Vec<Vec<Intervention>>,
    /// Per MAV, the share of its filter's ticks that held for a silent teammate.
    held_fraction: Vec<f64>,
    /// Per MAV, the farthest it got from where it was at `Faults::drift_from_s`, m.
    drift_m: Vec<f64>,
}

/// Flies `mavs` for `duration_s`, the planner `desired(i, t, vehicles)` behind each companion's
/// safety filter (20 Hz), the states shared over `link`.
fn fly(mavs: &[Mav], link: &Link, duration_s: f64, desired: impl Fn(usize, f64, &[Vehicle]) -> Setpoint) -> Flight {
    fly_with(mavs, link, &Faults::default(), duration_s, desired)
}

/// [`fly`] with `faults`. Each receiver records a state on its own clock when it arrives
/// (`Teammate::heard_at`, as the daemon does); the sender stamps it on its own clock.
fn fly_with(
    mavs: &[Mav],
    link: &Link,
    faults: &Faults,
    duration_s: f64,
    desired: impl Fn(usize, f64, &[Vehicle]) -> Setpoint,
) -> Flight {
    let lim = limits();
    let n = mavs.len();
    // An unfiltered MAV is already at its speed (its reference is then one it can fly).
    let mut vehicles: Vec<Vehicle> = mavs
        .iter()
        .map(|m| Vehicle {
            p: m.start,
            v: match m.pilot {
                Pilot::Unfiltered { velocity_enu_mps } => velocity_enu_mps,
                Pilot::Companion => [0.0; 3],
            },
        })
        .collect();
    let mut filters: Vec<SafetyFilter> = (0..n).map(|_| SafetyFilter::new(lim)).collect();
    let mut targets: Vec<Setpoint> = mavs
        .iter()
        .map(|m| Setpoint {
            position_enu_m: m.start,
            velocity_enu_mps: [0.0; 3],
            yaw_ned_rad: 0.0,
        })
        .collect();
    // In flight on each link (receiver): (delivery time, sender, state); the latest delivered.
    let mut in_flight: Vec<VecDeque<(f64, usize, Teammate)>> = vec![VecDeque::new(); n];
    let mut latest: Vec<Vec<Option<Teammate>>> = vec![vec![None; n]; n];
    let mut rng = ChaCha8Rng::seed_from_u64(link.bursts.unwrap_or(0));
    let mut burst_until = vec![vec![f64::NEG_INFINITY; n]; n];
    let share_every = (1.0 / (link.rate_hz * SIM_DT_S)).round() as usize;
    let mut flight = Flight {
        min_distance_m: f64::INFINITY,
        final_distance_m: f64::INFINITY,
        final_positions_enu_m: vec![],
        interventions: vec![vec![]; n],
        held_fraction: vec![0.0; n],
        drift_m: vec![0.0; n],
    };
    let (mut held, mut ticks) = (vec![0usize; n], vec![0usize; n]);
    let mut drift_from: Option<Vec<[f64; 3]>> = None;
    // Where and how fast each silent MAV was when its companion died, and when.
    let mut went_silent: Vec<Option<SilentAt>> = vec![None; n];
    for step in 0..(duration_s / SIM_DT_S).round() as usize {
        let t = step as f64 * SIM_DT_S;
        let now = Timestamp::from_secs_f64(100.0 + t);
        let silent = |i: usize| mavs[i].silent_after_s.is_some_and(|s| t >= s);
        let partitioned = faults.partition_after_s.is_some_and(|s| t >= s);
        if step % share_every == 0 && !partitioned {
            for from in (0..n).filter(|&i| !silent(i)) {
                let mate = Teammate {
                    velocity_enu_mps: vehicles[from].v,
                    filtered: mavs[from].pilot == Pilot::Companion,
                    ..Teammate::hovering(vehicles[from].p, now.plus_secs(from as f64 * link.clock_offset_s))
                };
                for to in (0..n).filter(|&j| j != from) {
                    if let Some(_seed) = link.bursts
                        && t >= burst_until[from][to]
                        && rng.random_bool(0.02)
                    {
                        burst_until[from][to] = t + rng.random_range(0.1..0.6);
                    }
                    if t < burst_until[from][to] {
                        continue;
                    }
                    in_flight[to].push_back((t + link.latency_s, from, mate));
                }
            }
        }
        for to in 0..n {
            while in_flight[to].front().is_some_and(|(at, _, _)| *at <= t + 1e-9) {
                let (_, from, mate) = in_flight[to].pop_front().unwrap();
                latest[to][from] =
                    Some(mate.heard_at(now, now.as_secs_f64(), latest[to][from].as_ref(), lim.teammate_stale_s));
            }
        }
        if step % 5 == 0 {
            for i in 0..n {
                match mavs[i].pilot {
                    Pilot::Unfiltered { velocity_enu_mps: u } => {
                        targets[i] = Setpoint {
                            position_enu_m: [0, 1, 2].map(|a| mavs[i].start[a] + u[a] * t),
                            velocity_enu_mps: u,
                            yaw_ned_rad: 0.0,
                        };
                    }
                    Pilot::Companion if silent(i) && faults.keeps_velocity_s > 0.0 => {
                        let (t0, p0, u) =
                            *went_silent[i].get_or_insert((t, targets[i].position_enu_m, targets[i].velocity_enu_mps));
                        let flown_s = (t - t0).min(faults.keeps_velocity_s);
                        let speed = dist(&u, &[0.0; 3]);
                        // Then a stop at the acceleration limit.
                        let stop_s = if t - t0 < faults.keeps_velocity_s {
                            0.0
                        } else {
                            speed / (2.0 * lim.max_acceleration_mps2)
                        };
                        targets[i] = Setpoint {
                            position_enu_m: [0, 1, 2].map(|a| p0[a] + u[a] * (flown_s + stop_s)),
                            velocity_enu_mps: if t - t0 < faults.keeps_velocity_s { u } else { [0.0; 3] },
                            yaw_ned_rad: 0.0,
                        };
                    }
                    Pilot::Companion if silent(i) => targets[i].velocity_enu_mps = [0.0; 3],
                    Pilot::Companion => {
                        let mates: Vec<Teammate> = latest[i].iter().flatten().copied().collect();
                        let out = filters[i].step(&SafetyInputs {
                            now,
                            // The harness's one clock is also the receipt clock.
                            receipt_now_s: now.as_secs_f64(),
                            desired: Some((desired(i, t, &vehicles), now)),
                            vehicle_position_enu_m: vehicles[i].p,
                            vehicle_velocity_enu_mps: vehicles[i].v,
                            vehicle_yaw_ned_rad: 0.0,
                            teammates: &mates,
                        });
                        if let Some(o) = out {
                            targets[i] = o.setpoint;
                            ticks[i] += 1;
                            if o.interventions.contains(&Intervention::TeammateSilent) {
                                held[i] += 1;
                            }
                            for w in o.interventions {
                                if !flight.interventions[i].contains(&w) {
                                    flight.interventions[i].push(w);
                                }
                            }
                        }
                    }
                }
            }
        }
        for (v, sp) in vehicles.iter_mut().zip(&targets) {
            v.step(sp, lim.max_acceleration_mps2, SIM_DT_S);
        }
        if t >= faults.drift_from_s {
            let from = drift_from.get_or_insert_with(|| vehicles.iter().map(|v| v.p).collect());
            for i in 0..n {
                flight.drift_m[i] = flight.drift_m[i].max(dist(&vehicles[i].p, &from[i]));
            }
        }
        flight.final_distance_m = f64::INFINITY;
        for i in 0..n {
            for j in i + 1..n {
                let d = dist(&vehicles[i].p, &vehicles[j].p);
                flight.min_distance_m = flight.min_distance_m.min(d);
                flight.final_distance_m = flight.final_distance_m.min(d);
            }
        }
    }
    flight.final_positions_enu_m = vehicles.iter().map(|v| v.p).collect();
    flight.held_fraction = (0..n).map(|i| held[i] as f64 / ticks[i].max(1) as f64).collect();
    flight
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

fn hold_at(p: &[f64; 3]) -> Setpoint {
    Setpoint {
        position_enu_m: *p,
        velocity_enu_mps: [0.0; 3],
        yaw_ned_rad: 0.0,
    }
}

const HEAD_ON: [[f64; 3]; 2] = [[-15.0, 0.0, 8.0], [15.0, 0.0, 8.0]];

fn ring() -> Vec<[f64; 3]> {
    (0..8)
        .map(|k| {
            let b = k as f64 * std::f64::consts::TAU / 8.0;
            [12.0 * b.cos(), 12.0 * b.sin(), 8.0]
        })
        .collect()
}

/// Random fleets of 2–6 MAVs, starts at least 4 m apart, 6–10 m up.
fn pursuit_fleet(seed: u64) -> Vec<[f64; 3]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = rng.random_range(2..7usize);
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
    starts
}

/// The cooperative scenarios on one link: (name, minimum distance).
fn cooperative_scenarios(link: &Link) -> Vec<(String, f64)> {
    let mut out = vec![];
    let f = fly(&companions(&HEAD_ON), link, 20.0, |i, _, v| {
        charge(&v[i].p, &HEAD_ON[1 - i])
    });
    out.push(("head-on".to_string(), f.min_distance_m));
    let f = fly(&companions(&ring()), link, 20.0, |i, _, v| {
        charge(&v[i].p, &[0.0, 0.0, 8.0])
    });
    out.push(("ring of 8 to the centre".to_string(), f.min_distance_m));
    for seed in 0..10 {
        let starts = pursuit_fleet(seed);
        // Each MAV chases another one's current position (a pursuit cycle).
        let f = fly(&companions(&starts), link, 20.0, |i, _, v| {
            charge(&v[i].p, &v[(i + 1) % v.len()].p)
        });
        out.push((format!("pursuit seed {seed} ({} MAVs)", starts.len()), f.min_distance_m));
    }
    for (name, d) in &out {
        eprintln!("{} | {name} | {d:.3} m", link.name);
    }
    out
}

/// Two MAVs told to swap places through each other at full speed (ideal link).
#[test]
fn head_on_mavs_keep_the_separation() {
    let f = fly(&companions(&HEAD_ON), &IDEAL, 20.0, |i, _, v| {
        charge(&v[i].p, &HEAD_ON[1 - i])
    });
    eprintln!("head-on, ideal link: {:.3} m", f.min_distance_m);
    assert!(
        f.min_distance_m >= IDEAL_M,
        "head-on: vehicles {:.3} m apart (design point {IDEAL_M} m)",
        f.min_distance_m
    );
}

/// Eight MAVs on a ring told to fly to its centre, and random fleets told to fly at each other
/// (ideal link).
#[test]
fn converging_fleets_keep_the_separation() {
    for (name, d) in cooperative_scenarios(&IDEAL) {
        assert!(
            d >= IDEAL_M,
            "{name}, ideal link: vehicles {d:.3} m apart (design point {IDEAL_M} m)"
        );
    }
}

/// The same fleets with the states at 10 Hz, 100–300 ms late, with loss bursts.
#[test]
fn degraded_links_keep_the_separation() {
    for link in &DEGRADED {
        for (name, d) in cooperative_scenarios(link) {
            assert!(
                d >= SEPARATION_M,
                "{name}, {}: vehicles {d:.3} m apart (limit {SEPARATION_M} m)",
                link.name
            );
        }
    }
}

/// A teammate hovering in its slot goes silent (companion or link dead, the autopilot holding
/// its last reference) while a neighbour is steered into that slot at full speed: the
/// neighbour holds (reported) and never comes within the separation, on every link, whenever
/// the silence starts (before the fix: forgotten after `teammate_stale_s` and flown through).
#[test]
fn a_silent_teammate_is_not_flown_into() {
    let slot = [0.0, 0.0, 8.0];
    for link in std::iter::once(&IDEAL).chain(&DEGRADED) {
        for silent_after_s in [0.5, 1.0, 2.0, 3.0, 5.0] {
            let mavs = [
                Mav {
                    start: slot,
                    pilot: Pilot::Companion,
                    silent_after_s: Some(silent_after_s),
                },
                Mav {
                    start: [-15.0, 0.5, 8.0],
                    pilot: Pilot::Companion,
                    silent_after_s: None,
                },
            ];
            let f = fly(&mavs, link, 20.0, |i, _, v| {
                if i == 0 { hold_at(&slot) } else { charge(&v[i].p, &slot) }
            });
            eprintln!(
                "{} | silent after {silent_after_s} s | {:.3} m",
                link.name, f.min_distance_m
            );
            assert!(
                f.min_distance_m >= SEPARATION_M,
                "{}, silent after {silent_after_s} s: vehicles {:.3} m apart",
                link.name,
                f.min_distance_m
            );
            assert!(
                f.interventions[1].contains(&Intervention::TeammateSilent),
                "{}: the neighbour's filter did not report the silent teammate: {:?}",
                link.name,
                f.interventions[1]
            );
        }
    }
}

/// A teammate without the filter (Land/RTL, a pilot, a failsafe) flies head-on at 2 m/s (the
/// review's case) and up to the speed limit through a hovering MAV's position, straight or
/// 1 m off its line; and through a MAV that is itself flying toward it. The filtered MAV takes
/// the whole gap and backs away (until the intruder is 20 m past its start).
#[test]
fn an_unfiltered_intruder_is_avoided() {
    let here = [0.0, 0.0, 8.0];
    let cases = [
        ("straight, hovering", 0.0, false),
        ("1 m off the line, hovering", 1.0, false),
        ("straight, flying toward it", 0.0, true),
    ];
    for link in std::iter::once(&IDEAL).chain(&DEGRADED) {
        for (speed_mps, (name, offset_m, toward)) in [2.0, 3.5, 5.0]
            .into_iter()
            .flat_map(|s| cases.iter().map(move |c| (s, *c)))
        {
            let mavs = [
                Mav {
                    start: here,
                    pilot: Pilot::Companion,
                    silent_after_s: None,
                },
                Mav {
                    start: [-20.0, offset_m, 8.0],
                    pilot: Pilot::Unfiltered {
                        velocity_enu_mps: [speed_mps, 0.0, 0.0],
                    },
                    silent_after_s: None,
                },
            ];
            let f = fly(&mavs, link, 40.0 / speed_mps + 2.0, |_, _, v| {
                if toward {
                    charge(&v[0].p, &[-30.0, 0.0, 8.0])
                } else {
                    hold_at(&here)
                }
            });
            eprintln!(
                "{} | unfiltered intruder at {speed_mps} m/s, {name} | {:.3} m",
                link.name, f.min_distance_m
            );
            assert!(
                f.min_distance_m >= SEPARATION_M,
                "unfiltered intruder at {speed_mps} m/s, {name}, {}: vehicles {:.3} m apart",
                link.name,
                f.min_distance_m
            );
        }
    }
}

/// MAVs that find themselves inside the separation (a position jump, a teammate appearing
/// close) are pushed out at a speed, not only by a reference behind them: two cooperating MAVs
/// 2 m apart, and a MAV 2 m from an unfiltered hovering teammate, are ≥ 3 m apart within 1 s
/// (4.10 / 3.49 m; without `AWAY_GAIN_PER_S`: 3.01 / 2.80 m) with no planner asking for it
/// (each planner holds its own start), and stay so.
#[test]
fn mavs_inside_the_separation_are_pushed_out() {
    let starts = [[0.0, 0.0, 8.0], [2.0, 0.0, 8.0]];
    for (name, unfiltered) in [
        ("two cooperating MAVs", false),
        ("an unfiltered hovering teammate", true),
    ] {
        let mut mavs = companions(&starts);
        if unfiltered {
            mavs[1].pilot = Pilot::Unfiltered {
                velocity_enu_mps: [0.0; 3],
            };
        }
        let soon = fly(&mavs, &IDEAL, 1.0, |i, _, _| hold_at(&starts[i]));
        let later = fly(&mavs, &IDEAL, 10.0, |i, _, _| hold_at(&starts[i]));
        eprintln!(
            "inside, {name}: {:.3} m after 1 s, {:.3} m after 10 s",
            soon.final_distance_m, later.final_distance_m
        );
        assert!(
            soon.final_distance_m >= SEPARATION_M && later.final_distance_m >= SEPARATION_M,
            "{name}: {:.3} m after 1 s, {:.3} m after 10 s",
            soon.final_distance_m,
            later.final_distance_m
        );
    }
}

/// At the geofence (review s6 m3): a MAV hovering 2 m inside the 40 m fence, an unfiltered
/// teammate flying at it from inside at 2 m/s, 1–3 m off the line: the pull-back slides along
/// the fence instead of being clamped back toward the teammate. Straight on the line the MAV
/// is pinned (nowhere to go inside the fence): the filter reports `ClosingUnresolved`.
#[test]
fn at_the_fence_the_pull_back_slides_along_it() {
    let here = [38.0, 0.0, 8.0];
    for offset_m in [0.0, 1.0, 3.0] {
        let mavs = [
            Mav {
                start: here,
                pilot: Pilot::Companion,
                silent_after_s: None,
            },
            Mav {
                start: [20.0, offset_m, 8.0],
                pilot: Pilot::Unfiltered {
                    velocity_enu_mps: [2.0, 0.0, 0.0],
                },
                silent_after_s: None,
            },
        ];
        let f = fly(&mavs, &IDEAL, 14.0, |_, _, _| hold_at(&here));
        let unresolved = f.interventions[0].contains(&Intervention::ClosingUnresolved);
        eprintln!(
            "fence edge, intruder {offset_m} m off the line | {:.3} m | unresolved reported: {unresolved}",
            f.min_distance_m
        );
        if offset_m == 0.0 {
            assert!(
                unresolved,
                "pinned at the fence and not reported: {:?}",
                f.interventions[0]
            );
        } else {
            assert!(
                f.min_distance_m >= SEPARATION_M,
                "intruder {offset_m} m off the line: vehicles {:.3} m apart",
                f.min_distance_m
            );
        }
    }
}

/// Liveness (review s6 m6): MAVs told to swap places through each other do not stop face to
/// face for good: each turns part of what the closing bound takes off to its right, so they
/// pass, keep the separation and reach their goals — two head-on, two crossing at right angles
/// through the same point, on the ideal and the worst link (before: stopped 3.5 m apart, 16.75 m
/// short of the goal). Four across a square's diagonals still lock up (docs/formation.md).
#[test]
fn mavs_with_crossing_goals_pass_each_other() {
    let cross = [[-15.0, 0.0, 8.0], [0.0, -15.0, 8.0]];
    for link in [&IDEAL, &DEGRADED[3]] {
        for (name, starts, goals) in [
            ("two head-on", HEAD_ON.to_vec(), vec![HEAD_ON[1], HEAD_ON[0]]),
            (
                "two at right angles",
                cross.to_vec(),
                vec![[15.0, 0.0, 8.0], [0.0, 15.0, 8.0]],
            ),
        ] {
            let f = fly(&companions(&starts), link, 30.0, |i, _, _| hold_at(&goals[i]));
            let worst = f
                .final_positions_enu_m
                .iter()
                .zip(&goals)
                .map(|(p, g)| dist(p, g))
                .fold(0.0, f64::max);
            eprintln!(
                "{} | crossing, {name} | {:.3} m | farthest from its goal after 30 s {worst:.2} m",
                link.name, f.min_distance_m
            );
            assert!(
                f.min_distance_m >= SEPARATION_M,
                "{name}, {}: {:.3} m",
                link.name,
                f.min_distance_m
            );
            assert!(
                worst < 0.5,
                "{name}, {}: a MAV is {worst:.2} m from its goal after 30 s",
                link.name
            );
        }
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

/// A column flying at 1.5 m/s, 8 m apart: the position at `t` of MAV `i` starting at `starts[i]`.
fn column_at(starts: &[[f64; 3]], i: usize, t: f64) -> Setpoint {
    let u = [1.5, 0.0, 0.0];
    Setpoint {
        position_enu_m: [0, 1, 2].map(|a| starts[i][a] + u[a] * t),
        velocity_enu_mps: u,
        yaw_ned_rad: 0.0,
    }
}

const COLUMN: [[f64; 3]; 2] = [[-14.0, 0.0, 8.0], [-6.0, 0.0, 8.0]];
const COLUMN_SILENT_AT_S: f64 = 5.0;
/// The most a holding MAV may be moved by a silent teammate's phantom (review s7 N1: 29 m
/// before the fix, to the fence).
const HOLD_DRIFT_M: f64 = 5.0;

/// Review s7 N1: the rear MAV of a column at 1.5 m/s goes silent (its companion dies) while its
/// autopilot flies on at its last velocity for 3 s (ArduPilot Guided's `GUID_TIMEOUT`) or 1 s
/// (PX4's `COM_OF_LOSS_T`) and then brakes to a stop. The front MAV holds: it keeps the
/// separation, and the silent teammate's last velocity does not drive it away for good (its
/// extrapolation stops after the autopilot's timeout and braking time, and so does its
/// approach speed).
#[test]
fn a_teammate_silent_while_moving_does_not_drive_its_neighbour_away() {
    for link in [&IDEAL, &DEGRADED[3]] {
        for (name, keeps_velocity_s) in [("AP-like 3 s", 3.0), ("PX4-like 1 s", 1.0)] {
            let mut mavs = companions(&COLUMN);
            mavs[0].silent_after_s = Some(COLUMN_SILENT_AT_S);
            let faults = Faults {
                keeps_velocity_s,
                drift_from_s: COLUMN_SILENT_AT_S,
                ..Faults::default()
            };
            let f = fly_with(&mavs, link, &faults, 40.0, |i, t, _| column_at(&COLUMN, i, t));
            eprintln!(
                "{} | silent while moving, {name} | {:.3} m | front MAV drift {:.2} m",
                link.name, f.min_distance_m, f.drift_m[1]
            );
            assert!(
                f.min_distance_m >= SEPARATION_M,
                "{name}, {}: vehicles {:.3} m apart",
                link.name,
                f.min_distance_m
            );
            assert!(
                f.drift_m[1] < HOLD_DRIFT_M,
                "{name}, {}: the holding MAV was driven {:.2} m (limit {HOLD_DRIFT_M} m)",
                link.name,
                f.drift_m[1]
            );
            assert!(f.interventions[1].contains(&Intervention::TeammateSilent));
        }
    }
}

/// Review s7 N1: a network partition, every companion alive but no state crossing, with the
/// column at 1.5 m/s: both MAVs hold, keep the separation and stay near where they were
/// (before the fix: driven to the fence).
#[test]
fn a_network_partition_holds_without_scattering() {
    for link in [&IDEAL, &DEGRADED[3]] {
        let faults = Faults {
            partition_after_s: Some(COLUMN_SILENT_AT_S),
            drift_from_s: COLUMN_SILENT_AT_S,
            ..Faults::default()
        };
        let f = fly_with(&companions(&COLUMN), link, &faults, 40.0, |i, t, _| {
            column_at(&COLUMN, i, t)
        });
        eprintln!(
            "{} | partition, column | {:.3} m | drift {:.2} / {:.2} m",
            link.name, f.min_distance_m, f.drift_m[0], f.drift_m[1]
        );
        assert!(
            f.min_distance_m >= SEPARATION_M,
            "partition, {}: vehicles {:.3} m apart",
            link.name,
            f.min_distance_m
        );
        for (i, d) in f.drift_m.iter().enumerate() {
            assert!(
                *d < HOLD_DRIFT_M,
                "partition, {}: MAV {i} was driven {d:.2} m (limit {HOLD_DRIFT_M} m)",
                link.name
            );
            assert!(f.interventions[i].contains(&Intervention::TeammateSilent));
        }
    }
}

/// Review s7 N2: silence is decided on each companion's own receipt clock, so a 2 s offset
/// between the companions' clocks (one MAV's states stamped 2 s in the other's future, the
/// other's 2 s in its past) does not hold the fleet: two MAVs swapping places pass each other
/// and reach their goals, never holding (before: a permanent fleet-wide hold).
#[test]
fn a_clock_offset_between_companions_does_not_hold_the_fleet() {
    for base in [&IDEAL, &DEGRADED[3]] {
        let link = Link {
            clock_offset_s: 2.0,
            ..*base
        };
        let goals = [HEAD_ON[1], HEAD_ON[0]];
        let f = fly(&companions(&HEAD_ON), &link, 30.0, |i, _, _| hold_at(&goals[i]));
        let worst = f
            .final_positions_enu_m
            .iter()
            .zip(&goals)
            .map(|(p, g)| dist(p, g))
            .fold(0.0, f64::max);
        eprintln!(
            "{}, clocks 2 s apart | {:.3} m | held {:?} | farthest from its goal {worst:.2} m",
            base.name, f.min_distance_m, f.held_fraction
        );
        assert!(
            f.min_distance_m >= SEPARATION_M,
            "{}: {:.3} m",
            base.name,
            f.min_distance_m
        );
        assert!(
            f.held_fraction.iter().all(|h| *h == 0.0),
            "{}: held for a 2 s clock offset: {:?}",
            base.name,
            f.held_fraction
        );
        assert!(worst < 0.5, "{}: a MAV is {worst:.2} m from its goal", base.name);
    }
}

/// Review s7 N2: on the tests' worst link (10 Hz, 300 ms, loss bursts of 0.1–0.6 s) cooperating
/// MAVs hold for a silent teammate in under 2 % of their ticks (the review's port of the
/// 0.5 s stamp rule: 26–35 % for the ring of 8), and MAVs swapping places still reach their
/// goals.
#[test]
fn a_degraded_link_rarely_holds_a_cooperating_fleet() {
    const MAX_HELD: f64 = 0.02;
    let link = &DEGRADED[3];
    let cross = [[-15.0, 0.0, 8.0], [0.0, -15.0, 8.0]];
    for (name, starts, goals) in [
        ("two head-on", HEAD_ON.to_vec(), vec![HEAD_ON[1], HEAD_ON[0]]),
        (
            "two at right angles",
            cross.to_vec(),
            vec![[15.0, 0.0, 8.0], [0.0, 15.0, 8.0]],
        ),
    ] {
        let f = fly(&companions(&starts), link, 30.0, |i, _, _| hold_at(&goals[i]));
        let worst = f
            .final_positions_enu_m
            .iter()
            .zip(&goals)
            .map(|(p, g)| dist(p, g))
            .fold(0.0, f64::max);
        let held = f.held_fraction.iter().copied().fold(0.0, f64::max);
        eprintln!(
            "{} | {name} | held {:.2} % | farthest from its goal {worst:.2} m",
            link.name,
            held * 100.0
        );
        assert!(held < MAX_HELD, "{name}: held {:.2} % of the ticks", held * 100.0);
        assert!(worst < 0.5, "{name}: a MAV is {worst:.2} m from its goal after 30 s");
    }
    let f = fly(&companions(&ring()), link, 20.0, |i, _, v| {
        charge(&v[i].p, &[0.0, 0.0, 8.0])
    });
    let held = f.held_fraction.iter().copied().fold(0.0, f64::max);
    eprintln!("{} | ring of 8 | held {:.2} % (worst MAV)", link.name, held * 100.0);
    assert!(
        held < MAX_HELD,
        "ring of 8: a MAV held {:.2} % of the ticks",
        held * 100.0
    );
    assert!(f.min_distance_m >= SEPARATION_M, "ring of 8: {:.3} m", f.min_distance_m);
}
