//! The flight logic of a simulated ArduCopter: arming checks, modes (GUIDED, LOITER, LAND, RTL,
//! …), takeoff, GUIDED setpoints with ArduPilot's semantics and timeout, failsafes, landing
//! detection and the idle auto-disarm. Pure: commands in, an actuation and status texts out.
//!
//! Simplification (documented in docs/hil.md): with no RC transmitter, STABILIZE, ALT_HOLD and
//! BRAKE hold position like LOITER.
//!
//! Personalities: ArduPilot (the default) or PX4 ([`Personality`], per MAV in the scenario).
//! With PX4 the same flight behaviours run under PX4's modes and rules ([`super::px4`]): the
//! PX4 mode is reported, OFFBOARD needs the setpoint stream first and is left on its loss,
//! NAV_TAKEOFF climbs in AUTO_TAKEOFF then holds, refusals are TEMPORARILY_REJECTED.

use nalgebra::Vector3;

use super::controller::{PositionController, SpeedLimits, Target};
use super::dynamics::{Actuation, BodyState, MAX_YAW_RATE_RADPS, wrap_pi};
use super::modes::CopterMode;
use super::px4::{DEFAULT_TAKEOFF_ALT_M, DISARM_AFTER_LAND_S, Px4Mode, Px4State};
use super::sensors::Estimate;

/// Which firmware the simulated autopilot behaves like (`autopilot = "px4"` per MAV in the
/// scenario; ArduPilot by default).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Personality {
    #[default]
    ArduPilot,
    Px4,
}

/// ArduPilot's GUID_TIMEOUT: velocity/acceleration setpoints older than this stop the vehicle.
pub const GUIDED_TIMEOUT_S: f64 = 3.0;
/// ArduPilot's DISARM_DELAY.
pub const IDLE_DISARM_S: f64 = 10.0;
/// ArduPilot's RTL_ALT (above home).
pub const RTL_ALT_M: f64 = 15.0;
/// Below this height above home LAND descends at LAND_SPEED.
const LAND_SLOW_BELOW_M: f64 = 10.0;
const LAND_SPEED_MPS: f64 = 0.5;
/// ArduPilot's magic number for a forced disarm (param2 of ARM_DISARM).
pub const FORCE_DISARM_MAGIC: f64 = 21196.0;
/// EKF failsafe after this long without GPS while a position mode flies.
const EKF_FAILSAFE_S: f64 = 1.0;

/// How the yaw should be controlled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum YawTarget {
    /// Keep the current heading.
    Hold,
    /// NED heading (0 = north, clockwise positive), radians.
    Heading(f64),
    /// Yaw rate (clockwise positive), rad/s.
    Rate(f64),
}

/// A GUIDED setpoint in the world frame (already converted from the autopilot's local/global
/// frame), with the fields the `type_mask` did not ignore.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuidedSetpoint {
    pub position_enu_m: Option<Vector3<f64>>,
    pub velocity_enu_mps: Option<Vector3<f64>>,
    pub accel_enu_mps2: Option<Vector3<f64>>,
    pub yaw: YawTarget,
}

/// Commands of COMMAND_LONG / SET_MODE, decoded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    Arm,
    Disarm {
        force: bool,
    },
    Takeoff {
        altitude_m: f64,
    },
    Land,
    ReturnToLaunch,
    SetMode(CopterMode),
    /// PX4's DO_SET_MODE / SET_MODE (PX4 personality only).
    SetPx4Mode(Px4Mode),
}

