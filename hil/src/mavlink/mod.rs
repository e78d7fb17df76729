//! The autopilot's MAVLink face (ArduCopter dialect; PX4's conventions for a MAV with the PX4
//! personality: custom modes, NAV_TAKEOFF's AMSL altitude, default streams), pure: inbound
//! messages are applied to the [`World`] and answered; telemetry is built from the autopilot's
//! report. The shell only moves the resulting messages over UDP with the `mavlink` crate.

// ArduPilot still honours the legacy SET_MODE, REQUEST_DATA_STREAM, GET_HOME_POSITION and the
// *_INT / BODY_NED frame names, and so do we: companions and GCSs in the field use them.
#![allow(deprecated)]

pub mod signing;
pub mod streams;
pub mod telemetry;

use ::mavlink::dialects::ardupilotmega as ap;
use ap::{MavCmd, MavFrame, MavMessage, MavModeFlag, MavResult, PositionTargetTypemask};
use nalgebra::Vector3;

use crate::world::vehicle::autopilot::{Command, CommandResult, FORCE_DISARM_MAGIC, SetpointRejection, YawTarget};
use crate::world::vehicle::modes::CopterMode;
use crate::world::vehicle::px4::Px4Mode;
use crate::world::{SetpointPosition, SetpointRequest, VectorFrame, World};
use streams::StreamScheduler;

/// Our component id (MAV_COMP_ID_AUTOPILOT1).
pub const AUTOPILOT_COMPONENT: u8 = 1;

/// Per-link protocol state.
#[derive(Debug, Clone)]
pub struct LinkState {
    pub mav_index: usize,
    pub system_id: u8,
    pub streams: StreamScheduler,
    /// Whether GPS_GLOBAL_ORIGIN was already announced.
    pub origin_announced: bool,
    /// Setpoints that were not used, by reason (SET_POSITION_TARGET has no ACK).
    pub rejected_setpoints: u64,
    pub last_rejection: Option<SetpointRejection>,
    /// Messages received from the other side.
    pub received: u64,
    /// The MAV behaves like PX4 (from the scenario).
    pub px4: bool,
}

impl LinkState {
    pub fn new(world: &World, mav_index: usize) -> Self {
        let px4 = world.report(mav_index).px4_mode.is_some();
        let now = world.now().as_nanos();
        LinkState {
            mav_index,
            system_id: world.mav_id(mav_index).0 as u8,
            px4,
            streams: if px4 {
                StreamScheduler::new_px4(now)
            } else {
                StreamScheduler::new(now)
            },
            origin_announced: false,
            rejected_setpoints: 0,
            last_rejection: None,
            received: 0,
        }
    }
}

fn result_of(r: CommandResult) -> MavResult {
    match r {
        CommandResult::Accepted => MavResult::MAV_RESULT_ACCEPTED,
        CommandResult::TemporarilyRejected => MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
        CommandResult::Denied => MavResult::MAV_RESULT_DENIED,
        CommandResult::Unsupported => MavResult::MAV_RESULT_UNSUPPORTED,
        CommandResult::Failed => MavResult::MAV_RESULT_FAILED,
    }
}

fn ack(command: MavCmd, result: MavResult) -> MavMessage {
    MavMessage::COMMAND_ACK(ap::COMMAND_ACK_DATA { command, result })
}

/// Whether a message addressed to (`system`, `component`) is for us (0 = broadcast).
fn addressed_to_us(link: &LinkState, system: u8, component: u8) -> bool {
    (system == 0 || system == link.system_id) && (component == 0 || component == AUTOPILOT_COMPONENT)
}

