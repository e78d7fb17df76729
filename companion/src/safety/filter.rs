//! The setpoint filter: desired setpoint in, safe setpoint out, one step per control tick.
//!
//! The output is a reference that moves at most at the speed and acceleration limits toward
//! the (fenced) desired position, so the autopilot's own position controller is never asked
//! to jump. Priorities, highest first: geofence and altitude band, separation from
//! teammates (between the vehicles: closing speed and lead bounded by the stopping distance,
//! see `closing.rs`; and between the reference and the teammates), speed limits,
//! acceleration limit. Lower ones yield only when a higher one
//! intervened, and every intervention is reported.

use aircap_protocol::Timestamp;
use nalgebra::Vector3;

use super::Setpoint;
use super::closing;
use super::limits::Limits;
use super::teammate::{MateView, Teammate};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Intervention {
    /// The desired or the stepped position was outside the fence / altitude band.
    Fence,
    /// The desired velocity exceeded a speed limit.
    Speed,
    /// The velocity change was limited.
    Acceleration,
    /// The reference was moved to keep the minimum separation.
    Separation,
    /// No point nearby satisfies both the fence and the separation: the least bad was kept.
    SeparationUnresolved,
    /// The fence, the altitude band or the speed limits left the reference closing on or
    /// leading toward a teammate beyond its stopping bound (`closing.rs`): the vehicle is
    /// pinned there (review s6 m3).
    ClosingUnresolved,
    /// The plan was older than the stale-plan limit: holding.
    StalePlan,
    /// No plan: holding.
    NoPlan,
    /// The plan contained NaN or infinite values: holding.
    NonFinite,
    /// The reference restarted from the vehicle state (first step or after a pause).
    Restart,
    /// A teammate last seen airborne has not been heard for longer than `teammate_stale_s`:
    /// holding (its last known position is still avoided, with a growing margin).
    TeammateSilent,
}

pub struct SafetyInputs<'a> {
    pub now: Timestamp,
    /// Now on the receipt clock of the teammates' `received_s` (monotonic, s): silence and
    /// the extrapolation age are measured on it, never on the wall clock (review s8 m-a).
    pub receipt_now_s: f64,
    /// The planner's / mission's setpoint and the time it was computed.
    pub desired: Option<(Setpoint, Timestamp)>,
    pub vehicle_position_enu_m: [f64; 3],
    pub vehicle_velocity_enu_mps: [f64; 3],
    pub vehicle_yaw_ned_rad: f64,
    pub teammates: &'a [Teammate],
}

#[derive(Debug, Clone, PartialEq)]
pub struct SafeOutput {
    pub setpoint: Setpoint,
    /// Seconds since the previous output (0 on a restart).
    pub dt_s: f64,
    pub interventions: Vec<Intervention>,
}

impl SafeOutput {
    pub fn has(&self, i: Intervention) -> bool {
        self.interventions.contains(&i)
    }
}

/// A pause longer than this restarts the reference from the vehicle state.
pub const RESTART_AFTER_S: f64 = 0.5;
/// Proportional gain pulling the reference toward the desired position, 1/s.
const POSITION_GAIN_PER_S: f64 = 1.0;
const SEPARATION_ROUNDS: usize = 8;

#[derive(Debug, Clone)]
pub struct SafetyFilter {
    limits: Limits,
    prev: Option<(Setpoint, Timestamp)>,
}

impl SafetyFilter {
    pub fn new(limits: Limits) -> Self {
        SafetyFilter { limits, prev: None }
    }

    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// Forget the reference (e.g. when the autopilot flies by itself: takeoff, land).
    pub fn reset(&mut self) {
        self.prev = None;
    }

