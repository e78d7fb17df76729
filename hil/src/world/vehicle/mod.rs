//! One simulated MAV: airframe truth, sensors, battery and its autopilot.

pub mod autopilot;
pub mod battery;
pub mod controller;
pub mod dynamics;
pub mod land_detector;
pub mod modes;
pub mod px4;
pub mod sensors;

use aircap_protocol::frames::CameraMount;
use aircap_protocol::messages::MavId;
use nalgebra::Vector3;

use autopilot::{Autopilot, Command, CommandResult, GuidedSetpoint, Inputs, SetpointRejection, StatusText};
use battery::Battery;
use dynamics::{AirframeLimits, BodyState};
use sensors::{Estimate, GpsSample, Sensors};

/// Everything the autopilot reports about itself at one instant (what a MAVLink stream shows).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutopilotReport {
    pub stamp_ns: i64,
    pub boot_ns: i64,
    pub mode: modes::CopterMode,
    /// The PX4 mode, with the PX4 personality (`mode` is then the behaviour it flies).
    pub px4_mode: Option<px4::Px4Mode>,
    pub armed: bool,
    pub landed: bool,
    /// What the land detector reports (EXTENDED_SYS_STATE): lags the lift-off (spool-up).
    pub landed_state: land_detector::LandedState,
    pub estimate: Estimate,
    /// `false` before the EKF origin is set: no position may be reported yet.
    pub position_valid: bool,
    pub ekf_origin_enu_m: Option<Vector3<f64>>,
    pub home_enu_m: Option<Vector3<f64>>,
    pub gps: Option<GpsSample>,
    pub battery_voltage_v: f64,
    pub battery_current_a: f64,
    pub battery_consumed_mah: f64,
    pub battery_remaining_frac: f64,
    pub failed: bool,
}

#[derive(Debug, Clone)]
pub struct Vehicle {
    pub id: MavId,
    pub truth: BodyState,
    pub sensors: Sensors,
    pub battery: Battery,
    pub autopilot: Autopilot,
    pub limits: AirframeLimits,
    pub camera_mount: CameraMount,
    pub boot_ns: i64,
    gps_ok: bool,
    failed: bool,
    land_detector: land_detector::LandDetector,
}

impl Vehicle {
    #[allow(clippy::too_many_arguments)] // one plain constructor of the parts, called once
    pub fn new(
        id: MavId,
        truth: BodyState,
        sensors: Sensors,
        battery: Battery,
        autopilot: Autopilot,
        limits: AirframeLimits,
        camera_mount: CameraMount,
        boot_ns: i64,
    ) -> Self {
        let land_detector = land_detector::LandDetector::new(autopilot.personality());
        Vehicle {
            id,
            truth,
            sensors,
            battery,
            autopilot,
            limits,
            camera_mount,
            boot_ns,
            gps_ok: false,
            failed: false,
            land_detector,
        }
    }

    pub fn estimate(&self) -> Estimate {
        self.sensors.estimate(&self.truth)
    }

    fn inputs<'a>(&self, now_ns: i64, dt_s: f64, est: &'a Estimate, truth: &'a BodyState) -> Inputs<'a> {
        Inputs {
            now_s: (now_ns - self.boot_ns) as f64 * 1e-9,
            dt_s,
            estimate: est,
            truth,
            gps_ok: self.gps_ok,
            vehicle_failed: self.failed,
        }
    }

    pub fn command(&mut self, now_ns: i64, cmd: Command) -> CommandResult {
        let est = self.estimate();
        let truth = self.truth;
        let inp = self.inputs(now_ns, 0.0, &est, &truth);
        self.autopilot.command(cmd, &inp)
    }

    pub fn setpoint(&mut self, now_ns: i64, sp: GuidedSetpoint) -> Result<(), SetpointRejection> {
        let est = self.estimate();
        let truth = self.truth;
        let inp = self.inputs(now_ns, 0.0, &est, &truth);
        self.autopilot.setpoint(sp, &inp)
    }

    /// Advance by `dt_s` (the step ending at `now_ns`); returns a GPS sample when one was output.
    #[allow(clippy::too_many_arguments)] // the environment of one step, passed as plain values
    pub fn step(
        &mut self,
        now_ns: i64,
        dt_s: f64,
        wind_enu_mps: &Vector3<f64>,
        ground_z_m: f64,
        gps_lost: bool,
        glitch_enu_m: &Vector3<f64>,
        failed: bool,
    ) -> Option<GpsSample> {
        self.failed = failed;
        let gps = self.sensors.step(now_ns, dt_s, &self.truth, gps_lost, glitch_enu_m);
        self.gps_ok = self.sensors.has_3d_fix();
        let est = self.estimate();
        let truth = self.truth;
        let act = {
            let inp = self.inputs(now_ns, dt_s, &est, &truth);
            self.autopilot.step(&inp)
        };
        dynamics::step(&mut self.truth, act, wind_enu_mps, ground_z_m, &self.limits, dt_s);
        let ap = &self.autopilot;
        self.land_detector.update(&land_detector::LandInputs {
            now_s: now_ns as f64 * 1e-9,
            armed: ap.armed,
            landed: ap.landed(),
            taking_off: ap.taking_off(),
            landing: ap.landing(),
            height_m: self.truth.position_enu_m.z,
        });
        self.battery
            .step(self.autopilot.armed, self.truth.thrust_to_weight, dt_s);
        gps
    }

    pub fn drain_texts(&mut self) -> Vec<StatusText> {
        self.autopilot.drain_texts()
    }

    pub fn report(&self, now_ns: i64) -> AutopilotReport {
        let ap = &self.autopilot;
        AutopilotReport {
            stamp_ns: now_ns,
            boot_ns: self.boot_ns,
            mode: ap.mode,
            px4_mode: ap.px4_mode(),
            armed: ap.armed,
            landed: ap.landed(),
            landed_state: self.land_detector.state(),
            estimate: self.estimate(),
            position_valid: ap.ekf_origin_enu_m.is_some(),
            ekf_origin_enu_m: ap.ekf_origin_enu_m,
            home_enu_m: ap.home_enu_m,
            gps: self.sensors.latest_gps(),
            battery_voltage_v: self.battery.voltage_v(),
            battery_current_a: self.battery.current_a,
            battery_consumed_mah: self.battery.consumed_mah,
            battery_remaining_frac: self.battery.remaining_frac(),
            failed: self.failed,
        }
    }
}