/// Applies one inbound message; returns the replies (COMMAND_ACK, requested messages,
/// STATUSTEXTs of what the command caused).
pub fn handle_inbound(world: &mut World, link: &mut LinkState, msg: &MavMessage) -> Vec<MavMessage> {
    link.received += 1;
    let i = link.mav_index;
    let mut out = Vec::new();
    match msg {
        MavMessage::COMMAND_LONG(c) => {
            if !addressed_to_us(link, c.target_system, c.target_component) {
                return out;
            }
            let p = [c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7];
            let result = command(world, link, c.command, &p, &mut out);
            out.insert(0, ack(c.command, result));
        }
        MavMessage::COMMAND_INT(c) => {
            if !addressed_to_us(link, c.target_system, c.target_component) {
                return out;
            }
            let p = [c.param1, c.param2, c.param3, c.param4, c.x as f32, c.y as f32, c.z];
            let result = match c.command {
                // Position-carrying commands would need the frame; the simple ones share COMMAND_LONG's.
                MavCmd::MAV_CMD_NAV_TAKEOFF
                | MavCmd::MAV_CMD_NAV_LAND
                | MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH
                | MavCmd::MAV_CMD_DO_SET_MODE
                | MavCmd::MAV_CMD_COMPONENT_ARM_DISARM
                | MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL
                | MavCmd::MAV_CMD_REQUEST_MESSAGE
                | MavCmd::MAV_CMD_GET_HOME_POSITION => command(world, link, c.command, &p, &mut out),
                _ => MavResult::MAV_RESULT_UNSUPPORTED,
            };
            out.insert(0, ack(c.command, result));
        }
        MavMessage::SET_MODE(m) => {
            if m.target_system != link.system_id && m.target_system != 0 {
                return out;
            }
            // ArduPilot and PX4 acknowledge SET_MODE with a COMMAND_ACK for DO_SET_MODE.
            let result = if link.px4 {
                set_px4_mode(world, i, m.base_mode, Px4Mode::from_custom_mode(m.custom_mode))
            } else {
                set_mode(world, i, m.base_mode, m.custom_mode)
            };
            out.push(ack(MavCmd::MAV_CMD_DO_SET_MODE, result));
        }
        MavMessage::REQUEST_DATA_STREAM(r) if addressed_to_us(link, r.target_system, r.target_component) => {
            let now = world.now().as_nanos();
            link.streams
                .request_data_stream(r.req_stream_id as u8, r.req_message_rate, r.start_stop != 0, now);
        }
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(s) => {
            if !addressed_to_us(link, s.target_system, s.target_component) {
                return out;
            }
            let req = local_setpoint(s);
            apply_setpoint(world, link, req);
        }
        MavMessage::SET_POSITION_TARGET_GLOBAL_INT(s) => {
            if !addressed_to_us(link, s.target_system, s.target_component) {
                return out;
            }
            let req = global_setpoint(s);
            apply_setpoint(world, link, req);
        }
        // Heartbeats of ground stations/companions and everything else need no answer.
        _ => {}
    }
    out.extend(world.drain_texts(i).into_iter().map(|t| telemetry::statustext(&t)));
    out
}

fn apply_setpoint(world: &mut World, link: &mut LinkState, req: Option<SetpointRequest>) {
    let r = match req {
        Some(req) => world.setpoint(link.mav_index, &req),
        None => Err(SetpointRejection::Failed),
    };
    if let Err(e) = r {
        link.rejected_setpoints += 1;
        link.last_rejection = Some(e);
    }
}

fn set_mode(world: &mut World, i: usize, base_mode: MavModeFlag, custom_mode: u32) -> MavResult {
    if !base_mode.contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) {
        // Only ArduPilot custom modes are meaningful for a copter.
        return MavResult::MAV_RESULT_UNSUPPORTED;
    }
    match CopterMode::from_custom_mode(custom_mode) {
        Some(m) => result_of(world.command(i, Command::SetMode(m))),
        None => MavResult::MAV_RESULT_FAILED,
    }
}

fn set_px4_mode(world: &mut World, i: usize, base_mode: MavModeFlag, mode: Option<Px4Mode>) -> MavResult {
    if !base_mode.contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) {
        return MavResult::MAV_RESULT_UNSUPPORTED;
    }
    match mode {
        Some(m) => result_of(world.command(i, Command::SetPx4Mode(m))),
        // A PX4 mode this simulator does not fly (AUTO_MISSION, ACRO, …).
        None => MavResult::MAV_RESULT_UNSUPPORTED,
    }
}

