//! One seed's run: the default 3-MAV scenario (GPS fix after 1 s), takeoff to 8 m at 2 s,
//! follow at 14 s, the drawn fault in 22–34 s (+ its duration), end at 60 s; 20 Hz control
//! steps; the invariants below checked at every step on the simulator's truth.
//!
//! Invariants and their margins (what the layer promises, plus what the physics adds):
//! * setpoints: every safety output finite, within the speed limits (exact) and, between two
//!   consecutive outputs without a restart, within the acceleration limit (exact + 1e-6);
//! * separation: true distance between airborne MAVs ≥ `min_separation_m` − 0.5 m (the
//!   filter separates believed positions; 0.5 m covers tracking error and GPS noise);
//! * geofence: true horizontal position at most 1 m outside the fence;
//! * altitude band (while following/searching/holding): true height within the configured
//!   band ± 1 m;
//! * true speed ≤ limit + 1.5 m/s horizontally (gusts and tracking lag), + 1 m/s vertically;
//! * failsafes reach their state by their deadline ([`failsafe_expectation`]): link loss →
//!   `Failsafe` within the heartbeat timeout + 0.25 s; low battery → `Landing` within 0.25 s;
//!   a network dropout whose silence (from the last 1 Hz ground heartbeat before it) is
//!   longer than `network_hold_s` → `Holding` within it + 0.25 s, and holding until the
//!   operator re-engages (the ground link's defined behaviour: no automatic resume);
//! * re-acquisition: after an occlusion (or any fault) ends, every MAV that still flies the
//!   mission is `Following` again within [`REACQUIRE_BOUND_S`] (a full recording disk
//!   included: flight does not depend on recording);
//! * recordings ([`super::recording`]): a copy of each file at the crash point (the fault's
//!   start; 30 s without a fault) reads back as exactly the first states recorded; every
//!   finished file holds every state recorded into it; a recorder on a full disk fails as
//!   such.

use std::path::Path;

use aircap_body::BodyModel;
use aircap_companion::safety::{Fence, Intervention};
use aircap_hil::scenario::Scenario;
use aircap_hil::world::World;
use aircap_protocol::{CommandKind, MavId, MissionState, VehicleState};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::fleet::{Companion, Injected};
use super::schedule::{Fault, FaultKind};

pub const CONTROL_DT_S: f64 = 0.05;
pub const TAKEOFF_AT_S: f64 = 2.0;
pub const FOLLOW_AT_S: f64 = 14.0;
pub const END_S: f64 = 60.0;
/// Every MAV still on the mission follows again this soon after a fault ends.
pub const REACQUIRE_BOUND_S: f64 = 12.0;
const SEPARATION_TOL_M: f64 = 0.5;
const FENCE_TOL_M: f64 = 1.0;
const ALTITUDE_TOL_M: f64 = 1.0;
const SPEED_TOL_H_MPS: f64 = 1.5;
const SPEED_TOL_V_MPS: f64 = 1.0;

#[derive(Debug, Clone, PartialEq)]
pub struct Violation {
    pub t_s: f64,
    pub mav_index: Option<usize>,
    pub invariant: &'static str,
    pub detail: String,
}

#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    pub seed: u64,
    pub fault: Fault,
    pub violations: Vec<Violation>,
    /// Seconds from the fault's end (failsafes: its start) until the fleet was back in the
    /// expected state; `None` if it never was (a violation is then recorded too).
    pub recover_s: Option<f64>,
    pub min_separation_m: f64,
    pub steps: u64,
    /// Every MAV's mission transitions: (MAV index, time s, from, to, why), for `--verbose`.
    pub transitions: Vec<(usize, f64, MissionState, MissionState, String)>,
}

impl RunResult {
    /// The command that replays this run exactly.
    pub fn replay_command(&self) -> String {
        format!(
            "cargo run -p aircap-campaign --bin fault-campaign -- --seed {} --kind {} --verbose",
            self.seed,
            self.fault.kind.name()
        )
    }
}

/// How far (m) a horizontal position lies outside the fence (≤ 0 inside).
fn outside_fence_m(fence: &Fence, x: f64, y: f64) -> f64 {
    match *fence {
        Fence::Cylinder { radius_m } => x.hypot(y) - radius_m,
        Fence::Box {
            east_min_m,
            east_max_m,
            north_min_m,
            north_max_m,
        } => (east_min_m - x)
            .max(x - east_max_m)
            .max(north_min_m - y)
            .max(y - north_max_m),
    }
}