/// MAV_RESULT equivalents.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandResult {
    Accepted,
    TemporarilyRejected,
    Denied,
    Unsupported,
    Failed,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TextSeverity {
    Critical,
    Warning,
    Info,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StatusText {
    pub severity: TextSeverity,
    pub text: String,
}

/// Why a setpoint was not used (SET_POSITION_TARGET has no ACK; logged by the shell).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetpointRejection {
    NotGuided,
    NotFlying,
    Failed,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Guided {
    /// Hold this position (takeoff complete, timed-out setpoint, mode entry).
    Hold(Vector3<f64>),
    Takeoff {
        target_z_m: f64,
        hold_xy: Vector3<f64>,
    },
    Setpoint {
        sp: GuidedSetpoint,
        received_s: f64,
    },
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum RtlPhase {
    Climb,
    Return,
    Descend,
}

/// What the autopilot can observe each step.
#[derive(Debug, Clone, Copy)]
pub struct Inputs<'a> {
    pub now_s: f64,
    pub dt_s: f64,
    pub estimate: &'a Estimate,
    pub truth: &'a BodyState,
    pub gps_ok: bool,
    pub vehicle_failed: bool,
}

#[derive(Debug, Clone)]
pub struct Autopilot {
    pub mode: CopterMode,
    pub armed: bool,
    /// EKF origin (world ENU of the estimate when GPS was first usable).
    pub ekf_origin_enu_m: Option<Vector3<f64>>,
    /// Home (set at the first fix and at every arming).
    pub home_enu_m: Option<Vector3<f64>>,
    guided: Guided,
    hold_enu_m: Vector3<f64>,
    rtl: RtlPhase,
    yaw_target: YawTarget,
    controller: PositionController,
    limits: SpeedLimits,
    landed_since_s: Option<f64>,
    gps_bad_since_s: Option<f64>,
    failure_reported: bool,
    texts: Vec<StatusText>,
    /// `Some` with the PX4 personality.
    px4: Option<Px4State>,
}

impl Autopilot {
    pub fn new(limits: SpeedLimits) -> Self {
        Autopilot {
            mode: CopterMode::Stabilize,
            armed: false,
            ekf_origin_enu_m: None,
            home_enu_m: None,
            guided: Guided::Hold(Vector3::zeros()),
            hold_enu_m: Vector3::zeros(),
            rtl: RtlPhase::Climb,
            yaw_target: YawTarget::Hold,
            controller: PositionController::default(),
            limits,
            landed_since_s: Some(0.0),
            gps_bad_since_s: None,
            failure_reported: false,
            texts: Vec::new(),
            px4: None,
        }
    }

    pub fn with_personality(mut self, p: Personality) -> Self {
        self.px4 = (p == Personality::Px4).then(Px4State::default);
        self
    }

    pub fn personality(&self) -> Personality {
        if self.px4.is_some() {
            Personality::Px4
        } else {
            Personality::ArduPilot
        }
    }

    /// The PX4 mode (PX4 personality only).
    pub fn px4_mode(&self) -> Option<Px4Mode> {
        self.px4.map(|p| p.mode)
    }

    fn say(&mut self, severity: TextSeverity, text: impl Into<String>) {
        self.texts.push(StatusText {
            severity,
            text: text.into(),
        });
    }

    /// Status texts produced since the last call.
    pub fn drain_texts(&mut self) -> Vec<StatusText> {
        std::mem::take(&mut self.texts)
    }

    pub fn landed(&self) -> bool {
        self.landed_since_s.is_some()
    }

    /// A takeoff's climb (GUIDED NAV_TAKEOFF, PX4 AUTO.TAKEOFF) is under way.
    pub fn taking_off(&self) -> bool {
        matches!(self.guided, Guided::Takeoff { .. })
    }

    /// A landing descent (LAND, RTL's final descent).
    pub fn landing(&self) -> bool {
        self.mode == CopterMode::Land || self.mode == CopterMode::Rtl && self.rtl == RtlPhase::Descend
    }

    fn set_mode_internal(&mut self, mode: CopterMode, est: &Estimate) {
        if let Some(p) = &mut self.px4 {
            p.mode = Px4Mode::of_behaviour(mode);
        }
        self.mode = mode;
        self.hold_enu_m = est.position_enu_m;
        self.guided = Guided::Hold(est.position_enu_m);
        self.yaw_target = YawTarget::Hold;
        self.rtl = RtlPhase::Climb;
    }

    pub fn command(&mut self, cmd: Command, inp: &Inputs) -> CommandResult {
        if self.px4.is_some() {
            return self.px4_command(cmd, inp);
        }
        let est = inp.estimate;
        match cmd {
            Command::Arm => {
                if self.armed {
                    return CommandResult::Accepted;
                }
                if inp.vehicle_failed {
                    self.say(TextSeverity::Critical, "PreArm: Vehicle failure");
                    return CommandResult::Failed;
                }
                if !inp.gps_ok || self.ekf_origin_enu_m.is_none() {
                    self.say(TextSeverity::Critical, "PreArm: Need 3D Fix");
                    return CommandResult::Failed;
                }
                if !self.mode.armable() {
                    self.say(TextSeverity::Critical, "Arm: Mode not armable");
                    return CommandResult::Failed;
                }
                self.armed = true;
                self.home_enu_m = Some(est.position_enu_m);
                self.hold_enu_m = est.position_enu_m;
                self.guided = Guided::Hold(est.position_enu_m);
                self.landed_since_s = Some(inp.now_s);
                self.controller.reset();
                self.say(TextSeverity::Info, "Arming motors");
                CommandResult::Accepted
            }
            Command::Disarm { force } => {
                if !self.armed {
                    return CommandResult::Accepted;
                }
                if !self.landed() && !force {
                    self.say(TextSeverity::Critical, "Disarm: not landed (use force)");
                    return CommandResult::Failed;
                }
                self.disarm("Disarming motors");
                CommandResult::Accepted
            }
            Command::Takeoff { altitude_m } => {
                if self.mode != CopterMode::Guided || !self.armed || !self.landed() || inp.vehicle_failed {
                    self.say(TextSeverity::Warning, "Takeoff: must be armed, landed and in GUIDED");
                    return CommandResult::Failed;
                }
                if !(altitude_m.is_finite() && altitude_m > 0.5 && altitude_m < 1000.0) {
                    return CommandResult::Denied;
                }
                let home_z = self.home_enu_m.map_or(est.position_enu_m.z, |h| h.z);
                self.guided = Guided::Takeoff {
                    target_z_m: home_z + altitude_m,
                    hold_xy: est.position_enu_m,
                };
                self.landed_since_s = None;
                self.controller.reset();
                CommandResult::Accepted
            }
            Command::Land => {
                self.set_mode_internal(CopterMode::Land, est);
                self.say(TextSeverity::Info, "Mode LAND");
                CommandResult::Accepted
            }
            Command::ReturnToLaunch => self.try_set_mode(CopterMode::Rtl, inp),
            Command::SetMode(m) => self.try_set_mode(m, inp),
            // PX4's mode numbers mean nothing to ArduPilot.
            Command::SetPx4Mode(_) => CommandResult::Unsupported,
        }
    }

    fn set_px4_mode(&mut self, m: Px4Mode, est: &Estimate) {
        self.set_mode_internal(m.behaviour(), est);
        if let Some(p) = &mut self.px4 {
            p.mode = m;
        }
    }

    /// PX4's commander: the same checks, PX4's modes and answers (a refusal that depends on
    /// the vehicle's state is TEMPORARILY_REJECTED, as PX4 answers it).
    fn px4_command(&mut self, cmd: Command, inp: &Inputs) -> CommandResult {
        let est = inp.estimate;
        let Some(px4) = self.px4 else {
            return CommandResult::Unsupported;
        };
        let rejected = CommandResult::TemporarilyRejected;
        let has_position = inp.gps_ok && self.ekf_origin_enu_m.is_some();
        match cmd {
            Command::Arm => {
                if self.armed {
                    return CommandResult::Accepted;
                }
                let why = if inp.vehicle_failed {
                    Some("Arming denied: vehicle failure")
                } else if !has_position {
                    Some("Arming denied: no 3D fix / position estimate")
                } else if !px4.mode.armable() {
                    Some("Arming denied: not allowed in this mode")
                } else if px4.mode == Px4Mode::Offboard && !px4.offboard.ready(inp.now_s) {
                    Some("Arming denied: offboard signal lost")
                } else {
                    None
                };
                if let Some(why) = why {
                    self.say(TextSeverity::Critical, why);
                    return rejected;
                }
                self.armed = true;
                self.home_enu_m = Some(est.position_enu_m);
                self.hold_enu_m = est.position_enu_m;
                self.guided = Guided::Hold(est.position_enu_m);
                self.landed_since_s = Some(inp.now_s);
                self.controller.reset();
                self.say(TextSeverity::Info, "Armed by external command");
                CommandResult::Accepted
            }
            Command::Disarm { force } => {
                if !self.armed {
                    return CommandResult::Accepted;
                }
                if !self.landed() && !force {
                    self.say(TextSeverity::Critical, "Disarming denied: not landed");
                    return rejected;
                }
                self.disarm("Disarmed by external command");
                CommandResult::Accepted
            }
            Command::Takeoff { altitude_m } => {
                if !self.armed || !self.landed() || inp.vehicle_failed || !has_position {
                    self.say(
                        TextSeverity::Critical,
                        "Takeoff denied: must be armed, landed, with a position",
                    );
                    return rejected;
                }
                // NAV_TAKEOFF without an altitude (NaN), or one below MIS_TAKEOFF_ALT: the default.
                let alt = if altitude_m.is_finite() && altitude_m >= DEFAULT_TAKEOFF_ALT_M {
                    altitude_m
                } else {
                    DEFAULT_TAKEOFF_ALT_M
                };
                if alt > 1000.0 {
                    return CommandResult::Denied;
                }
                let home_z = self.home_enu_m.map_or(est.position_enu_m.z, |h| h.z);
                self.set_px4_mode(Px4Mode::AutoTakeoff, est);
                self.guided = Guided::Takeoff {
                    target_z_m: home_z + alt,
                    hold_xy: est.position_enu_m,
                };
                self.landed_since_s = None;
                self.controller.reset();
                self.say(TextSeverity::Info, "Takeoff to target altitude");
                CommandResult::Accepted
            }
            Command::Land => {
                self.set_px4_mode(Px4Mode::AutoLand, est);
                CommandResult::Accepted
            }
            Command::ReturnToLaunch => self.px4_try_mode(Px4Mode::AutoRtl, inp),
            Command::SetPx4Mode(m) => self.px4_try_mode(m, inp),
            Command::SetMode(m) => self.px4_try_mode(Px4Mode::of_behaviour(m), inp),
        }
    }

    fn px4_try_mode(&mut self, m: Px4Mode, inp: &Inputs) -> CommandResult {
        let Some(px4) = self.px4 else {
            return CommandResult::Unsupported;
        };
        if m == px4.mode {
            return CommandResult::Accepted;
        }
        let has_position = inp.gps_ok && self.ekf_origin_enu_m.is_some();
        let why = if inp.vehicle_failed && m != Px4Mode::AutoLand {
            Some("Mode change denied: vehicle failure".to_string())
        } else if m.needs_position() && !has_position {
            Some(format!(
                "Switching to {} is currently not available: no position",
                m.name()
            ))
        } else if m == Px4Mode::Offboard && !px4.offboard.ready(inp.now_s) {
            // PX4: the offboard control signal must be present first (≥ 2 Hz for ≥ 1 s).
            Some("Switching to Offboard is currently not available".to_string())
        } else if m == Px4Mode::AutoRtl && self.home_enu_m.is_none() {
            Some("Switching to AUTO_RTL is currently not available: no home".to_string())
        } else if m == Px4Mode::AutoTakeoff {
            // Through NAV_TAKEOFF only (it carries the altitude).
            Some("Switching to AUTO_TAKEOFF: use NAV_TAKEOFF".to_string())
        } else {
            None
        };
        if let Some(why) = why {
            self.say(TextSeverity::Critical, why);
            return CommandResult::TemporarilyRejected;
        }
        self.set_px4_mode(m, inp.estimate);
        CommandResult::Accepted
    }

    fn try_set_mode(&mut self, m: CopterMode, inp: &Inputs) -> CommandResult {
        if m == self.mode {
            return CommandResult::Accepted;
        }
        if inp.vehicle_failed && m != CopterMode::Land {
            self.say(TextSeverity::Critical, "Mode change refused: vehicle failure");
            return CommandResult::Failed;
        }
        if m.needs_position() && (!inp.gps_ok || self.ekf_origin_enu_m.is_none()) {
            self.say(
                TextSeverity::Warning,
                format!("Mode change to {} failed: requires position", m.name()),
            );
            return CommandResult::Failed;
        }
        if m == CopterMode::Rtl && self.home_enu_m.is_none() {
            return CommandResult::Failed;
        }
        self.set_mode_internal(m, inp.estimate);
        self.say(TextSeverity::Info, format!("Mode {}", m.name()));
        CommandResult::Accepted
    }

    pub fn setpoint(&mut self, sp: GuidedSetpoint, inp: &Inputs) -> Result<(), SetpointRejection> {
        if inp.vehicle_failed {
            return Err(SetpointRejection::Failed);
        }
        if let Some(p) = &mut self.px4 {
            // Every setpoint feeds PX4's offboard control signal, in any mode; only OFFBOARD
            // flies it, and (unlike ArduCopter) also from the ground.
            p.offboard.record(inp.now_s);
            if p.mode != Px4Mode::Offboard {
                return Err(SetpointRejection::NotGuided);
            }
            if !self.armed {
                return Err(SetpointRejection::NotFlying);
            }
        } else {
            if self.mode != CopterMode::Guided {
                return Err(SetpointRejection::NotGuided);
            }
            // Like ArduCopter: a landed copter needs NAV_TAKEOFF first.
            if !self.armed || self.landed() {
                return Err(SetpointRejection::NotFlying);
            }
        }
        if sp.position_enu_m.is_none() && sp.velocity_enu_mps.is_none() && sp.accel_enu_mps2.is_none() {
            // Everything ignored: ArduPilot treats it as invalid and stops.
            self.guided = Guided::Hold(inp.estimate.position_enu_m);
        } else {
            self.guided = Guided::Setpoint {
                sp,
                received_s: inp.now_s,
            };
        }
        self.yaw_target = sp.yaw;
        Ok(())
    }

    fn disarm(&mut self, why: &str) {
        self.armed = false;
        self.landed_since_s = Some(0.0);
        self.controller.reset();
        self.say(TextSeverity::Info, why.to_string());
    }

    /// One control step.
    pub fn step(&mut self, inp: &Inputs) -> Actuation {
        let est = inp.estimate;
        if self.ekf_origin_enu_m.is_none() && inp.gps_ok {
            self.ekf_origin_enu_m = Some(est.position_enu_m);
            self.home_enu_m = Some(est.position_enu_m);
            self.say(TextSeverity::Info, "EKF3 IMU0 origin set");
            self.hold_enu_m = est.position_enu_m;
        }
        // Failsafes.
        if inp.vehicle_failed && !self.failure_reported {
            self.failure_reported = true;
            self.say(TextSeverity::Critical, "Vehicle failure: forced LAND");
            if self.mode != CopterMode::Land {
                self.set_mode_internal(CopterMode::Land, est);
            }
        }
        if inp.gps_ok {
            self.gps_bad_since_s = None;
        } else if self.gps_bad_since_s.is_none() {
            self.gps_bad_since_s = Some(inp.now_s);
        }
        let gps_bad_for = self.gps_bad_since_s.map_or(0.0, |t| inp.now_s - t);
        if self.armed && !self.landed() && self.mode.needs_position() && gps_bad_for > EKF_FAILSAFE_S {
            self.say(TextSeverity::Critical, "EKF Failsafe: changed to LAND Mode");
            self.set_mode_internal(CopterMode::Land, est);
        }
        if let Some(p) = self.px4 {
            // OFFBOARD loss failsafe (COM_OF_LOSS_T), then COM_OBL_RC_ACT without RC: Hold, or
            // Land without a position.
            if p.mode == Px4Mode::Offboard && self.armed && p.offboard.lost(inp.now_s) {
                if inp.gps_ok {
                    self.say(TextSeverity::Critical, "Failsafe activated: offboard signal lost, Hold");
                    self.set_px4_mode(Px4Mode::AutoLoiter, est);
                } else {
                    self.say(TextSeverity::Critical, "Failsafe activated: offboard signal lost, Land");
                    self.set_px4_mode(Px4Mode::AutoLand, est);
                }
            }
            // AUTO_TAKEOFF ends in Hold at the takeoff altitude.
            if p.mode == Px4Mode::AutoTakeoff
                && let Guided::Hold(at) = self.guided
            {
                self.set_px4_mode(Px4Mode::AutoLoiter, est);
                self.hold_enu_m = at;
                self.say(TextSeverity::Info, "Takeoff complete, Hold");
            }
        }
        if !self.armed {
            return Actuation::Off;
        }
        let (target, yaw) = self.target(inp);
        let accel = self.controller.update(
            &target,
            &est.position_enu_m,
            &est.velocity_enu_mps,
            &self.limits,
            inp.dt_s,
        );
        // Landing detection and idle disarm: on the ground and not asking to climb.
        let descending =
            matches!(self.mode, CopterMode::Land) || (self.mode == CopterMode::Rtl && self.rtl == RtlPhase::Descend);
        // ArduCopter on the ground leaves it only for a takeoff (NAV_TAKEOFF in GUIDED): while
        // landed, position targets — the hold point, with the estimate drifting below it —
        // keep the motors at idle (its land_complete flag). PX4 keeps its own rule.
        let wants_up =
            accel.z > 0.5 && (self.px4.is_some() || !self.landed() || matches!(self.guided, Guided::Takeoff { .. }));
        if inp.truth.on_ground && !wants_up {
            let since = *self.landed_since_s.get_or_insert(inp.now_s);
            let idle = inp.now_s - since;
            let land_disarm_s = if self.px4.is_some() { DISARM_AFTER_LAND_S } else { 1.0 };
            if descending && idle > land_disarm_s {
                self.disarm("Land complete: disarming");
                return Actuation::Off;
            }
            if idle > IDLE_DISARM_S {
                self.disarm("Disarming: idle on the ground");
                return Actuation::Off;
            }
            // Motors at idle: no lift, and no integrator wind-up against the ground.
            self.controller.reset();
            return Actuation::Off;
        }
        if !inp.truth.on_ground {
            self.landed_since_s = None;
        }
        Actuation::Accel {
            accel_enu_mps2: accel,
            yaw_rate_radps: yaw_rate(yaw, est.yaw_rad),
        }
    }

    fn target(&mut self, inp: &Inputs) -> (Target, YawTarget) {
        let est = inp.estimate;
        let hold = Target::hold;
        match self.mode {
            CopterMode::Guided => {
                if let Guided::Setpoint { sp, received_s } = self.guided {
                    let moving = sp.velocity_enu_mps.is_some() || sp.accel_enu_mps2.is_some();
                    if moving && inp.now_s - received_s > GUIDED_TIMEOUT_S {
                        // Setpoints stopped: stop and hold where we are (or the last position).
                        let p = sp.position_enu_m.unwrap_or(est.position_enu_m);
                        self.guided = Guided::Hold(p);
                        self.yaw_target = YawTarget::Hold;
                    }
                }
                match &mut self.guided {
                    Guided::Hold(p) => (hold(*p), self.yaw_target),
                    Guided::Takeoff { target_z_m, hold_xy } => {
                        let p = Vector3::new(hold_xy.x, hold_xy.y, *target_z_m);
                        if (est.position_enu_m.z - *target_z_m).abs() < 0.1 * (*target_z_m - hold_xy.z).abs().max(1.0) {
                            self.guided = Guided::Hold(p);
                        }
                        (hold(p), YawTarget::Hold)
                    }
                    Guided::Setpoint { sp, .. } => {
                        // A position+velocity target moves with its velocity, as ArduPilot's
                        // input shaping predicts it between messages.
                        if let (Some(p), Some(v)) = (sp.position_enu_m.as_mut(), sp.velocity_enu_mps) {
                            *p += v * inp.dt_s;
                        }
                        let t = Target {
                            position_xy_m: sp.position_enu_m.map(|p| [p.x, p.y]),
                            position_z_m: sp.position_enu_m.map(|p| p.z),
                            velocity_enu_mps: sp.velocity_enu_mps.unwrap_or_default(),
                            accel_enu_mps2: sp.accel_enu_mps2.unwrap_or_default(),
                        };
                        (t, self.yaw_target)
                    }
                }
            }
            CopterMode::Loiter | CopterMode::Stabilize | CopterMode::AltHold | CopterMode::Brake => {
                (hold(self.hold_enu_m), YawTarget::Hold)
            }
            CopterMode::Land => {
                let home_z = self.home_enu_m.map_or(0.0, |h| h.z);
                let vz = if est.position_enu_m.z - home_z > LAND_SLOW_BELOW_M {
                    -self.limits.down_mps
                } else {
                    -LAND_SPEED_MPS
                };
                // Without GPS only the velocity (dead-reckoned) is held horizontally.
                let xy = inp.gps_ok.then_some([self.hold_enu_m.x, self.hold_enu_m.y]);
                let t = Target {
                    position_xy_m: xy,
                    velocity_enu_mps: Vector3::new(0.0, 0.0, vz),
                    ..Default::default()
                };
                (t, YawTarget::Hold)
            }
            CopterMode::Rtl => {
                let home = self.home_enu_m.unwrap_or(self.hold_enu_m);
                let rtl_z = (home.z + RTL_ALT_M).max(self.hold_enu_m.z);
                match self.rtl {
                    RtlPhase::Climb => {
                        if est.position_enu_m.z > rtl_z - 0.5 {
                            self.rtl = RtlPhase::Return;
                        }
                        (
                            hold(Vector3::new(self.hold_enu_m.x, self.hold_enu_m.y, rtl_z)),
                            YawTarget::Hold,
                        )
                    }
                    RtlPhase::Return => {
                        let p = Vector3::new(home.x, home.y, rtl_z);
                        if (est.position_enu_m - p).xy().norm() < 1.0 && est.velocity_enu_mps.norm() < 0.5 {
                            self.rtl = RtlPhase::Descend;
                            self.hold_enu_m = p;
                        }
                        let heading = (p - est.position_enu_m).xy();
                        let yaw = if heading.norm() > 2.0 {
                            YawTarget::Heading(heading.x.atan2(heading.y))
                        } else {
                            YawTarget::Hold
                        };
                        (hold(p), yaw)
                    }
                    RtlPhase::Descend => {
                        let vz = if est.position_enu_m.z - home.z > LAND_SLOW_BELOW_M {
                            -self.limits.down_mps
                        } else {
                            -LAND_SPEED_MPS
                        };
                        let t = Target {
                            position_xy_m: Some([self.hold_enu_m.x, self.hold_enu_m.y]),
                            velocity_enu_mps: Vector3::new(0.0, 0.0, vz),
                            ..Default::default()
                        };
                        (t, YawTarget::Hold)
                    }
                }
            }
        }
    }
}

/// Yaw rate command towards a yaw target (P on the heading error, rate limited).
fn yaw_rate(target: YawTarget, yaw_rad: f64) -> f64 {
    match target {
        YawTarget::Hold => 0.0,
        YawTarget::Rate(r) => r.clamp(-MAX_YAW_RATE_RADPS, MAX_YAW_RATE_RADPS),
        YawTarget::Heading(h) => (2.0 * wrap_pi(h - yaw_rad)).clamp(-MAX_YAW_RATE_RADPS, MAX_YAW_RATE_RADPS),
    }
}
