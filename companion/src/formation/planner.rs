//! [`MpcFormationPlanner`]: goal + forces + QP behind the mission's [`Planner`] trait.
//!
//! Wiring (done by the daemon, not here; this module has no I/O and reads no clock):
//! every tick in Following, before calling [`Planner::desired`], the daemon passes the latest
//! `PlannedTrajectory` of each teammate (from sharing) and the current time to
//! [`MpcFormationPlanner::set_teammates`], and optionally this MAV's self-localisation
//! uncertainty to [`MpcFormationPlanner::set_self_uncertainty`]; after `desired`, it publishes
//! [`MpcFormationPlanner::planned_trajectory`] (stamped with the same time) for the teammates.
//! The setpoint still passes the safety layer.
//!
//! Rate: the model's step is `dt_s`, so the planner solves once per `dt_s` of the time the
//! daemon passes with `set_teammates`/`set_time`, whatever the control rate; in between,
//! [`Planner::desired`] samples the current plan (exactly, along its piecewise-constant
//! accelerations) one step ahead of the elapsed time. The previous plan is shifted by the
//! time actually elapsed (not by one step regardless), both for this MAV's predicted path and
//! for the solver's warm start.

use std::f64::consts::TAU;

use aircap_protocol::messages::{MavId, PlannedTrajectory, TrajectoryPoint};
use aircap_protocol::time::Timestamp;

use super::admm::{AdmmSettings, AdmmSolver, solve_mpc_fast};
use super::forces::{ForceInputs, TeammatePath, external_forces};
use super::goal::{FormationGoal, bearing_rad, formation_goal, spaced_bearing_rad};
use super::params::{FormationMpcParams, ParamError};
use super::qp::{KeepOut, MpcProblem, MpcSolution, QpError, SolverKind};
use crate::mission::planner::{Planner, PlannerContext, yaw_toward};
use crate::safety::Setpoint;

/// What one planning step needs (fleet ENU).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanInputs {
    /// This MAV's measured position and velocity (the MPC starts from both).
    pub position_enu_m: [f64; 3],
    pub velocity_enu_mps: [f64; 3],
    /// Fallback heading when the person is right below.
    pub yaw_ned_rad: f64,
    pub person_position_enu_m: [f64; 3],
    pub person_velocity_enu_mps: [f64; 3],
}

