//! The mission state machine (pure core): operator commands and observations in; acks,
//! autopilot requests, alerts and the desired setpoint out. No clocks: time comes in with
//! each observation.
//!
//! Files by job: [`types`] (observations, outputs), `machine` (the state and the tick),
//! `commands` (operator commands), `takeoff` (the takeoff sub-machine and autopilot
//! results), `failsafes` (the ordered failsafe list and its table), `handover` (who flies:
//! us or a pilot), `landing` (LAND/RTL orders until the vehicle obeys), `steering` (the
//! setpoint to fly), [`planner`] (where to fly while following).

mod commands;
mod failsafes;
mod handover;
mod landing;
mod machine;
pub mod planner;
mod steering;
mod takeoff;
pub mod types;

pub use failsafes::FAILSAFE_TABLE;
pub use machine::{DISARM_GRACE_S, Mission};
pub use planner::{FixedViewpointPlanner, OffsetFollowPlanner, Planner, PlannerContext};
pub use types::{
    AutopilotRequest, CompanionStatus, LandedState, MissionOutput, MissionSettings, Observation, PersonSnapshot,
    RequestFailure, RequestResult, VehicleSnapshot,
};
