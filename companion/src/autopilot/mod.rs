//! The MAVLink 2 link to the autopilot.
//!
//! Pure "link core" (no I/O, tested with data): [`endpoint`] (address strings), [`family`]
//! (ArduPilot vs PX4 conventions), [`state`] (MAVLink messages → protocol `VehicleState` in
//! the fleet frame), [`setpoint`] (fleet-frame setpoint → SET_POSITION_TARGET_LOCAL_NED),
//! [`command`] (COMMAND_LONG building and COMMAND_ACK matching). Async shell: [`link`], [`dispatch`] (a mission request → link calls under the intent epoch).

pub mod clock;
pub mod command;
pub mod dispatch;
pub mod endpoint;
pub mod family;
pub mod link;
pub mod setpoint;
pub mod state;

pub use mavlink::dialects::ardupilotmega as mav;