/// One step's result.
#[derive(Debug, Clone, PartialEq)]
pub struct FormationPlan {
    /// The plan's state one step ahead (a consistent position + velocity pair) and the yaw
    /// that points the camera at the person.
    pub setpoint: Setpoint,
    /// The plan's first acceleration a_0 (fleet ENU, m/s²): the feed-forward that goes with
    /// the setpoint, so that the autopilot flies the plan rather than lagging it.
    pub feedforward_accel_enu_mps2: [f64; 3],
    /// The time the plan starts at (the daemon's clock), when the planner was given one.
    pub planned_at: Option<Timestamp>,
    pub goal: FormationGoal,
    /// The external forces the QP was given, one per step.
    pub forces_enu_mps2: Vec<[f64; 3]>,
    /// The QP's problem, for diagnostics and tests (e.g. re-evaluating the cost).
    pub problem: MpcProblem,
    pub solution: MpcSolution,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FormationError {
    #[error("formation planner input `{0}` is not finite")]
    BadInput(&'static str),
    #[error(transparent)]
    Params(#[from] ParamError),
    #[error(transparent)]
    Qp(#[from] QpError),
}

pub struct MpcFormationPlanner {
    params: FormationMpcParams,
    own: MavId,
    teammates: Vec<TeammatePath>,
    /// Every teammate heard in formation, with its latest planned position: a teammate whose
    /// plan stops (link or companion lost) keeps its place, so the formation does not re-space
    /// into its slot; only [`MpcFormationPlanner::forget_teammate`] removes it.
    members: std::collections::BTreeMap<u16, [f64; 3]>,
    self_uncertainty_m: f64,
    last_plan: Option<FormationPlan>,
    last_error: Option<FormationError>,
    solver: AdmmSolver,
    /// The daemon's clock at this tick (`set_time` / `set_teammates`).
    now: Option<Timestamp>,
    stats: SolverStats,
    /// Feed-forward of the last `desired` call (the current plan segment's acceleration).
    feedforward_accel_enu_mps2: [f64; 3],
}

/// A vehicle further than this from its plan's current state has the next plan start from its
/// measured state (see `MpcFormationPlanner::start_state`).
pub const REANCHOR_POSITION_M: f64 = 1.0;
pub const REANCHOR_VELOCITY_MPS: f64 = 1.0;

/// Counts since the planner was made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SolverStats {
    /// Solves (planning steps that reached the QP).
    pub solves: u64,
    /// Of which answered by clarabel because ADMM did not converge.
    pub fallbacks: u64,
    /// Failed steps (held).
    pub failures: u64,
}

fn finite3(v: &[f64; 3]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl MpcFormationPlanner {
    pub fn new(params: FormationMpcParams, own: MavId) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(MpcFormationPlanner {
            params,
            own,
            teammates: vec![],
            members: Default::default(),
            self_uncertainty_m: 0.0,
            last_plan: None,
            last_error: None,
            solver: AdmmSolver::new(AdmmSettings::default()),
            now: None,
            stats: SolverStats::default(),
            feedforward_accel_enu_mps2: [0.0; 3],
        })
    }

    /// The time of this tick (the daemon's clock). [`Self::set_teammates`] sets it too.
    pub fn set_time(&mut self, now: Timestamp) {
        self.now = Some(now);
    }

    pub fn stats(&self) -> SolverStats {
        self.stats
    }

    /// The acceleration that goes with the last setpoint [`Planner::desired`] returned
    /// (zero after a hold).
    pub fn feedforward_accel_enu_mps2(&self) -> [f64; 3] {
        self.feedforward_accel_enu_mps2
    }

    pub fn params(&self) -> &FormationMpcParams {
        &self.params
    }

    /// The teammates' latest planned trajectories, re-sampled onto this MAV's horizon starting
    /// at `now` (linear interpolation; past the end, the last point moves on with its
    /// velocity). Own, stale (older than `teammate_stale_s`), future-stamped or non-finite
    /// trajectories are dropped. Replaces the previous set: the daemon passes all it has.
    pub fn set_teammates(&mut self, trajectories: &[PlannedTrajectory], now: Timestamp) {
        self.now = Some(now);
        let p = &self.params;
        self.teammates = trajectories
            .iter()
            .filter(|t| t.mav != self.own && !t.points.is_empty() && t.dt_s.is_finite() && t.dt_s > 0.0)
            .filter(|t| {
                t.points
                    .iter()
                    .all(|q| finite3(&q.position_enu_m) && finite3(&q.velocity_enu_mps))
            })
            .filter_map(|t| {
                let age_s = now.seconds_since(t.stamp);
                // A little clock skew between MAVs is normal; a plan from the future is not.
                if !(-0.5..=p.teammate_stale_s).contains(&age_s) {
                    return None;
                }
                let positions_enu_m = (0..=p.horizon_steps)
                    .map(|k| sample(t, age_s.max(0.0) + k as f64 * p.dt_s))
                    .collect();
                Some(TeammatePath {
                    mav: t.mav.0,
                    positions_enu_m,
                    outage_s: age_s.max(0.0),
                })
            })
            .collect();
        for t in &self.teammates {
            if let Some(p0) = t.positions_enu_m.first() {
                self.members.insert(t.mav, *p0);
            }
        }
    }

    /// A teammate that left the formation on purpose (landed, disarmed): the formation
    /// re-spaces without it.
    pub fn forget_teammate(&mut self, mav: MavId) {
        self.members.remove(&mav.0);
    }

    /// The formation's size: this MAV and every teammate heard in formation and not forgotten.
    pub fn formation_size(&self) -> usize {
        1 + self.members.len()
    }

    /// 1-σ horizontal self-localisation uncertainty (metres), e.g. from the CDT filter's
    /// self-offset covariance; it dilates every avoidance threshold. Non-finite → ignored.
    pub fn set_self_uncertainty(&mut self, sigma_m: f64) {
        if sigma_m.is_finite() && sigma_m >= 0.0 {
            self.self_uncertainty_m = sigma_m;
        }
    }

    pub fn teammates(&self) -> &[TeammatePath] {
        &self.teammates
    }

    pub fn last_plan(&self) -> Option<&FormationPlan> {
        self.last_plan.as_ref()
    }

    /// Why the last step held instead of planning, if it did.
    pub fn last_error(&self) -> Option<&FormationError> {
        self.last_error.as_ref()
    }

    /// The last plan (p_0..p_H, v_0..v_H) as the message teammates avoid; `None` after a
    /// failed step, so that teammates treat this MAV as out of contact (dilated) rather than
    /// trust a stale plan.
    pub fn planned_trajectory(&self, stamp: Timestamp) -> Option<PlannedTrajectory> {
        let plan = self.last_plan.as_ref()?;
        Some(PlannedTrajectory {
            mav: self.own,
            // Point 0 is where the plan started: stamp it with that time, so that teammates
            // re-sample it correctly between plans.
            stamp: plan.planned_at.unwrap_or(stamp),
            dt_s: self.params.dt_s,
            points: plan
                .solution
                .positions_enu_m
                .iter()
                .zip(&plan.solution.velocities_enu_mps)
                .map(|(p, v)| TrajectoryPoint {
                    position_enu_m: *p,
                    velocity_enu_mps: *v,
                })
                .collect(),
        })
    }

    /// One planning step. On error the previous plan is forgotten.
    pub fn plan(&mut self, inp: &PlanInputs) -> Result<FormationPlan, FormationError> {
        let elapsed_s = self.elapsed_since_plan_s();
        let r = self.plan_inner(inp, elapsed_s);
        match &r {
            Ok(plan) => {
                self.stats.solves += 1;
                if plan.solution.solver == SolverKind::Clarabel {
                    self.stats.fallbacks += 1;
                }
                self.last_plan = Some(plan.clone());
                self.last_error = None;
            }
            Err(e) => {
                self.stats.failures += 1;
                self.solver.reset();
                self.last_plan = None;
                self.last_error = Some(e.clone());
            }
        }
        r
    }

    /// Seconds from the last plan's start to now; one step when no clock was given (each
    /// `plan` call is then one step); `None` without a previous plan.
    fn elapsed_since_plan_s(&self) -> Option<f64> {
        let plan = self.last_plan.as_ref()?;
        Some(match (plan.planned_at, self.now) {
            (Some(t0), Some(now)) => now.seconds_since(t0).max(0.0),
            _ => self.params.dt_s,
        })
    }

    fn plan_inner(&mut self, inp: &PlanInputs, elapsed_s: Option<f64>) -> Result<FormationPlan, FormationError> {
        for (name, v) in [
            ("position_enu_m", &inp.position_enu_m),
            ("velocity_enu_mps", &inp.velocity_enu_mps),
            ("person_position_enu_m", &inp.person_position_enu_m),
            ("person_velocity_enu_mps", &inp.person_velocity_enu_mps),
        ] {
            if !finite3(v) {
                return Err(FormationError::BadInput(name));
            }
        }
        let p = &self.params;
        let h = p.horizon_steps;
        let dt = p.dt_s;
        // Not 1 + the fresh plans: losing a plan must not re-space the circle into the silent
        // teammate's slot (its neighbours would be steered at it).
        let n_formation = self.formation_size();
        // Right above the person there is no bearing to keep: spread by id.
        let fallback_bearing = TAU * (self.own.0 as usize % n_formation) as f64 / n_formation as f64;
        let own_bearing = bearing_rad(&inp.person_position_enu_m, &inp.position_enu_m).unwrap_or(fallback_bearing);
        // Fresh plans, and the last planned position of the teammates not heard any more.
        let teammate_bearings: Vec<(u16, f64)> = self
            .members
            .iter()
            .map(|(&mav, last)| {
                let now = self
                    .teammates
                    .iter()
                    .find(|t| t.mav == mav)
                    .and_then(|t| t.positions_enu_m.first());
                (mav, *now.unwrap_or(last))
            })
            .filter(|(mav, _)| *mav != self.own.0)
            .filter_map(|(mav, p)| Some((mav, bearing_rad(&inp.person_position_enu_m, &p)?)))
            .collect();
        // How far the slot may move round the circle per plan: no further than the horizon
        // can fly, and little enough that the straight line to it stays outside the keep-out
        // (chord midpoint r·cos(Δ/2) ≥ keep-out).
        let radius_m = p.formation_radius_m(n_formation);
        let reach = p.max_horizontal_speed_mps * h as f64 * dt / radius_m;
        let chord = 2.0 * (p.person_keepout_m / radius_m).acos();
        let bearing = spaced_bearing_rad(own_bearing, self.own.0, &teammate_bearings, reach.min(0.9 * chord));
        let goal = formation_goal(
            &inp.person_position_enu_m,
            &inp.person_velocity_enu_mps,
            bearing,
            radius_m,
            p.altitude_above_person_m,
        );
        let person_at =
            |k: usize| [0, 1, 2].map(|a| inp.person_position_enu_m[a] + inp.person_velocity_enu_mps[a] * k as f64 * dt);
        let person_pred: Vec<[f64; 3]> = (0..=h).map(person_at).collect();
        let own_pred = self.predict_own(inp, elapsed_s);
        let start = self.start_state(inp, elapsed_s);
        let forces = external_forces(&ForceInputs {
            params: p,
            own_mav: self.own.0,
            own_positions_enu_m: &own_pred[..h],
            person_positions_enu_m: &person_pred[..h],
            teammates: &self.teammates,
            self_uncertainty_m: self.self_uncertainty_m,
        });
        // The keep-out is soft (exact L1 penalty), so it is imposed from anywhere, inside
        // included: the plan then leaves the disc as fast as the hard limits allow.
        let keep_out = (p.person_keepout_m > 0.0).then(|| {
            let normals_en = (1..=h)
                .map(|k| {
                    let (de, dn) = (own_pred[k][0] - person_pred[k][0], own_pred[k][1] - person_pred[k][1]);
                    let n = de.hypot(dn);
                    if n > 1e-6 {
                        [de / n, dn / n]
                    } else {
                        [goal.bearing_rad.cos(), goal.bearing_rad.sin()]
                    }
                })
                .collect();
            KeepOut {
                centres_enu_m: person_pred[1..].to_vec(),
                normals_en,
                radius_m: p.person_keepout_m,
            }
        });
        let problem = MpcProblem {
            dt_s: dt,
            position_enu_m: start.0,
            velocity_enu_mps: start.1,
            forces_enu_mps2: forces.clone(),
            goal_position_enu_m: goal.position_at(h as f64 * dt),
            goal_velocity_enu_mps: goal.velocity_enu_mps,
            energy_weight: p.energy_weight,
            terminal_weight: p.terminal_weight,
            max_horizontal_speed_mps: p.max_horizontal_speed_mps,
            max_vertical_speed_mps: p.max_vertical_speed_mps,
            max_horizontal_accel_mps2: p.max_horizontal_accel_mps2,
            max_vertical_accel_mps2: p.max_vertical_accel_mps2,
            flight_area: p.flight_area,
            keep_out,
            soft_weight: p.soft_constraint_weight,
        };
        // Warm start: the previous solution shifted by the steps actually elapsed.
        match elapsed_s {
            Some(e) if e <= h as f64 * dt => self.solver.shift((e / dt).round() as usize),
            _ => self.solver.reset(),
        }
        let solution = solve_mpc_fast(&problem, &mut self.solver)?;
        let setpoint = Setpoint {
            position_enu_m: solution.positions_enu_m[1],
            velocity_enu_mps: solution.velocities_enu_mps[1],
            yaw_ned_rad: yaw_toward(&inp.position_enu_m, &inp.person_position_enu_m).unwrap_or(inp.yaw_ned_rad),
        };
        Ok(FormationPlan {
            setpoint,
            feedforward_accel_enu_mps2: solution.accelerations_enu_mps2[0],
            planned_at: self.now,
            goal,
            forces_enu_mps2: forces,
            problem,
            solution,
        })
    }

    /// The state the plan starts from: the previous plan's state now, while the vehicle flies
    /// it (within [`REANCHOR_POSITION_M`] and [`REANCHOR_VELOCITY_MPS`]), else the measured
    /// state. Re-planning every step from the measured state while the autopilot's position
    /// loop tracks a setpoint one step ahead is a positive feedback: the setpoint's lead
    /// (v·dt) reads as position error, the autopilot adds k_p·v·dt of velocity, the next plan
    /// starts from that faster state, and the speed grows ~10 % per plan whatever the plan's
    /// acceleration (measured in closed loop: MAVs 20 m past their slots, oscillating ±40 m).
    /// Planning along one continuous trajectory removes the loop; a vehicle that drifts off
    /// it (gust, limits, mode change) re-anchors the plan on its measured state.
    fn start_state(&self, inp: &PlanInputs, elapsed_s: Option<f64>) -> ([f64; 3], [f64; 3]) {
        let measured = (inp.position_enu_m, inp.velocity_enu_mps);
        let (Some(prev), Some(e)) = (&self.last_plan, elapsed_s) else {
            return measured;
        };
        if e > self.params.horizon_steps as f64 * self.params.dt_s {
            return measured;
        }
        let (p, v, _) = sample_plan(&prev.solution, self.params.dt_s, e);
        let dp = (0..3)
            .map(|a| (p[a] - inp.position_enu_m[a]).powi(2))
            .sum::<f64>()
            .sqrt();
        let dv = (0..3)
            .map(|a| (v[a] - inp.velocity_enu_mps[a]).powi(2))
            .sum::<f64>()
            .sqrt();
        if dp <= REANCHOR_POSITION_M && dv <= REANCHOR_VELOCITY_MPS && finite3(&p) && finite3(&v) {
            (p, v)
        } else {
            measured
        }
    }

    /// Where this MAV will be over the horizon, for the fields and the keep-out normals: the
    /// previous plan advanced by the time elapsed since it started, when it still agrees
    /// with the measured position within 1 m (offset onto it), otherwise constant velocity.
    fn predict_own(&self, inp: &PlanInputs, elapsed_s: Option<f64>) -> Vec<[f64; 3]> {
        let h = self.params.horizon_steps;
        let dt = self.params.dt_s;
        if let (Some(prev), Some(e)) = (&self.last_plan, elapsed_s) {
            let (now_p, _, _) = sample_plan(&prev.solution, dt, e);
            if (0..3).all(|a| (now_p[a] - inp.position_enu_m[a]).abs() < 1.0) {
                let shift = [0, 1, 2].map(|a| inp.position_enu_m[a] - now_p[a]);
                return (0..=h)
                    .map(|k| {
                        let (q, _, _) = sample_plan(&prev.solution, dt, e + k as f64 * dt);
                        [0, 1, 2].map(|a| q[a] + shift[a])
                    })
                    .collect();
            }
        }
        (0..=h)
            .map(|k| [0, 1, 2].map(|a| inp.position_enu_m[a] + inp.velocity_enu_mps[a] * k as f64 * dt))
            .collect()
    }
}

/// The plan's exact state `t_s` after its start (zero-order-hold accelerations; past the
/// horizon, the last velocity held): position, velocity, and the acceleration flown then.
pub fn sample_plan(sol: &MpcSolution, dt: f64, t_s: f64) -> ([f64; 3], [f64; 3], [f64; 3]) {
    let h = sol.accelerations_enu_mps2.len();
    let t = t_s.max(0.0);
    let j = (t / dt).floor() as usize;
    if j >= h {
        let (p, v) = (sol.positions_enu_m[h], sol.velocities_enu_mps[h]);
        let extra = t - h as f64 * dt;
        return ([0, 1, 2].map(|a| p[a] + v[a] * extra), v, [0.0; 3]);
    }
    let s = t - j as f64 * dt;
    let (p, v, acc) = (
        sol.positions_enu_m[j],
        sol.velocities_enu_mps[j],
        sol.accelerations_enu_mps2[j],
    );
    (
        [0, 1, 2].map(|i| p[i] + v[i] * s + 0.5 * acc[i] * s * s),
        [0, 1, 2].map(|i| v[i] + acc[i] * s),
        acc,
    )
}

/// A trajectory's position `t_s` after its stamp.
fn sample(t: &PlannedTrajectory, t_s: f64) -> [f64; 3] {
    let x = t_s / t.dt_s;
    let last = t.points.len() - 1;
    if x >= last as f64 {
        let q = &t.points[last];
        let extra = t_s - last as f64 * t.dt_s;
        return [0, 1, 2].map(|a| q.position_enu_m[a] + q.velocity_enu_mps[a] * extra);
    }
    let i = x.floor() as usize;
    let w = x - i as f64;
    let (a, b) = (&t.points[i], &t.points[i + 1]);
    [0, 1, 2].map(|k| a.position_enu_m[k] * (1.0 - w) + b.position_enu_m[k] * w)
}

impl Planner for MpcFormationPlanner {
    /// Plans around the person estimate, or around where the person is expected (standing)
    /// when there is none. Any failure gives a hold at the current position (zero velocity),
    /// or `None` (the mission's own hold) when even the vehicle state is not finite.
    fn desired(&mut self, ctx: &PlannerContext) -> Option<Setpoint> {
        let v = ctx.vehicle;
        // Between plans (less than dt since the last one started): the current plan, sampled
        // one step ahead of the time elapsed.
        if let (Some(plan), Some(e)) = (&self.last_plan, self.elapsed_since_plan_s())
            && self.now.is_some()
            && e < self.params.dt_s * (1.0 - 1e-6)
        {
            let dt = self.params.dt_s;
            let (p, vel, _) = sample_plan(&plan.solution, dt, e + dt);
            let (_, _, acc) = sample_plan(&plan.solution, dt, e);
            self.feedforward_accel_enu_mps2 = acc;
            let look_at = ctx
                .person
                .map(|q| q.position_enu_m)
                .unwrap_or(ctx.person_expected_enu_m);
            return Some(Setpoint {
                position_enu_m: p,
                velocity_enu_mps: vel,
                yaw_ned_rad: yaw_toward(&v.position_enu_m, &look_at).unwrap_or(plan.setpoint.yaw_ned_rad),
            });
        }
        let (person_position_enu_m, person_velocity_enu_mps) = match ctx.person {
            Some(p) => (p.position_enu_m, p.velocity_enu_mps),
            None => (ctx.person_expected_enu_m, [0.0; 3]),
        };
        let inputs = PlanInputs {
            position_enu_m: v.position_enu_m,
            velocity_enu_mps: v.velocity_enu_mps,
            yaw_ned_rad: v.yaw_ned_rad,
            person_position_enu_m,
            person_velocity_enu_mps,
        };
        match self.plan(&inputs) {
            Ok(plan) => {
                self.feedforward_accel_enu_mps2 = plan.feedforward_accel_enu_mps2;
                Some(plan.setpoint)
            }
            Err(_) => {
                self.feedforward_accel_enu_mps2 = [0.0; 3];
                if !finite3(&v.position_enu_m) {
                    return None;
                }
                let yaw = if v.yaw_ned_rad.is_finite() { v.yaw_ned_rad } else { 0.0 };
                Some(Setpoint {
                    position_enu_m: v.position_enu_m,
                    velocity_enu_mps: [0.0; 3],
                    yaw_ned_rad: yaw,
                })
            }
        }
    }
}

/// The daemon's handle: the mission owns a `Box<dyn Planner>`, while the sharing side must
/// still reach [`MpcFormationPlanner::set_teammates`] and
/// [`MpcFormationPlanner::planned_trajectory`]. Both hold a clone of this `Arc`; the lock is
/// held only for one planning step (~1 ms). A poisoned lock (a panic elsewhere while
/// holding it) is recovered rather than turned into a permanent hold: the planner's state is
/// replaced wholesale at every step, so nothing half-written survives.
impl Planner for std::sync::Arc<std::sync::Mutex<MpcFormationPlanner>> {
    fn desired(&mut self, ctx: &PlannerContext) -> Option<Setpoint> {
        self.lock().unwrap_or_else(|e| e.into_inner()).desired(ctx)
    }
}
