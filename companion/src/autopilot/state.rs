//! MAVLink messages → protocol [`VehicleState`] in the fleet frame (pure).
//!
//! The fleet-frame position comes from GLOBAL_POSITION_INT through the fleet origin, never
//! from LOCAL_POSITION_NED (relative to each vehicle's own EKF origin). LOCAL_POSITION_NED
//! is only used to learn that origin's offset, which setpoints need (see [`LocalFrame`]).

use aircap_protocol::frames::{Quat, enu_from_frd_euler, ned_to_enu};
use aircap_protocol::geodesy::{FleetOrigin, Geodetic};
use aircap_protocol::{
    AutopilotFamily, AutopilotStatus, BatteryStatus, FlightMode, GpsFix, GpsStatus, LinkHealth, MavId, Timestamp,
    VehicleState,
};
use nalgebra::Vector3;

use super::family::{family_of, flight_mode, is_armed};
use super::mav::{self, GpsFixType, MavMessage};
use crate::mission::LandedState;

/// Offset between the fleet frame and the vehicle's local NED frame:
/// `fleet_ned = local_ned + offset_ned_m`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFrame {
    pub offset_ned_m: Vector3<f64>,
    /// From GPS_GLOBAL_ORIGIN (exact) rather than estimated from paired positions.
    pub from_origin: bool,
}

/// The latest of each message we use.
#[derive(Debug, Clone, Default)]
pub struct StateBuilder {
    heartbeat: Option<mav::HEARTBEAT_DATA>,
    attitude: Option<mav::ATTITUDE_DATA>,
    gps: Option<mav::GPS_RAW_INT_DATA>,
    sys: Option<mav::SYS_STATUS_DATA>,
    battery: Option<mav::BATTERY_STATUS_DATA>,
    global: Option<(mav::GLOBAL_POSITION_INT_DATA, Vector3<f64>)>,
    local: Option<mav::LOCAL_POSITION_NED_DATA>,
    local_frame: Option<LocalFrame>,
    estimator: Option<EstimatorHealth>,
    /// When the last estimator report arrived.
    estimator_at: Timestamp,
    /// EXTENDED_SYS_STATE's landed state and when it came.
    landed: Option<(LandedState, Timestamp)>,
    /// Messages refused as physically impossible (NaN angles, …): count and the last why.
    rejected: u64,
    last_rejection: Option<String>,
}

/// SYS_STATUS / BATTERY_STATUS `battery_remaining` (percent, -1 = unknown) as a fraction;
/// anything outside 0..=100 is a faulty report and means "unknown", never > 100 %.
pub fn battery_remaining_frac(percent: i8) -> Option<f64> {
    (0..=100).contains(&percent).then(|| percent as f64 / 100.0)
}

/// What the autopilot's estimator says about the position we would steer by
/// (EKF_STATUS_REPORT from ArduPilot, ESTIMATOR_STATUS from PX4).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EstimatorHealth {
    pub position_ok: bool,
    /// Which flags were missing or raised, for the alert.
    pub why: String,
}

/// ESTIMATOR_STATUS_FLAGS / EKF_STATUS_FLAGS bits (the same values in both enums).
pub mod estimator_flags {
    pub const VELOCITY_HORIZ: u32 = 2;
    pub const POS_HORIZ_ABS: u32 = 16;
    /// ESTIMATOR_GPS_GLITCH (PX4's ESTIMATOR_STATUS only).
    pub const GPS_GLITCH: u32 = 1024;
    /// ESTIMATOR_ACCEL_ERROR (PX4's ESTIMATOR_STATUS only).
    pub const ACCEL_ERROR: u32 = 2048;
    /// EKF_CONST_POS_MODE / ESTIMATOR_CONST_POS_MODE (both): no aiding, a made-up position.
    pub const CONST_POS_MODE: u32 = 128;
    /// EKF_UNINITIALIZED (ArduPilot's EKF_STATUS_FLAGS only; PX4's 1024 is GPS_GLITCH).
    pub const EKF_UNINITIALIZED: u32 = 1024;
    /// EKF_GPS_GLITCHING (ArduPilot's EKF_STATUS_FLAGS only).
    pub const EKF_GPS_GLITCHING: u32 = 32768;
}

/// Which report the flags came in (the bit values above 512 differ between them).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EstimatorReport {
    /// ArduPilot's EKF_STATUS_REPORT (EKF_STATUS_FLAGS).
    ArduPilotEkf,
    /// PX4's ESTIMATOR_STATUS (ESTIMATOR_STATUS_FLAGS).
    Px4Estimator,
}

/// An estimator report older than this is no verdict any more: the position is not trusted
/// (reports come at `autopilot.status_rate_hz`, ≥ 0.1 Hz… so a healthy stream is far
/// fresher; one that stops must not leave its last "good" standing for ever).
pub const ESTIMATOR_STALE_S: f64 = 5.0;