fn command(world: &mut World, link: &mut LinkState, cmd: MavCmd, p: &[f32; 7], out: &mut Vec<MavMessage>) -> MavResult {
    let i = link.mav_index;
    let now = world.now().as_nanos();
    match cmd {
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
            let c = if p[0] >= 0.5 {
                Command::Arm
            } else {
                Command::Disarm {
                    force: (p[1] as f64 - FORCE_DISARM_MAGIC).abs() < 0.5,
                }
            };
            result_of(world.command(i, c))
        }
        MavCmd::MAV_CMD_NAV_TAKEOFF => {
            // ArduPilot: param7 is the altitude above home. PX4: AMSL (NaN = MIS_TAKEOFF_ALT).
            let altitude_m = if link.px4 {
                match world.home_geodetic(i) {
                    Some(home) => p[6] as f64 - home.alt_m,
                    None => f64::NAN,
                }
            } else {
                p[6] as f64
            };
            result_of(world.command(i, Command::Takeoff { altitude_m }))
        }
        MavCmd::MAV_CMD_NAV_LAND => result_of(world.command(i, Command::Land)),
        MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => result_of(world.command(i, Command::ReturnToLaunch)),
        MavCmd::MAV_CMD_DO_SET_MODE => {
            let base = MavModeFlag::from_bits_truncate(p[0] as u8);
            if link.px4 {
                // PX4: param2 = main mode, param3 = sub mode.
                set_px4_mode(world, i, base, Px4Mode::from_main_sub(p[1] as u32, p[2] as u32))
            } else {
                set_mode(world, i, base, p[1] as u32)
            }
        }
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
            if !p[0].is_finite() || p[0] < 0.0 {
                return MavResult::MAV_RESULT_DENIED;
            }
            match link.streams.set_message_interval(p[0] as u32, p[1] as f64, now) {
                Ok(()) => MavResult::MAV_RESULT_ACCEPTED,
                Err(streams::StreamError::NotStreamable(_)) => MavResult::MAV_RESULT_UNSUPPORTED,
                Err(streams::StreamError::BadInterval(_)) => MavResult::MAV_RESULT_DENIED,
            }
        }
        MavCmd::MAV_CMD_REQUEST_MESSAGE | MavCmd::MAV_CMD_GET_HOME_POSITION => {
            let id = if cmd == MavCmd::MAV_CMD_GET_HOME_POSITION {
                streams::HOME_POSITION
            } else {
                p[0] as u32
            };
            if !streams::STREAMABLE.contains(&id) {
                return MavResult::MAV_RESULT_UNSUPPORTED;
            }
            match telemetry::build(world, link, id) {
                Some(m) => {
                    out.push(m);
                    MavResult::MAV_RESULT_ACCEPTED
                }
                // E.g. HOME_POSITION before home is set.
                None => MavResult::MAV_RESULT_FAILED,
            }
        }
        _ => MavResult::MAV_RESULT_UNSUPPORTED,
    }
}

fn finite3(x: f32, y: f32, z: f32) -> Option<Vector3<f64>> {
    (x.is_finite() && y.is_finite() && z.is_finite()).then(|| Vector3::new(x as f64, y as f64, z as f64))
}

/// The ignore bits of a POSITION_TARGET_TYPEMASK, ArduPilot style: a group counts as ignored
/// when any of its axis bits is set.
struct Ignored {
    pos: bool,
    vel: bool,
    acc: bool,
    yaw: YawTarget,
}

fn ignored(mask: PositionTargetTypemask, yaw: f32, yaw_rate: f32) -> Ignored {
    let m = mask.bits();
    let yaw_t = if m & 1024 == 0 && yaw.is_finite() {
        YawTarget::Heading(yaw as f64)
    } else if m & 2048 == 0 && yaw_rate.is_finite() {
        YawTarget::Rate(yaw_rate as f64)
    } else {
        YawTarget::Hold
    };
    Ignored {
        pos: m & 0b111 != 0,
        vel: m & 0b111_000 != 0,
        acc: m & 0b111_000_000 != 0,
        yaw: yaw_t,
    }
}