    /// One step. `None` when there is no finite reference at all (no previous output and a
    /// non-finite vehicle state): send nothing, the autopilot then holds by itself.
    pub fn step(&mut self, inp: &SafetyInputs) -> Option<SafeOutput> {
        let l = self.limits;
        let mut why = Vec::new();
        let (prev, dt_s) = match self.prev {
            Some((sp, t)) if inp.now >= t && inp.now.seconds_since(t) <= RESTART_AFTER_S => {
                (sp, inp.now.seconds_since(t))
            }
            _ => {
                let p = Vector3::from(inp.vehicle_position_enu_m);
                let v = Vector3::from(inp.vehicle_velocity_enu_mps);
                if !(p.iter().all(|x| x.is_finite())) {
                    // A previous reference that is merely old still beats nothing.
                    let (sp, _) = self.prev?;
                    why.push(Intervention::Restart);
                    (sp, 0.0)
                } else {
                    let v = if v.iter().all(|x| x.is_finite()) {
                        l.clamp_velocity(&v)
                    } else {
                        Vector3::zeros()
                    };
                    let yaw = if inp.vehicle_yaw_ned_rad.is_finite() {
                        wrap_pi(inp.vehicle_yaw_ned_rad)
                    } else {
                        0.0
                    };
                    why.push(Intervention::Restart);
                    let start = Setpoint {
                        position_enu_m: l.clamp_position(&p).into(),
                        velocity_enu_mps: v.into(),
                        yaw_ned_rad: yaw,
                    };
                    (start, 0.0)
                }
            }
        };
        let prev_p = Vector3::from(prev.position_enu_m);
        let prev_v = Vector3::from(prev.velocity_enu_mps);

        // The goal: the plan, or holding the previous reference.
        let hold = Setpoint {
            position_enu_m: prev.position_enu_m,
            velocity_enu_mps: [0.0; 3],
            yaw_ned_rad: prev.yaw_ned_rad,
        };
        let goal = match inp.desired {
            None => {
                why.push(Intervention::NoPlan);
                hold
            }
            Some((sp, _)) if !sp.is_finite() => {
                why.push(Intervention::NonFinite);
                hold
            }
            Some((_, stamp))
                if inp.now.seconds_since(stamp) > l.plan_stale_s || stamp > inp.now.plus_secs(l.plan_stale_s) =>
            {
                why.push(Intervention::StalePlan);
                hold
            }
            Some((sp, _)) => sp,
        };
        let mates: Vec<MateView> = inp
            .teammates
            .iter()
            .filter_map(|t| t.view(inp.receipt_now_s, &l))
            .collect();
        // A silent teammate may be anywhere near where it was, and the planner (which spaces
        // the formation from the teammates it hears) no longer accounts for it: hold.
        let goal = if mates.iter().any(|m| m.silent) {
            why.push(Intervention::TeammateSilent);
            hold
        } else {
            goal
        };

        let goal_p = Vector3::from(goal.position_enu_m);
        let target_p = l.clamp_position(&goal_p);
        let mut goal_v = Vector3::from(goal.velocity_enu_mps);
        if (target_p - goal_p).norm() > 1e-9 {
            why.push(Intervention::Fence);
            for n in l.outward_normals(&target_p) {
                let out = goal_v.dot(&n);
                if out > 0.0 {
                    goal_v -= n * out;
                }
            }
        }

        // Velocity toward the target, braking so that the acceleration limit can stop it.
        let err = target_p - prev_p;
        let e = err.norm();
        let mut pull = err * POSITION_GAIN_PER_S;
        let brake = (2.0 * l.max_acceleration_mps2 * e).sqrt();
        if pull.norm() > brake {
            pull *= brake / pull.norm();
        }
        let wanted_v = goal_v + pull;
        let mut v_cmd = l.clamp_velocity(&wanted_v);
        if !l.velocity_ok(&goal_v.into()) {
            why.push(Intervention::Speed);
        }
        let dv = v_cmd - prev_v;
        let dv_max = l.max_acceleration_mps2 * dt_s;
        if dv.norm() > dv_max {
            v_cmd = prev_v + dv * (dv_max / dv.norm());
            why.push(Intervention::Acceleration);
        }
        // Rounding in the blend must not leave the (convex) speed set.
        let mut v = l.clamp_velocity(&v_cmd);

        let stepped = prev_p + v * dt_s;
        let mut p = l.clamp_position(&stepped);
        if (p - stepped).norm() > 1e-9 && !why.contains(&Intervention::Fence) {
            why.push(Intervention::Fence);
        }

        let mate_points: Vec<Vector3<f64>> = mates.iter().map(|m| m.position_enu_m).collect();
        let own_p = Vector3::from(inp.vehicle_position_enu_m);
        let own_v = Vector3::from(inp.vehicle_velocity_enu_mps);
        let own_known = own_p.iter().chain(own_v.iter()).all(|x| x.is_finite());
        if l.min_separation_m > 0.0 && own_known && !mate_points.is_empty() {
            let (q, w) = closing::limit(&l, &own_p, &own_v, &p, &v, &mates);
            if (q - p).norm() > 1e-9 || (w - v).norm() > 1e-9 {
                why.push(Intervention::Separation);
            }
            p = l.clamp_position(&q);
            v = l.clamp_velocity(&w);
            // The fence or the altitude band may have moved the pulled-back reference back
            // toward a teammate (review s6 m3): pull back along them, else say so.
            if !closing::holds(&l, &own_p, &own_v, &p, &v, &mates) {
                let normals = l.outward_normals(&p);
                p = l.clamp_position(&closing::slide_back(&l, &own_p, &own_v, &p, &v, &mates, &normals));
                if !closing::holds(&l, &own_p, &own_v, &p, &v, &mates) {
                    why.push(Intervention::ClosingUnresolved);
                }
            }
        }
        if l.min_separation_m > 0.0 && !mate_points.is_empty() && !separated(&p, &mate_points, l.min_separation_m) {
            if !why.contains(&Intervention::Separation) {
                why.push(Intervention::Separation);
            }
            let side = own_known.then_some(own_p);
            let (q, resolved) = self.separate(&p, &prev_p, side.as_ref(), &mate_points);
            if !resolved {
                why.push(Intervention::SeparationUnresolved);
            }
            p = q;
            // Do not keep flying toward a teammate we were pushed away from.
            for t in &mate_points {
                let away = p - t;
                if away.norm() > 1e-9 {
                    let u = away.normalize();
                    let closing = v.dot(&u);
                    if closing < 0.0 {
                        v -= u * closing;
                    }
                }
            }
            v = l.clamp_velocity(&v);
        }

        let out = Setpoint {
            position_enu_m: p.into(),
            velocity_enu_mps: v.into(),
            yaw_ned_rad: wrap_pi(goal.yaw_ned_rad),
        };
        self.prev = Some((out, inp.now));
        Some(SafeOutput {
            setpoint: out,
            dt_s,
            interventions: why,
        })
    }

