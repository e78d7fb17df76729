//! Where to fly while following. The formation planner (its own issue) plugs in through
//! [`Planner`]; until then [`FixedViewpointPlanner`] holds a configured viewpoint and
//! [`OffsetFollowPlanner`] keeps the viewpoint's offset from the person as the person moves;
//! both turn the camera toward the person. Every setpoint still passes the safety layer.

use aircap_protocol::frames::heading_ned_rad;
use nalgebra::Vector3;

use crate::safety::Setpoint;

use super::types::{PersonSnapshot, VehicleSnapshot};

pub struct PlannerContext<'a> {
    pub vehicle: &'a VehicleSnapshot,
    /// The latest person estimate, when fresh.
    pub person: Option<&'a PersonSnapshot>,
    /// Where the person is expected when there is no estimate.
    pub person_expected_enu_m: [f64; 3],
}

pub trait Planner: Send {
    /// The desired setpoint; `None` holds.
    fn desired(&mut self, ctx: &PlannerContext) -> Option<Setpoint>;
}

pub struct FixedViewpointPlanner {
    pub viewpoint_enu_m: [f64; 3],
}

impl Planner for FixedViewpointPlanner {
    fn desired(&mut self, ctx: &PlannerContext) -> Option<Setpoint> {
        let look_at = ctx
            .person
            .map(|p| p.position_enu_m)
            .unwrap_or(ctx.person_expected_enu_m);
        Some(Setpoint {
            position_enu_m: self.viewpoint_enu_m,
            velocity_enu_mps: [0.0; 3],
            yaw_ned_rad: yaw_toward(&ctx.vehicle.position_enu_m, &look_at).unwrap_or(ctx.vehicle.yaw_ned_rad),
        })
    }
}

/// Keeps this MAV at a fixed horizontal offset from the person (the configured viewpoint
/// relative to where the person was expected) at the viewpoint's altitude, with the person's
/// horizontal velocity as feed-forward. Without a person estimate it holds the viewpoint.
pub struct OffsetFollowPlanner {
    pub viewpoint_enu_m: [f64; 3],
    pub person_expected_enu_m: [f64; 3],
}

impl Planner for OffsetFollowPlanner {
    fn desired(&mut self, ctx: &PlannerContext) -> Option<Setpoint> {
        let Some(p) = ctx.person else {
            return FixedViewpointPlanner {
                viewpoint_enu_m: self.viewpoint_enu_m,
            }
            .desired(ctx);
        };
        let offset = [0, 1].map(|k| self.viewpoint_enu_m[k] - self.person_expected_enu_m[k]);
        let position_enu_m = [
            p.position_enu_m[0] + offset[0],
            p.position_enu_m[1] + offset[1],
            self.viewpoint_enu_m[2],
        ];
        Some(Setpoint {
            position_enu_m,
            velocity_enu_mps: [p.velocity_enu_mps[0], p.velocity_enu_mps[1], 0.0],
            yaw_ned_rad: yaw_toward(&ctx.vehicle.position_enu_m, &p.position_enu_m).unwrap_or(ctx.vehicle.yaw_ned_rad),
        })
    }
}

/// NED heading from `from` toward `to`; `None` when they are (horizontally) the same point.
pub fn yaw_toward(from_enu_m: &[f64; 3], to_enu_m: &[f64; 3]) -> Option<f64> {
    let d = Vector3::new(to_enu_m[0] - from_enu_m[0], to_enu_m[1] - from_enu_m[1], 0.0);
    if d.norm() < 0.05 {
        None
    } else {
        Some(heading_ned_rad(&d))
    }
}
