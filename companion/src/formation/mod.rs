//! Formation MPC (pure core: data in, data out; no I/O, no clocks, no async).
//!
//! After Tallamraju et al. (RA-L 2019): each MAV plans its own path over a short horizon with
//! a convex QP (per-axis double integrator, energy + terminal cost, velocity/acceleration and
//! flight-area boxes); teammate avoidance and the person keep-out enter as precomputed
//! potential-field "external forces" along the horizon, built from the teammates' shared
//! planned trajectories (plus a hard half-plane keep-out), and even angular spacing enters
//! through the goal's bearing. See docs/formation.md.
//!
//! Every position and velocity here is in the fleet ENU frame (metres, m/s); yaw is NED.
//!
//! - [`params`]: the tunables ([`FormationMpcParams`]) with the reference's numbers as defaults.
//! - [`goal`]: where this MAV's formation slot is (even angular spacing by bearing consensus),
//!   and where it moves over the horizon.
//! - [`forces`]: the potential-field accelerations along the horizon.
//! - [`qp`]: the condensed MPC, solved with clarabel (the reference and the fallback).
//! - [`admm`]: the fast path: Riccati-ADMM, warm-started (TinyMPC-style).
//! - [`planner`]: [`MpcFormationPlanner`], the mission's [`crate::mission::planner::Planner`].

pub mod admm;
pub mod forces;
pub mod goal;
pub mod params;
pub mod planner;
pub mod qp;

pub use admm::{AdmmSettings, AdmmSolver, solve_mpc_fast};
pub use forces::{ForceInputs, TeammatePath, external_forces};
pub use goal::{FormationGoal, bearing_rad, even_spacing_rad, formation_goal, spaced_bearing_rad, wrap_angle_rad};
pub use params::{FlightArea, FormationMpcParams, ParamError};
pub use planner::{FormationError, FormationPlan, MpcFormationPlanner, PlanInputs, SolverStats, sample_plan};
pub use qp::{MpcProblem, MpcSolution, QpError, SolverKind, solve_mpc};
