//! What the mission machine sees and says: observations in, outputs out.

use aircap_protocol::{AckResult, Alert, AutopilotFamily, FlightMode, MissionState, Timestamp};

use crate::config::{FailsafeConfig, MissionConfig};
use crate::safety::Limits;

/// What the mission needs of the vehicle state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleSnapshot {
    pub position_enu_m: [f64; 3],
    pub velocity_enu_mps: [f64; 3],
    pub yaw_ned_rad: f64,
    pub armed: bool,
    pub mode: FlightMode,
    /// The HEARTBEAT's raw custom_mode: tells modes apart that `mode` maps together (PX4
    /// POSCTL vs AUTO.LOITER) and shows any mode change that was not ours.
    pub custom_mode: u32,
    pub battery_frac: Option<f64>,
    pub battery_v: f64,
    /// EXTENDED_SYS_STATE.landed_state (both families send it at 1 Hz once asked); `None`
    /// when unknown or stale. The autopilot's own verdict (ArduCopter `land_complete`, PX4's
    /// land detector): what "known landed" means.
    pub landed: Option<LandedState>,
}

/// MAV_LANDED_STATE, as the mission needs it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LandedState {
    OnGround,
    Takeoff,
    InAir,
    Landing,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PersonSnapshot {
    pub position_enu_m: [f64; 3],
    pub velocity_enu_mps: [f64; 3],
    /// Time of the last accepted measurement behind the estimate.
    pub last_update: Timestamp,
}

/// Everything the machine observes at one tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    pub now: Timestamp,
    pub vehicle: Option<VehicleSnapshot>,
    /// The link has a live autopilot (commands can be sent).
    pub autopilot_link_ok: bool,
    /// Seconds since the autopilot's last HEARTBEAT; `None` when none was ever heard. The
    /// link failsafe trips at `failsafe.autopilot_link_lost_s`.
    pub autopilot_silence_s: Option<f64>,
    /// From the autopilot's HEARTBEAT (`Other` until known): the takeoff sequence differs.
    pub autopilot_family: AutopilotFamily,
    /// The autopilot's estimator verdict on the position (EKF_STATUS_REPORT /
    /// ESTIMATOR_STATUS); `None` when the autopilot does not report one.
    pub estimator_ok: Option<bool>,
    /// Seconds since the ground station was last heard (its heartbeat or a command);
    /// teammates do not count. `None` when it never was (the failsafe arms once it was).
    pub ground_silence_s: Option<f64>,
    pub person: Option<PersonSnapshot>,
    /// A fatal error in another part of the daemon (e.g. perception died); `None` once it
    /// has cleared.
    pub internal_error: Option<String>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AutopilotRequest {
    SetGuided,
    Arm,
    Disarm,
    Takeoff { altitude_m: f64 },
    Land,
    ReturnToLaunch,
}

/// Why an autopilot request failed, as the shell reports it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RequestFailure {
    pub reason: String,
    /// The command may have been executed anyway (no ACK, or a refusal that answered a
    /// re-send): the machine then judges by the vehicle's state.
    pub maybe_executed: bool,
    /// A refusal that usually clears by itself (PX4 TEMPORARILY_REJECTED, e.g. OFFBOARD
    /// before enough setpoints; ArduPilot FAILED): worth asking again.
    pub transient: bool,
    /// A newer request superseded it before it finished (the intent epoch moved): nothing
    /// to judge, the newer request's result follows.
    pub cancelled: bool,
}

impl RequestFailure {
    /// A definite refusal (the first attempt's answer).
    pub fn refused(reason: impl Into<String>) -> Self {
        RequestFailure {
            reason: reason.into(),
            maybe_executed: false,
            transient: false,
            cancelled: false,
        }
    }
    /// An outcome only the vehicle's state can decide.
    pub fn unknown(reason: impl Into<String>) -> Self {
        RequestFailure {
            reason: reason.into(),
            maybe_executed: true,
            transient: false,
            cancelled: false,
        }
    }
    /// A refusal that may clear by itself (asked again).
    pub fn transient(reason: impl Into<String>) -> Self {
        RequestFailure {
            reason: reason.into(),
            maybe_executed: false,
            transient: true,
            cancelled: false,
        }
    }
    /// Superseded by a newer request (see [`RequestFailure::cancelled`]).
    pub fn superseded(reason: impl Into<String>) -> Self {
        RequestFailure {
            reason: reason.into(),
            maybe_executed: false,
            transient: false,
            cancelled: true,
        }
    }
}

impl std::fmt::Display for RequestFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.reason)
    }
}

pub type RequestResult = Result<(), RequestFailure>;

#[derive(Debug, Clone, PartialEq)]
pub enum MissionOutput {
    Ack {
        request_id: u64,
        result: AckResult,
    },
    Autopilot(AutopilotRequest),
    Alert(Alert),
    /// The state changed (for logs and heartbeats).
    Transition {
        from: MissionState,
        to: MissionState,
        why: String,
    },
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionSettings {
    pub mission: MissionConfig,
    pub failsafe: FailsafeConfig,
    pub limits: Limits,
}

/// The companion's own MAVLink MAV_STATE, from the mission (pure; the link maps it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CompanionStatus {
    Standby,
    Active,
    /// A failsafe is active or an internal error persists.
    Critical,
}