/// SET_POSITION_TARGET_LOCAL_NED → a world setpoint request; `None` for frames ArduPilot
/// rejects or non-finite used fields.
pub fn local_setpoint(s: &ap::SET_POSITION_TARGET_LOCAL_NED_DATA) -> Option<SetpointRequest> {
    let ig = ignored(s.type_mask, s.yaw, s.yaw_rate);
    let (pos_of, vector_frame): (fn(Vector3<f64>) -> SetpointPosition, VectorFrame) = match s.coordinate_frame {
        MavFrame::MAV_FRAME_LOCAL_NED => (SetpointPosition::LocalNed, VectorFrame::Ned),
        MavFrame::MAV_FRAME_LOCAL_OFFSET_NED => (SetpointPosition::OffsetNed, VectorFrame::Ned),
        MavFrame::MAV_FRAME_BODY_NED | MavFrame::MAV_FRAME_BODY_OFFSET_NED => {
            (SetpointPosition::BodyOffset, VectorFrame::Body)
        }
        _ => return None,
    };
    let position = if ig.pos {
        None
    } else {
        Some(pos_of(finite3(s.x, s.y, s.z)?))
    };
    let velocity_mps = if ig.vel { None } else { Some(finite3(s.vx, s.vy, s.vz)?) };
    let accel_mps2 = if ig.acc {
        None
    } else {
        Some(finite3(s.afx, s.afy, s.afz)?)
    };
    Some(SetpointRequest {
        position,
        velocity_mps,
        accel_mps2,
        vector_frame,
        yaw: ig.yaw,
    })
}

/// SET_POSITION_TARGET_GLOBAL_INT → a world setpoint request.
pub fn global_setpoint(s: &ap::SET_POSITION_TARGET_GLOBAL_INT_DATA) -> Option<SetpointRequest> {
    let ig = ignored(s.type_mask, s.yaw, s.yaw_rate);
    let (lat, lon) = (s.lat_int as f64 * 1e-7, s.lon_int as f64 * 1e-7);
    let alt = s.alt as f64;
    let position = if ig.pos {
        None
    } else {
        if !alt.is_finite() || lat.abs() > 90.0 || lon.abs() > 180.0 {
            return None;
        }
        Some(match s.coordinate_frame {
            MavFrame::MAV_FRAME_GLOBAL | MavFrame::MAV_FRAME_GLOBAL_INT => {
                SetpointPosition::Global(aircap_protocol::geodesy::Geodetic::new(lat, lon, alt))
            }
            // No terrain database: terrain-relative altitudes are taken relative to home.
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
            | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT
            | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT => SetpointPosition::GlobalRelativeAlt {
                lat_deg: lat,
                lon_deg: lon,
                alt_above_home_m: alt,
            },
            _ => return None,
        })
    };
    let velocity_mps = if ig.vel { None } else { Some(finite3(s.vx, s.vy, s.vz)?) };
    let accel_mps2 = if ig.acc {
        None
    } else {
        Some(finite3(s.afx, s.afy, s.afz)?)
    };
    Some(SetpointRequest {
        position,
        velocity_mps,
        accel_mps2,
        vector_frame: VectorFrame::Ned,
        yaw: ig.yaw,
    })
}

/// Telemetry due now on this link (streams and the one-time origin announcement).
pub fn due_telemetry(world: &mut World, link: &mut LinkState) -> Vec<MavMessage> {
    let now = world.now().as_nanos();
    let mut out = Vec::new();
    if !link.origin_announced && link.received > 0 && world.report(link.mav_index).position_valid {
        // ArduPilot announces the EKF origin once it is set.
        if let Some(m) = telemetry::build(world, link, streams::GPS_GLOBAL_ORIGIN) {
            out.push(m);
            link.origin_announced = true;
        }
    }
    for id in link.streams.due(now) {
        out.extend(telemetry::build(world, link, id));
    }
    out
}

#[cfg(test)]
mod tests;
