//! The safety layer every outgoing setpoint passes, whatever the planner says (pure core).
//!
//! [`Limits`] holds the geofence and the kinematic limits; [`SafetyFilter`] turns a desired
//! setpoint into a safe one, step by step, and reports each intervention.

pub mod closing;
mod filter;
mod limits;
mod teammate;

pub use filter::{Intervention, SafeOutput, SafetyFilter, SafetyInputs};
pub use limits::{Fence, Limits};
pub use teammate::{
    FRESH_STATES_TO_RESUME, HEARTBEATS_TO_TRUST, HeardMission, MAX_STATE_LATENCY_S, MISSION_FRESH_S, MateView, SIGMA_K,
    TEAMMATE_KEEPS_REFERENCE_S, Teammate,
};

/// A position + velocity + yaw setpoint in the fleet frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setpoint {
    pub position_enu_m: [f64; 3],
    pub velocity_enu_mps: [f64; 3],
    /// NED heading, radians (0 = north, +π/2 = east).
    pub yaw_ned_rad: f64,
}

impl Setpoint {
    pub fn is_finite(&self) -> bool {
        self.position_enu_m
            .iter()
            .chain(&self.velocity_enu_mps)
            .all(|x| x.is_finite())
            && self.yaw_ned_rad.is_finite()
    }
}
