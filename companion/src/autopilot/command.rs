//! COMMAND_LONG building and COMMAND_ACK interpretation (pure).

use aircap_protocol::{AutopilotFamily, FlightMode};

use super::family::set_mode_params;
use super::mav::{self, MavCmd, MavResult};

/// A command for the autopilot, family-independent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    Arm,
    Disarm,
    SetMode(FlightMode),
    /// Climb to this height above the current position.
    Takeoff {
        altitude_m: f64,
    },
    Land,
    ReturnToLaunch,
    /// SET_MESSAGE_INTERVAL for a message id at a rate.
    MessageInterval {
        message_id: u32,
        rate_hz: f64,
    },
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommandError {
    #[error("{command:?} refused by the autopilot: {result:?}{}", retry_note(.after_retry))]
    Refused {
        command: MavCmd,
        result: MavResult,
        /// The refusal answered a re-send: the first attempt may have been executed (its
        /// ACK lost or late), so the vehicle's state, not this answer, decides.
        after_retry: bool,
    },
    #[error("{command:?}: no COMMAND_ACK after {attempts} attempts")]
    NoAck { command: MavCmd, attempts: u32 },
    #[error("{0:?} is not supported by this autopilot family")]
    Unsupported(Command),
    #[error("link down: {0}")]
    Link(String),
    #[error("{0:?} cancelled (a newer request superseded it)")]
    Cancelled(Command),
    /// Acknowledged, but the vehicle's HEARTBEAT does not show it (the ACK may have been
    /// another request's, e.g. a dropped arm's late ACCEPTED answering our disarm).
    #[error("{command:?} acknowledged but not confirmed: {what}")]
    NotConfirmed { command: Command, what: String },
}

fn retry_note(after_retry: &bool) -> &'static str {
    if *after_retry { " (answer to a re-send)" } else { "" }
}

impl CommandError {
    /// Refusals that usually clear by themselves: TEMPORARILY_REJECTED (PX4: a pre-arm check,
    /// OFFBOARD before enough setpoints), and for arming also FAILED (ArduPilot "PreArm: GPS
    /// not ready"). ArduPilot answers *every* refused DO_SET_MODE with FAILED, so that one is
    /// final for a mode change (review s7). DENIED and UNSUPPORTED are final.
    pub fn is_transient_refusal(&self) -> bool {
        match self {
            CommandError::Refused {
                result: MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
                ..
            } => true,
            CommandError::Refused {
                command,
                result: MavResult::MAV_RESULT_FAILED,
                ..
            } => *command != MavCmd::MAV_CMD_DO_SET_MODE,
            _ => false,
        }
    }

    /// Whether the command may have been executed despite the error (no ACK, or a refusal
    /// that answered a re-send): only the vehicle's state can tell.
    pub fn maybe_executed(&self) -> bool {
        matches!(
            self,
            CommandError::NoAck { .. } | CommandError::Refused { after_retry: true, .. }
        )
    }
}

/// The COMMAND_LONG for a command. `current_amsl_m` is needed by PX4's takeoff, whose
/// param7 is an AMSL altitude (ArduPilot's is relative).
pub fn command_long(
    cmd: &Command,
    family: AutopilotFamily,
    target_system: u8,
    target_component: u8,
    current_amsl_m: Option<f64>,
) -> Result<mav::COMMAND_LONG_DATA, CommandError> {
    let nan = f32::NAN;
    let (command, p) = match *cmd {
        Command::Arm => (
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        Command::Disarm => (
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        Command::SetMode(m) => {
            let (p1, p2, p3) = set_mode_params(family, m).ok_or(CommandError::Unsupported(*cmd))?;
            (MavCmd::MAV_CMD_DO_SET_MODE, [p1, p2, p3, 0.0, 0.0, 0.0, 0.0])
        }
        Command::Takeoff { altitude_m } => {
            let p7 = match family {
                AutopilotFamily::Px4 => match current_amsl_m {
                    Some(a) => (a + altitude_m) as f32,
                    None => return Err(CommandError::Unsupported(*cmd)),
                },
                _ => altitude_m as f32,
            };
            (MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0, 0.0, 0.0, nan, nan, nan, p7])
        }
        Command::Land => (MavCmd::MAV_CMD_NAV_LAND, [0.0, 0.0, 0.0, nan, nan, nan, nan]),
        Command::ReturnToLaunch => (MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0; 7]),
        Command::MessageInterval { message_id, rate_hz } => {
            let interval_us = if rate_hz > 0.0 { (1e6 / rate_hz) as f32 } else { -1.0 };
            (
                MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                [message_id as f32, interval_us, 0.0, 0.0, 0.0, 0.0, 0.0],
            )
        }
    };
    Ok(mav::COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command,
        target_system,
        target_component,
        confirmation: 0,
    })
}

/// What an incoming COMMAND_ACK means for a command we are waiting on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AckOutcome {
    /// Not ours (another command, or addressed to someone else).
    Unrelated,
    /// Still running: keep waiting without counting it as an attempt.
    InProgress,
    Accepted,
    Refused(MavResult),
}

pub fn interpret_ack(
    waiting_for: MavCmd,
    ack: &mav::COMMAND_ACK_DATA,
    our_system: u8,
    our_component: u8,
) -> AckOutcome {
    if ack.command != waiting_for {
        return AckOutcome::Unrelated;
    }
    // COMMAND_ACK's target fields are a MAVLink 2 extension that this build of the dialect
    // does not decode (feature `mav2-message-extensions` would change the struct for every
    // crate of the workspace): acks are matched by command id and source system only.
    let _ = (our_system, our_component);
    match ack.result {
        MavResult::MAV_RESULT_ACCEPTED => AckOutcome::Accepted,
        MavResult::MAV_RESULT_IN_PROGRESS => AckOutcome::InProgress,
        r => AckOutcome::Refused(r),
    }
}
