//! The mission state machine (pure core): operator commands and observations in; acks,
//! autopilot requests, alerts and the desired setpoint out. No clocks: time comes in with
//! each observation.

mod machine;
pub mod planner;

pub use machine::{
    AutopilotRequest, Mission, MissionOutput, MissionSettings, Observation, PersonSnapshot, VehicleSnapshot,
};
pub use planner::{FixedViewpointPlanner, OffsetFollowPlanner, Planner, PlannerContext};