    /// Move `p` to the nearest candidate that keeps the separation from every teammate and
    /// stays inside the fence. Returns whether one was found.
    /// `own_p` (the vehicle, when known) picks the side of a teammate to push toward: the
    /// reference may lead the vehicle past a teammate, and pushing it out on the far side would
    /// fly the vehicle through the teammate (measured: head-on MAVs met at 0.01 m).
    fn separate(
        &self,
        p: &Vector3<f64>,
        prev_p: &Vector3<f64>,
        own_p: Option<&Vector3<f64>>,
        mates: &[Vector3<f64>],
    ) -> (Vector3<f64>, bool) {
        let l = &self.limits;
        let s = l.min_separation_m * (1.0 + 1e-6) + 1e-9;
        // First: push out of each violated sphere in turn, re-fencing each round.
        let mut q = *p;
        for _ in 0..SEPARATION_ROUNDS {
            let mut moved = false;
            for t in mates {
                let d = q - t;
                if d.norm() < l.min_separation_m {
                    let vehicle_side = own_p.map(|o| o - t).filter(|w| w.norm() > 1e-9);
                    let dir = if let Some(w) = vehicle_side
                        && d.dot(&w) <= 0.0
                    {
                        w.normalize()
                    } else if d.norm() > 1e-9 {
                        d.normalize()
                    } else if (prev_p - t).norm() > 1e-9 {
                        (prev_p - t).normalize()
                    } else {
                        Vector3::z()
                    };
                    q = l.clamp_position(&(t + dir * s));
                    moved = true;
                }
            }
            if !moved {
                break;
            }
        }
        if separated(&q, mates, l.min_separation_m) {
            return (q, true);
        }
        // Then: points on spheres around each teammate, fenced; keep the nearest valid one.
        let mut best: Option<(f64, Vector3<f64>)> = None;
        let mut least_bad = (f64::NEG_INFINITY, *prev_p);
        let mut consider = |c: Vector3<f64>| {
            let c = l.clamp_position(&c);
            let clearance = mates.iter().map(|t| (c - t).norm()).fold(f64::INFINITY, f64::min);
            if clearance >= l.min_separation_m {
                let d = (c - p).norm();
                if best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, c));
                }
            } else if clearance > least_bad.0 {
                least_bad = (clearance, c);
            }
        };
        consider(*prev_p);
        for t in mates {
            for k in 0..16 {
                let a = k as f64 * std::f64::consts::TAU / 16.0;
                for (dz, r) in [(0.0, 1.0), (0.7, 0.7), (-0.7, 0.7)] {
                    consider(t + Vector3::new(a.cos() * r, a.sin() * r, dz) * s);
                }
            }
            consider(t + Vector3::z() * s);
            consider(t - Vector3::z() * s);
        }
        match best {
            Some((_, c)) => (c, true),
            None => (least_bad.1, false),
        }
    }
}

fn separated(p: &Vector3<f64>, mates: &[Vector3<f64>], min_m: f64) -> bool {
    mates.iter().all(|t| (p - t).norm() >= min_m)
}

/// Wrap an angle to (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let w = a.rem_euclid(TAU);
    if w > PI { w - TAU } else { w }
}