/// Judge estimator flags: absolute horizontal position and horizontal velocity valid, not in
/// constant-position mode, no GPS glitch (either family's bit), no accelerometer error (PX4),
/// EKF initialised (ArduPilot).
pub fn judge_estimator(flags: u32, report: EstimatorReport) -> EstimatorHealth {
    use estimator_flags::*;
    let glitch_bits = match report {
        EstimatorReport::Px4Estimator => GPS_GLITCH | ACCEL_ERROR,
        EstimatorReport::ArduPilotEkf => 0,
    };
    let mut missing = Vec::new();
    if flags & CONST_POS_MODE != 0 {
        missing.push("constant position mode (no aiding)");
    }
    if report == EstimatorReport::ArduPilotEkf {
        if flags & EKF_UNINITIALIZED != 0 {
            missing.push("EKF not initialised");
        }
        if flags & EKF_GPS_GLITCHING != 0 {
            missing.push("GPS glitching");
        }
    }
    if flags & POS_HORIZ_ABS == 0 {
        missing.push("no absolute horizontal position");
    }
    if flags & VELOCITY_HORIZ == 0 {
        missing.push("no horizontal velocity");
    }
    if flags & glitch_bits & GPS_GLITCH != 0 {
        missing.push("GPS glitch");
    }
    if flags & glitch_bits & ACCEL_ERROR != 0 {
        missing.push("accelerometer error");
    }
    EstimatorHealth {
        position_ok: missing.is_empty(),
        why: if missing.is_empty() {
            "ok".into()
        } else {
            missing.join(", ")
        },
    }
}

/// A landed state older than this is unknown (it is streamed at 1 Hz).
pub const LANDED_STATE_STALE_S: f64 = 3.0;

/// MAV_LANDED_STATE → the mission's; UNDEFINED is `None`.
pub fn landed_state(l: mav::MavLandedState) -> Option<LandedState> {
    use mav::MavLandedState as L;
    match l {
        L::MAV_LANDED_STATE_ON_GROUND => Some(LandedState::OnGround),
        L::MAV_LANDED_STATE_IN_AIR => Some(LandedState::InAir),
        L::MAV_LANDED_STATE_TAKEOFF => Some(LandedState::Takeoff),
        L::MAV_LANDED_STATE_LANDING => Some(LandedState::Landing),
        L::MAV_LANDED_STATE_UNDEFINED => None,
    }
}

/// Offset estimates further apart than this mean the EKF origin was reset: start over.
const ORIGIN_RESET_JUMP_M: f64 = 5.0;
/// Pair GLOBAL_POSITION_INT and LOCAL_POSITION_NED only when this close in autopilot time.
const PAIR_WINDOW_MS: i64 = 30;
const OFFSET_SMOOTHING: f64 = 0.1;

impl StateBuilder {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn family(&self) -> Option<AutopilotFamily> {
        self.heartbeat.as_ref().map(|h| family_of(h.autopilot))
    }

    pub fn status(&self) -> Option<AutopilotStatus> {
        let h = self.heartbeat.as_ref()?;
        let family = family_of(h.autopilot);
        Some(AutopilotStatus {
            family,
            mode: flight_mode(family, h.custom_mode),
            custom_mode: h.custom_mode,
            armed: is_armed(h.base_mode),
        })
    }

    /// `None` while the autopilot has not reported its estimator (not every one does).
    pub fn estimator(&self) -> Option<&EstimatorHealth> {
        self.estimator.as_ref()
    }

    /// The verdict at `now`: a report older than [`ESTIMATOR_STALE_S`] does not count as good.
    pub fn estimator_at(&self, now: Timestamp) -> Option<EstimatorHealth> {
        let e = self.estimator.as_ref()?;
        let age_s = now.seconds_since(self.estimator_at);
        if age_s > ESTIMATOR_STALE_S {
            Some(EstimatorHealth {
                position_ok: false,
                why: format!("no estimator report for {age_s:.1} s (last: {})", e.why),
            })
        } else {
            Some(e.clone())
        }
    }

    /// EXTENDED_SYS_STATE's landed state at `now`; `None` when unknown (UNDEFINED) or older
    /// than [`LANDED_STATE_STALE_S`].
    pub fn landed_at(&self, now: Timestamp) -> Option<LandedState> {
        let (l, at) = self.landed?;
        (now.seconds_since(at) <= LANDED_STATE_STALE_S).then_some(l)
    }

    /// How many messages were refused as impossible, and why the last one was.
    pub fn rejected(&self) -> (u64, Option<&str>) {
        (self.rejected, self.last_rejection.as_deref())
    }