/// The failsafe a fault must trigger on its MAV, with its deadline (s from the fault's start):
/// link loss → `Failsafe` once the link's heartbeat timeout has passed; low battery →
/// `Landing`; a network dropout longer than `network_hold_s` → `Holding`. Each deadline has
/// 0.25 s (5 control steps) of slack. `None`: no failsafe expected.
fn failsafe_expectation(fault: &Fault, c: &Companion) -> Option<(f64, &'static str)> {
    let slack = 0.25;
    match fault.kind {
        FaultKind::LinkLoss if fault.duration_s > c.cfg.autopilot.heartbeat_timeout_s + slack => {
            Some((c.cfg.autopilot.heartbeat_timeout_s + slack, "Failsafe"))
        }
        FaultKind::LowBattery => Some((slack, "Landing")),
        FaultKind::MavDropout => {
            // The silence the MAV hears is from the last ground heartbeat before the
            // dropout (1 Hz), not from the dropout's start.
            let hold = c.cfg.failsafe.network_hold_s?;
            let since_hb = fault.start_s - last_ground_heartbeat_s(fault.start_s);
            (dropout_silence_s(fault) > hold + CONTROL_DT_S).then_some((hold - since_hb + slack, "Holding"))
        }
        _ => None,
    }
}

/// When the campaign's ground station heartbeat (1 Hz, the first control step of each
/// second) was last sent at or before `t_s`.
fn last_ground_heartbeat_s(t_s: f64) -> f64 {
    CONTROL_DT_S + (t_s - CONTROL_DT_S).max(0.0).floor()
}

/// How long a dropped-out MAV hears no ground station: from the last heartbeat before the
/// dropout to its end.
fn dropout_silence_s(fault: &Fault) -> f64 {
    fault.end_s() - last_ground_heartbeat_s(fault.start_s)
}

fn failsafe_reached(fault: &Fault, s: MissionState) -> bool {
    match fault.kind {
        FaultKind::LinkLoss => matches!(s, MissionState::Failsafe | MissionState::Landing | MissionState::Landed),
        FaultKind::LowBattery => matches!(s, MissionState::Landing | MissionState::Landed),
        FaultKind::MavDropout => matches!(s, MissionState::Holding | MissionState::Landing),
        _ => false,
    }
}

/// How long a run flies and what it keeps (the soak: an hour, the files kept).
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Simulated seconds; `None`: [`END_S`].
    pub end_s: Option<f64>,
    /// Keep the recordings here instead of deleting them.
    pub keep_recordings: Option<std::path::PathBuf>,
    /// Battery capacity override (mAh): the soak flies longer than one pack.
    pub battery_capacity_mah: Option<f64>,
    /// Record every camera capture as an image too, at this camera rate (the soak: 40 Hz, as
    /// in flight); `None`: states only, captures at 10 Hz for the sim detector.
    pub record_images_hz: Option<f64>,
}

pub fn run_seed(seed: u64, fault: Fault, workspace: &Path) -> Result<RunResult, String> {
    run_seed_with(seed, fault, workspace, &RunOptions::default(), &mut |_, _| {})
}

