//! Fleet-frame setpoint → SET_POSITION_TARGET_LOCAL_NED (pure).

use aircap_protocol::frames::enu_to_ned;
use nalgebra::Vector3;

use super::family::type_mask;
use super::mav::{self, MavFrame, PositionTargetTypemask};
use super::state::LocalFrame;
use crate::safety::Setpoint;

/// Position + velocity + yaw in the vehicle's local NED frame (EKF origin).
pub fn local_ned_target(
    sp: &Setpoint,
    frame: &LocalFrame,
    target_system: u8,
    target_component: u8,
    time_boot_ms: u32,
) -> Option<mav::SET_POSITION_TARGET_LOCAL_NED_DATA> {
    if !sp.is_finite() {
        return None;
    }
    let fleet_ned = enu_to_ned(&Vector3::from(sp.position_enu_m));
    let local = fleet_ned - frame.offset_ned_m;
    let vel_ned = enu_to_ned(&Vector3::from(sp.velocity_enu_mps));
    Some(mav::SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms,
        x: local.x as f32,
        y: local.y as f32,
        z: local.z as f32,
        vx: vel_ned.x as f32,
        vy: vel_ned.y as f32,
        vz: vel_ned.z as f32,
        afx: 0.0,
        afy: 0.0,
        afz: 0.0,
        yaw: sp.yaw_ned_rad as f32,
        yaw_rate: 0.0,
        type_mask: PositionTargetTypemask::from_bits_truncate(type_mask::POSITION_VELOCITY_YAW),
        target_system,
        target_component,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
    })
}