    fn reject(&mut self, why: String) {
        self.rejected += 1;
        if self.rejected <= 5 || self.rejected.is_multiple_of(100) {
            tracing::warn!(rejected = self.rejected, "autopilot message ignored: {why}");
        }
        self.last_rejection = Some(why);
    }

    pub fn local_frame(&self) -> Option<LocalFrame> {
        self.local_frame
    }

    /// Forget everything (after a reconnect the autopilot may have rebooted).
    pub fn clear(&mut self) {
        *self = Self::default();
    }

    /// Feed one message from the autopilot; returns a new state on each position update.
    pub fn on_message(
        &mut self,
        mav_id: MavId,
        origin: &FleetOrigin,
        msg: &MavMessage,
        now: Timestamp,
        link: LinkHealth,
    ) -> Option<VehicleState> {
        match msg {
            MavMessage::HEARTBEAT(h) => self.heartbeat = Some(h.clone()),
            MavMessage::ATTITUDE(a) => {
                let v = [a.roll, a.pitch, a.yaw, a.rollspeed, a.pitchspeed, a.yawspeed];
                if v.iter().all(|x| x.is_finite()) {
                    self.attitude = Some(a.clone());
                } else {
                    // Keep the last good attitude: a NaN yaw must not reach the mission.
                    self.reject(format!(
                        "ATTITUDE with a non-finite angle or rate (roll {}, pitch {}, yaw {}, rates {:?})",
                        a.roll,
                        a.pitch,
                        a.yaw,
                        &v[3..]
                    ));
                }
            }
            MavMessage::GPS_RAW_INT(g) => self.gps = Some(g.clone()),
            MavMessage::SYS_STATUS(s) => self.sys = Some(s.clone()),
            MavMessage::BATTERY_STATUS(b) if b.id == 0 => self.battery = Some(b.clone()),
            MavMessage::EXTENDED_SYS_STATE(e) => {
                self.landed = landed_state(e.landed_state).map(|l| (l, now));
            }
            MavMessage::EKF_STATUS_REPORT(e) => {
                self.estimator = Some(judge_estimator(e.flags.bits() as u32, EstimatorReport::ArduPilotEkf));
                self.estimator_at = now;
            }
            MavMessage::ESTIMATOR_STATUS(e) => {
                self.estimator = Some(judge_estimator(e.flags.bits() as u32, EstimatorReport::Px4Estimator));
                self.estimator_at = now;
            }
            MavMessage::GPS_GLOBAL_ORIGIN(o) => {
                let g = Geodetic::new(
                    o.latitude as f64 * 1e-7,
                    o.longitude as f64 * 1e-7,
                    o.altitude as f64 * 1e-3,
                );
                let offset = origin.geodetic_to_ned(&g);
                if offset.iter().all(|x| x.is_finite()) {
                    self.local_frame = Some(LocalFrame {
                        offset_ned_m: offset,
                        from_origin: true,
                    });
                }
            }
            MavMessage::LOCAL_POSITION_NED(l) => {
                self.local = Some(l.clone());
                self.pair_offset();
            }
            MavMessage::GLOBAL_POSITION_INT(p) => {
                let g = Geodetic::new(p.lat as f64 * 1e-7, p.lon as f64 * 1e-7, p.alt as f64 * 1e-3);
                if !(g.lat_deg.abs() <= 90.0 && g.lon_deg.abs() <= 180.0) || (p.lat == 0 && p.lon == 0) {
                    // No position yet (ArduPilot sends zeros before the EKF origin is set).
                    return None;
                }
                let fleet_ned = origin.geodetic_to_ned(&g);
                self.global = Some((p.clone(), fleet_ned));
                self.pair_offset();
                return self.build(mav_id, g, &fleet_ned, p, now, link);
            }
            _ => {}
        }
        None
    }

    fn pair_offset(&mut self) {
        if self.local_frame.is_some_and(|f| f.from_origin) {
            return;
        }
        let (Some((g, fleet_ned)), Some(l)) = (&self.global, &self.local) else {
            return;
        };
        let dt_ms = l.time_boot_ms as i64 - g.time_boot_ms as i64;
        if dt_ms.abs() > PAIR_WINDOW_MS {
            return;
        }
        // Bring the local sample to the global sample's time with its velocity.
        let dt_s = dt_ms as f64 * 1e-3;
        let local = Vector3::new(l.x as f64, l.y as f64, l.z as f64)
            - Vector3::new(l.vx as f64, l.vy as f64, l.vz as f64) * dt_s;
        let sample = fleet_ned - local;
        if !sample.iter().all(|x| x.is_finite()) {
            return;
        }
        self.local_frame = Some(match self.local_frame {
            Some(f) if (f.offset_ned_m - sample).norm() < ORIGIN_RESET_JUMP_M => LocalFrame {
                offset_ned_m: f.offset_ned_m + (sample - f.offset_ned_m) * OFFSET_SMOOTHING,
                from_origin: false,
            },
            _ => LocalFrame {
                offset_ned_m: sample,
                from_origin: false,
            },
        });
    }