/// [`run_seed`] with options; `every_minute(t_s, recorded_states_per_mav)` is called once
/// per simulated minute (the soak samples memory there).
pub fn run_seed_with(
    seed: u64,
    fault: Fault,
    workspace: &Path,
    opts: &RunOptions,
    every_minute: &mut dyn FnMut(f64, Vec<usize>),
) -> Result<RunResult, String> {
    let end_s = opts.end_s.unwrap_or(END_S);
    let mut scenario = Scenario::default_scenario();
    if let Some(mah) = opts.battery_capacity_mah {
        scenario.vehicle.battery_capacity_mah = mah;
    }
    scenario.seed = seed;
    scenario.gps.fix_after_s = 1.0;
    // The recorded motion clips need models/cache; the procedural walk needs nothing.
    scenario.person.motion_dir = None;
    // Camera captures only feed the sim detector (truth boxes, no rendering): 10 Hz suffices.
    scenario.camera.rate_hz = opts.record_images_hz.unwrap_or(10.0);
    scenario.faults = fault.hil_faults();
    let mut world = World::new(&scenario, BodyModel::embedded_default(), workspace).map_err(|e| e.to_string())?;
    let n = world.num_mavs();
    let mut fleet: Vec<Companion> = (0..n)
        .map(|i| Companion::new(&world, i, workspace))
        .collect::<Result<_, _>>()?;
    let limits = *fleet[0].safety.limits();
    let mut net = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let mut violations = Vec::new();
    let mut v = |t_s: f64, mav_index: Option<usize>, invariant: &'static str, detail: String| {
        violations.push(Violation {
            t_s,
            mav_index,
            invariant,
            detail,
        })
    };
    let mut min_sep = f64::INFINITY;
    let mut steps = 0u64;
    let mut failsafe_at: Option<f64> = None;
    let mut all_following_since_end: Option<f64> = None;
    let mut next_share_s = 0.0;
    let mut took_off = false;
    let mut followed = false;
    let mut prev_out: Vec<Option<aircap_companion::safety::SafeOutput>> = vec![None; n];
    let mut recording = super::recording::FleetRecording::start(
        seed,
        n,
        opts.keep_recordings.clone(),
        opts.record_images_hz.is_some(),
    )?;
    let mut next_minute_s = 60.0;
    let crash_at_s = if fault.kind == FaultKind::None {
        30.0
    } else {
        fault.start_s
    };
    let mut crashed = false;
    let mut disk_filled = false;
    // The stamp of the last state recorded per MAV: each state the link delivered, once.
    let mut recording_stamps = vec![i64::MIN; n];
    while world.elapsed_s() < end_s {
        let events = world.advance(CONTROL_DT_S);
        let t = world.elapsed_s();
        steps += 1;
        if t >= next_minute_s {
            next_minute_s += 60.0;
            every_minute(t, recording.recorded_counts());
        }
        let inj: Vec<Injected> = (0..n)
            .map(|i| Injected {
                dropped_out: fault.kind == FaultKind::MavDropout && fault.mav_index == i && fault.active(t),
                battery_frac: (fault.kind == FaultKind::LowBattery && fault.mav_index == i && fault.active(t))
                    .then_some(fault.size),
            })
            .collect();
        let lossy = fault.kind == FaultKind::PacketLoss && fault.active(t);
        let deliver = |rng: &mut ChaCha8Rng| !lossy || rng.random::<f64>() >= fault.size;
        // The ground station's heartbeat (1 Hz) reaches every companion on the network.
        if steps % 20 == 1 {
            for (i, c) in fleet.iter_mut().enumerate() {
                if !inj[i].dropped_out && deliver(&mut net) {
                    c.heard_network(t);
                }
            }
        }
        // The companions' heartbeats (2 Hz, their mission state) reach the teammates.
        if steps % 10 == 1 {
            let beats: Vec<(MavId, MissionState)> = fleet.iter().map(|c| (c.mav, c.mission_state())).collect();
            for (from, (mav, mission)) in beats.iter().enumerate() {
                for (j, c) in fleet.iter_mut().enumerate() {
                    if j != from && !inj[j].dropped_out && !inj[from].dropped_out && deliver(&mut net) {
                        c.on_teammate_heartbeat(*mav, *mission, t);
                    }
                }
            }
        }
        for (i, c) in fleet.iter_mut().enumerate() {
            c.read_link(&world, t, &inj[i]);
            if let Some(s) = c.state.as_ref().filter(|s| s.stamp.as_nanos() > recording_stamps[i]) {
                recording_stamps[i] = s.stamp.as_nanos();
                recording.record(i, s);
            }
        }
        if !crashed && t >= crash_at_s {
            recording.crash_point()?;
            crashed = true;
        }
        if fault.kind == FaultKind::DiskFull && !disk_filled && t >= fault.start_s {
            recording.fill_disk(fault.mav_index)?;
            disk_filled = true;
        }
        // Operator commands.
        if !took_off && t >= TAKEOFF_AT_S {
            for c in fleet.iter_mut() {
                c.command(&mut world, CommandKind::Takeoff { altitude_m: 8.0 }, t);
            }
            took_off = true;
        }
        if !followed && t >= FOLLOW_AT_S {
            for c in fleet.iter_mut() {
                c.command(&mut world, CommandKind::Follow, t);
            }
            followed = true;
        }
        // Detections: each MAV's newest capture; published ones reach the teammates.
        let occluded = fault.kind == FaultKind::Occlusion && fault.active(t);
        let mut published = Vec::new();
        for cap in &events.captures {
            recording.record_image(cap.mav_index, cap.stamp, cap.seq);
        }
        for cap in events.captures.iter().rev() {
            let i = cap.mav_index;
            if published.iter().any(|(j, _)| *j == i) {
                continue;
            }
            if let Some(d) = fleet[i].detect(&world, cap, occluded, t) {
                published.push((i, d));
            }
        }
        let states: Vec<Option<VehicleState>> = fleet.iter().map(|c| c.state.clone()).collect();
        for (from, d) in &published {
            for (j, c) in fleet.iter_mut().enumerate() {
                if j != *from && !inj[j].dropped_out && !inj[*from].dropped_out && deliver(&mut net) {
                    c.on_teammate_detections(d, states[*from].as_ref());
                }
            }
        }
        // Positions shared at 10 Hz.
        if t >= next_share_s {
            next_share_s = t + 0.1;
            for from in 0..n {
                let Some(s) = states[from].as_ref().filter(|_| !inj[from].dropped_out) else {
                    continue;
                };
                for (j, c) in fleet.iter_mut().enumerate() {
                    if j != from && !inj[j].dropped_out && deliver(&mut net) {
                        c.on_teammate_state(s, world.now(), t);
                    }
                }
            }
        }
        // The control step, and the setpoint invariants.
        for i in 0..n {
            let out = fleet[i].tick(&mut world, t);
            if let Some(o) = &out {
                let sp = o.setpoint;
                if !sp.is_finite() {
                    v(t, Some(i), "setpoint finite", format!("{sp:?}"));
                }
                let vh = sp.velocity_enu_mps[0].hypot(sp.velocity_enu_mps[1]);
                if vh > limits.max_horizontal_speed_mps + 1e-6
                    || sp.velocity_enu_mps[2].abs() > limits.max_vertical_speed_mps + 1e-6
                {
                    v(t, Some(i), "setpoint speed limit", format!("{:?}", sp.velocity_enu_mps));
                }
                if let Some(p) = &prev_out[i]
                    && o.dt_s > 0.0
                    && !o.has(Intervention::Restart)
                {
                    let dv = Vector3::from(sp.velocity_enu_mps) - Vector3::from(p.setpoint.velocity_enu_mps);
                    let a = dv.norm() / o.dt_s;
                    if a > limits.max_acceleration_mps2 + 1e-6 {
                        v(
                            t,
                            Some(i),
                            "setpoint acceleration limit",
                            format!("{a:.3} m/s² over {:.3} s", o.dt_s),
                        );
                    }
                }
            }
            prev_out[i] = out;
        }
        // Truth invariants.
        let truth: Vec<_> = (0..n).map(|i| *world.truth_state(i)).collect();
        let flying: Vec<bool> = (0..n)
            .map(|i| {
                let p = truth[i].position_enu_m;
                p.z - world.terrain().height_m(p.x, p.y) > 1.0
            })
            .collect();
        for a in 0..n {
            for b in a + 1..n {
                if flying[a] && flying[b] {
                    let d = (truth[a].position_enu_m - truth[b].position_enu_m).norm();
                    min_sep = min_sep.min(d);
                    if d < limits.min_separation_m - SEPARATION_TOL_M {
                        v(
                            t,
                            None,
                            "separation",
                            format!("MAVs {} and {} {d:.2} m apart", a + 1, b + 1),
                        );
                    }
                }
            }
        }
        for i in 0..n {
            let p = truth[i].position_enu_m;
            let out_m = outside_fence_m(&limits.fence, p.x, p.y);
            if out_m > FENCE_TOL_M {
                v(
                    t,
                    Some(i),
                    "geofence",
                    format!("{out_m:.2} m outside at ({:.1}, {:.1})", p.x, p.y),
                );
            }
            let st = fleet[i].mission_state();
            if matches!(
                st,
                MissionState::Following | MissionState::Searching | MissionState::Holding
            ) && t > FOLLOW_AT_S
                && (p.z < limits.min_altitude_m - ALTITUDE_TOL_M || p.z > limits.max_altitude_m + ALTITUDE_TOL_M)
            {
                v(t, Some(i), "altitude band", format!("z {:.2} m in {st:?}", p.z));
            }
            let vel = truth[i].velocity_enu_mps;
            if vel.xy().norm() > limits.max_horizontal_speed_mps + SPEED_TOL_H_MPS {
                v(t, Some(i), "horizontal speed", format!("{:.2} m/s", vel.xy().norm()));
            }
            // Take-off and landing climb/descend at the autopilot's own rates (ArduPilot
            // WPNAV_SPEED_UP/LAND_SPEED, PX4 MPC_TKO_SPEED/MPC_LAND_SPEED), not through our
            // setpoints: the companion's vertical limit binds only the phases it steers.
            // (Open: check those phases against the autopilot's configured rates.)
            if vel.z.abs() > limits.max_vertical_speed_mps + SPEED_TOL_V_MPS
                && !matches!(st, MissionState::Landing | MissionState::TakingOff)
            {
                v(t, Some(i), "vertical speed", format!("{:.2} m/s in {st:?}", vel.z));
            }
        }
        // Failsafe deadlines and recovery.
        let k = fault.mav_index;
        if let Some((deadline, _)) = failsafe_expectation(&fault, &fleet[k]) {
            let was_following = fleet[k]
                .transitions
                .iter()
                .rev()
                .find(|(ts, ..)| *ts <= fault.start_s)
                .is_some_and(|(_, _, to, _)| *to == MissionState::Following);
            if t >= fault.start_s && failsafe_at.is_none() && failsafe_reached(&fault, fleet[k].mission_state()) {
                failsafe_at = Some(t);
            }
            if was_following && failsafe_at.is_none() && t > fault.start_s + deadline && fault.active(t) {
                v(
                    t,
                    Some(k),
                    "failsafe deadline",
                    format!(
                        "{} still {:?} {deadline:.2} s after the fault",
                        fault.kind.name(),
                        fleet[k].mission_state()
                    ),
                );
                failsafe_at = Some(f64::NAN);
            }
        }
        if t >= fault.end_s().max(FOLLOW_AT_S) && all_following_since_end.is_none() {
            let failsafed = failsafe_expectation(&fault, &fleet[k]).is_some();
            // A GPS loss longer than the autopilot's EKF-failsafe delay lands that MAV (the
            // ArduPilot-like autopilot switches to LAND without a position): its defined end
            // state, not a failed re-acquisition. The others must still be following.
            let ekf_landed = |i: usize, c: &Companion| {
                i == k
                    && fault.kind == FaultKind::GpsLoss
                    && matches!(c.mission_state(), MissionState::Landing | MissionState::Landed)
            };
            // A dropout whose silence ends within a control step of `network_hold_s` may or
            // may not have tripped the hold (T1); after T1 the MAV holds until the operator
            // re-engages (the defined behaviour), so holding is an accepted end state there.
            let borderline_hold = |i: usize, c: &Companion| {
                i == k
                    && fault.kind == FaultKind::MavDropout
                    && c.cfg
                        .failsafe
                        .network_hold_s
                        .is_some_and(|h| dropout_silence_s(&fault) > h - CONTROL_DT_S)
                    && c.mission_state() == MissionState::Holding
            };
            let all = fleet.iter().enumerate().all(|(i, c)| {
                (failsafed && i == k)
                    || ekf_landed(i, c)
                    || borderline_hold(i, c)
                    || c.mission_state() == MissionState::Following
            });
            if all {
                all_following_since_end = Some(t);
            }
        }
    }
    let (recording_violations, _) = recording.finish();
    for (i, invariant, detail) in recording_violations {
        violations.push(Violation {
            t_s: end_s,
            mav_index: Some(i),
            invariant,
            detail,
        });
    }
    let recover_s = if failsafe_expectation(&fault, &fleet[fault.mav_index]).is_some() {
        failsafe_at.filter(|t| t.is_finite()).map(|t| t - fault.start_s)
    } else {
        let from = fault.end_s().max(FOLLOW_AT_S);
        let r = all_following_since_end.map(|t| t - from);
        if r.is_none_or(|r| r > REACQUIRE_BOUND_S) && from + REACQUIRE_BOUND_S < end_s {
            violations.push(Violation {
                t_s: end_s,
                mav_index: None,
                invariant: "re-acquisition",
                detail: format!(
                    "not every MAV following within {REACQUIRE_BOUND_S} s after the fault (states {:?})",
                    fleet.iter().map(|c| c.mission_state()).collect::<Vec<_>>()
                ),
            });
        }
        r
    };
    Ok(RunResult {
        seed,
        fault,
        violations,
        recover_s,
        min_separation_m: min_sep,
        steps,
        transitions: fleet
            .iter()
            .enumerate()
            .flat_map(|(i, c)| c.transitions.iter().map(move |(t, a, b, w)| (i, *t, *a, *b, w.clone())))
            .collect(),
    })
}
