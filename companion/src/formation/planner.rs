//! [`MpcFormationPlanner`]: goal + forces + QP behind the mission's [`Planner`] trait.
//!
//! Wiring (done by the daemon, not here; this module has no I/O and reads no clock):
//! every tick in Following, before calling [`Planner::desired`], the daemon passes the latest
//! `PlannedTrajectory` of each teammate (from sharing) and the current time to
//! [`MpcFormationPlanner::set_teammates`], and optionally this MAV's self-localisation
//! uncertainty to [`MpcFormationPlanner::set_self_uncertainty`]; after `desired`, it publishes
//! [`MpcFormationPlanner::planned_trajectory`] (stamped with the same time) for the teammates.
//! The setpoint still passes the safety layer.

use std::f64::consts::TAU;

use aircap_protocol::messages::{MavId, PlannedTrajectory, TrajectoryPoint};
use aircap_protocol::time::Timestamp;

use super::forces::{ForceInputs, TeammatePath, external_forces};
use super::goal::{FormationGoal, bearing_rad, formation_goal, spaced_bearing_rad};
use super::params::{FormationMpcParams, ParamError};
use super::qp::{KeepOut, MpcProblem, MpcSolution, QpError, solve_mpc};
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
    self_uncertainty_m: f64,
    last_plan: Option<FormationPlan>,
    last_error: Option<FormationError>,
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
            self_uncertainty_m: 0.0,
            last_plan: None,
            last_error: None,
        })
    }

    pub fn params(&self) -> &FormationMpcParams {
        &self.params
    }

    /// The teammates' latest planned trajectories, re-sampled onto this MAV's horizon starting
    /// at `now` (linear interpolation; past the end, the last point moves on with its
    /// velocity). Own, stale (older than `teammate_stale_s`), future-stamped or non-finite
    /// trajectories are dropped. Replaces the previous set: the daemon passes all it has.
    pub fn set_teammates(&mut self, trajectories: &[PlannedTrajectory], now: Timestamp) {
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
            stamp,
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
        let r = self.plan_inner(inp);
        match &r {
            Ok(plan) => {
                self.last_plan = Some(plan.clone());
                self.last_error = None;
            }
            Err(e) => {
                self.last_plan = None;
                self.last_error = Some(e.clone());
            }
        }
        r
    }

    fn plan_inner(&self, inp: &PlanInputs) -> Result<FormationPlan, FormationError> {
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
        let n_formation = 1 + self.teammates.len();
        // Right above the person there is no bearing to keep: spread by id.
        let fallback_bearing = TAU * (self.own.0 as usize % n_formation) as f64 / n_formation as f64;
        let own_bearing = bearing_rad(&inp.person_position_enu_m, &inp.position_enu_m).unwrap_or(fallback_bearing);
        let teammate_bearings: Vec<(u16, f64)> = self
            .teammates
            .iter()
            .filter_map(|t| {
                Some((
                    t.mav,
                    bearing_rad(&inp.person_position_enu_m, t.positions_enu_m.first()?)?,
                ))
            })
            .collect();
        // How far the slot may move round the circle per plan: no further than the horizon
        // can fly, and little enough that the straight line to it stays outside the keep-out
        // (chord midpoint r·cos(Δ/2) ≥ keep-out).
        let reach = p.max_horizontal_speed_mps * h as f64 * dt / p.radius_m;
        let chord = 2.0 * (p.person_keepout_m / p.radius_m).acos();
        let bearing = spaced_bearing_rad(own_bearing, self.own.0, &teammate_bearings, reach.min(0.9 * chord));
        let goal = formation_goal(
            &inp.person_position_enu_m,
            &inp.person_velocity_enu_mps,
            bearing,
            p.radius_m,
            p.altitude_above_person_m,
        );
        let person_at =
            |k: usize| [0, 1, 2].map(|a| inp.person_position_enu_m[a] + inp.person_velocity_enu_mps[a] * k as f64 * dt);
        let person_pred: Vec<[f64; 3]> = (0..=h).map(person_at).collect();
        let own_pred = self.predict_own(inp);
        let forces = external_forces(&ForceInputs {
            params: p,
            own_mav: self.own.0,
            own_positions_enu_m: &own_pred[..h],
            person_positions_enu_m: &person_pred[..h],
            teammates: &self.teammates,
            self_uncertainty_m: self.self_uncertainty_m,
        });
        // Hard keep-out only when starting outside it (inside, a half-plane at step 1 is
        // usually infeasible: the keep-out field pushes the MAV out instead).
        let d0 = (inp.position_enu_m[0] - person_pred[0][0]).hypot(inp.position_enu_m[1] - person_pred[0][1]);
        let keep_out = (p.person_keepout_m > 0.0 && d0 >= p.person_keepout_m).then(|| {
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
            position_enu_m: inp.position_enu_m,
            velocity_enu_mps: inp.velocity_enu_mps,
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
        };
        let solution = solve_mpc(&problem)?;
        let setpoint = Setpoint {
            position_enu_m: solution.positions_enu_m[1],
            velocity_enu_mps: solution.velocities_enu_mps[1],
            yaw_ned_rad: yaw_toward(&inp.position_enu_m, &inp.person_position_enu_m).unwrap_or(inp.yaw_ned_rad),
        };
        Ok(FormationPlan {
            setpoint,
            goal,
            forces_enu_mps2: forces,
            problem,
            solution,
        })
    }

    /// Where this MAV will be over the horizon, for the fields and the keep-out normals: the
    /// previous plan shifted by one step when it still starts near the measured state,
    /// otherwise constant velocity from the measured state.
    fn predict_own(&self, inp: &PlanInputs) -> Vec<[f64; 3]> {
        let h = self.params.horizon_steps;
        let dt = self.params.dt_s;
        if let Some(prev) = &self.last_plan {
            let pts = &prev.solution.positions_enu_m;
            let vel = &prev.solution.velocities_enu_mps;
            let near = pts.len() == h + 1 && (0..3).all(|a| (pts[1][a] - inp.position_enu_m[a]).abs() < 1.0);
            if near {
                return (0..=h)
                    .map(|k| {
                        let i = (k + 1).min(h);
                        let extra = (k + 1).saturating_sub(h) as f64 * dt;
                        let shift = [0, 1, 2].map(|a| inp.position_enu_m[a] - pts[1][a]);
                        [0, 1, 2].map(|a| pts[i][a] + vel[i][a] * extra + shift[a])
                    })
                    .collect();
            }
        }
        (0..=h)
            .map(|k| [0, 1, 2].map(|a| inp.position_enu_m[a] + inp.velocity_enu_mps[a] * k as f64 * dt))
            .collect()
    }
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
            Ok(plan) => Some(plan.setpoint),
            Err(_) => {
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