    fn build(
        &self,
        mav_id: MavId,
        geodetic: Geodetic,
        fleet_ned: &Vector3<f64>,
        p: &mav::GLOBAL_POSITION_INT_DATA,
        now: Timestamp,
        link: LinkHealth,
    ) -> Option<VehicleState> {
        let position_enu = ned_to_enu(fleet_ned);
        let vel_ned = Vector3::new(p.vx as f64, p.vy as f64, p.vz as f64) * 0.01;
        let velocity_enu = ned_to_enu(&vel_ned);
        let attitude = match &self.attitude {
            Some(a) => enu_from_frd_euler(a.roll as f64, a.pitch as f64, a.yaw as f64),
            None if p.hdg != u16::MAX => enu_from_frd_euler(0.0, 0.0, (p.hdg as f64 * 0.01).to_radians()),
            None => enu_from_frd_euler(0.0, 0.0, 0.0),
        };
        let (fix, satellites, h_acc, v_acc, vel_acc) = match &self.gps {
            Some(g) => {
                // h_acc/v_acc are MAVLink 2 extensions not decoded by this dialect build
                // (see command.rs): accuracy from the DOPs.
                (
                    gps_fix(g.fix_type),
                    g.satellites_visible,
                    hdop_sigma(g.eph),
                    hdop_sigma(g.epv),
                    None::<f64>,
                )
            }
            None => (GpsFix::NoFix, 0, None, None, None),
        };
        // Unknown accuracy: a deliberately pessimistic consumer-GPS figure.
        let sh = h_acc.unwrap_or(2.5);
        let sv = v_acc.unwrap_or(5.0);
        let svel = vel_acc.unwrap_or(0.5);
        let battery = match (&self.battery, &self.sys) {
            (Some(b), _) if b.voltages[0] != u16::MAX => BatteryStatus {
                voltage_v: b.voltages[0] as f64 * 1e-3,
                remaining_frac: battery_remaining_frac(b.battery_remaining),
            },
            (_, Some(s)) => BatteryStatus {
                voltage_v: if s.voltage_battery == u16::MAX {
                    0.0
                } else {
                    s.voltage_battery as f64 * 1e-3
                },
                remaining_frac: battery_remaining_frac(s.battery_remaining),
            },
            _ => BatteryStatus {
                voltage_v: 0.0,
                remaining_frac: None,
            },
        };
        let autopilot = self.status().unwrap_or(AutopilotStatus {
            family: AutopilotFamily::Other,
            mode: FlightMode::Other,
            custom_mode: 0,
            armed: false,
        });
        Some(VehicleState {
            mav: mav_id,
            stamp: now,
            position_enu_m: position_enu.into(),
            geodetic,
            velocity_enu_mps: velocity_enu.into(),
            attitude: Quat::from_rot(&attitude),
            position_cov_m2: diag3(sh * sh, sh * sh, sv * sv),
            velocity_cov_m2ps2: diag3(svel * svel, svel * svel, svel * svel),
            autopilot,
            battery,
            gps: GpsStatus {
                fix,
                satellites,
                h_acc_m: h_acc,
                v_acc_m: v_acc,
            },
            link,
        })
    }
}

/// GPS_RAW_INT eph/epv are DOP × 100; a rough 1σ = DOP × 1.5 m, `None` when unknown.
fn hdop_sigma(dop_x100: u16) -> Option<f64> {
    if dop_x100 == u16::MAX || dop_x100 == 0 {
        None
    } else {
        Some((dop_x100 as f64 * 0.01 * 1.5).max(0.3))
    }
}

fn diag3(a: f64, b: f64, c: f64) -> [[f64; 3]; 3] {
    [[a, 0.0, 0.0], [0.0, b, 0.0], [0.0, 0.0, c]]
}

pub fn gps_fix(t: GpsFixType) -> GpsFix {
    match t {
        GpsFixType::GPS_FIX_TYPE_NO_GPS => GpsFix::NoGps,
        GpsFixType::GPS_FIX_TYPE_NO_FIX => GpsFix::NoFix,
        GpsFixType::GPS_FIX_TYPE_2D_FIX => GpsFix::Fix2d,
        GpsFixType::GPS_FIX_TYPE_3D_FIX => GpsFix::Fix3d,
        GpsFixType::GPS_FIX_TYPE_DGPS => GpsFix::Dgps,
        GpsFixType::GPS_FIX_TYPE_RTK_FLOAT => GpsFix::RtkFloat,
        GpsFixType::GPS_FIX_TYPE_RTK_FIXED => GpsFix::RtkFixed,
        _ => GpsFix::Fix3d,
    }
}
