//! Every message that crosses a process boundary. Units are in field names (`_m`, `_mps`,
//! `_rad`, `_px`, `_s`), frames too (`_enu` = world fleet frame, see [`crate::frames`]).
//!
//! Messages are plain data: no methods that do I/O, no clocks. Each implements
//! [`Validate`](crate::validate::Validate) and [`WireMessage`](crate::codec::WireMessage).

use serde::{Deserialize, Serialize};

use crate::camera::Intrinsics;
use crate::frames::{CameraMount, Quat, WirePose};
use crate::geodesy::Geodetic;
use crate::time::Timestamp;

/// A MAV's identity within a fleet (not the MAVLink system id, which is per link).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct MavId(pub u16);

impl std::fmt::Display for MavId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "mav{}", self.0)
    }
}

/// 3×3 covariance, row-major, in the units² and frame of the quantity it belongs to.
pub type Cov3 = [[f64; 3]; 3];

/// Which autopilot firmware family is on the other end of the MAVLink link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum AutopilotFamily {
    ArduPilot,
    Px4,
    Other,
}

/// Flight mode, mapped from the family's custom mode; `custom_mode` keeps the raw number.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum FlightMode {
    Stabilize,
    AltHold,
    Loiter,
    /// ArduPilot GUIDED / PX4 OFFBOARD: accepts our setpoints.
    Guided,
    Auto,
    Land,
    Rtl,
    Other,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum GpsFix {
    NoGps,
    NoFix,
    Fix2d,
    Fix3d,
    Dgps,
    RtkFloat,
    RtkFixed,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AutopilotStatus {
    pub family: AutopilotFamily,
    pub mode: FlightMode,
    pub custom_mode: u32,
    pub armed: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BatteryStatus {
    pub voltage_v: f64,
    /// 0..1, `None` when the autopilot does not estimate it.
    pub remaining_frac: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GpsStatus {
    pub fix: GpsFix,
    pub satellites: u8,
    /// Horizontal / vertical accuracy estimates (1σ), metres, when reported.
    pub h_acc_m: Option<f64>,
    pub v_acc_m: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LinkHealth {
    /// Autopilot heartbeats are arriving.
    pub autopilot_link_ok: bool,
    /// Seconds since the last autopilot message.
    pub autopilot_silence_s: f64,
    /// MAVLink frames dropped or undecodable since start.
    pub mavlink_errors: u64,
}

/// A MAV's state as estimated by its autopilot (what the MAV believes; hil truth is separate).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleState {
    pub mav: MavId,
    /// Time of the underlying autopilot estimate.
    pub stamp: Timestamp,
    /// Reference point (GPS antenna / EKF point) in the world frame.
    pub position_enu_m: [f64; 3],
    pub geodetic: Geodetic,
    pub velocity_enu_mps: [f64; 3],
    /// Attitude `enu_from_frd`.
    pub attitude: Quat,
    pub position_cov_m2: Cov3,
    pub velocity_cov_m2ps2: Cov3,
    pub autopilot: AutopilotStatus,
    pub battery: BatteryStatus,
    pub gps: GpsStatus,
    pub link: LinkHealth,
}

/// Axis-aligned rectangle in full-image pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PixelRect {
    pub x_min_px: f64,
    pub y_min_px: f64,
    pub x_max_px: f64,
    pub y_max_px: f64,
}

impl PixelRect {
    pub fn width_px(&self) -> f64 {
        self.x_max_px - self.x_min_px
    }
    pub fn height_px(&self) -> f64 {
        self.y_max_px - self.y_min_px
    }
    pub fn area_px2(&self) -> f64 {
        self.width_px().max(0.0) * self.height_px().max(0.0)
    }
    /// Intersection over union; 0 for disjoint or empty rectangles.
    pub fn iou(&self, o: &PixelRect) -> f64 {
        let ix = (self.x_max_px.min(o.x_max_px) - self.x_min_px.max(o.x_min_px)).max(0.0);
        let iy = (self.y_max_px.min(o.y_max_px) - self.y_min_px.max(o.y_min_px)).max(0.0);
        let inter = ix * iy;
        let union = self.area_px2() + o.area_px2() - inter;
        if union > 0.0 { inter / union } else { 0.0 }
    }
}

/// One person box.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BoxDetection {
    pub rect: PixelRect,
    /// Detector confidence 0..1.
    pub score: f64,
    /// Variances of x_min, y_min, x_max, y_max, px².
    pub corner_var_px2: [f64; 4],
}

/// What one camera frame's detector run found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PersonDetections {
    pub mav: MavId,
    /// Capture time of the image.
    pub image_stamp: Timestamp,
    pub image_seq: u64,
    pub image_width_px: u32,
    pub image_height_px: u32,
    /// The region the detector looked at (the whole image when it had no ROI).
    pub roi: PixelRect,
    pub detections: Vec<BoxDetection>,
    /// Camera pose (`enu_from_optical`) at capture time, from this MAV's self-pose.
    pub camera_pose: WirePose,
    /// Detector name (model description), for provenance.
    pub detector: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum TrackStatus {
    /// No measurement accepted yet (or reset).
    Searching,
    Tracking,
    /// Predicting without recent measurements.
    Coasting,
}

/// A MAV's fused estimate of the person (CDT filter output).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PersonEstimate {
    pub producer: MavId,
    pub stamp: Timestamp,
    pub status: TrackStatus,
    pub position_enu_m: [f64; 3],
    pub velocity_enu_mps: [f64; 3],
    /// Covariance of (position, velocity), row-major 6×6.
    pub covariance: [[f64; 6]; 6],
    /// The producer's estimated self-localisation offset (world frame), metres.
    pub self_offset_enu_m: [f64; 3],
    /// Time of the last measurement accepted.
    pub last_update: Timestamp,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryPoint {
    pub position_enu_m: [f64; 3],
    pub velocity_enu_mps: [f64; 3],
}

/// A MAV's planned trajectory over the horizon, for teammates' avoidance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannedTrajectory {
    pub mav: MavId,
    /// Time of the first point.
    pub stamp: Timestamp,
    /// Spacing of the points.
    pub dt_s: f64,
    pub points: Vec<TrajectoryPoint>,
}

/// Formation geometry and limits the planner follows.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FormationSettings {
    /// Horizontal distance from the person.
    pub radius_m: f64,
    /// Height above the person.
    pub altitude_above_person_m: f64,
    /// Minimum distance between MAVs.
    pub min_separation_m: f64,
    /// Keep-out radius around the person.
    pub person_keepout_m: f64,
    pub max_horizontal_speed_mps: f64,
    pub max_vertical_speed_mps: f64,
}

impl Default for FormationSettings {
    /// The paper's: 8 m away, 8 m above, 5 m/s horizontal, 0.5 m/s vertical.
    fn default() -> Self {
        FormationSettings {
            radius_m: 8.0,
            altitude_above_person_m: 8.0,
            min_separation_m: 3.0,
            person_keepout_m: 5.0,
            max_horizontal_speed_mps: 5.0,
            max_vertical_speed_mps: 0.5,
        }
    }
}

/// Whom a command addresses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum CommandTarget {
    AllMavs,
    Mav(MavId),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum CommandKind {
    /// Start recording; files are named after the session.
    RecordStart {
        session: String,
    },
    RecordStop,
    Takeoff {
        altitude_m: f64,
    },
    /// Search for and follow the person in formation.
    Follow,
    /// Hold the current position.
    Hold,
    Land,
    /// Return to launch.
    ReturnToLaunch,
    /// Emergency: stop following and land immediately.
    Abort,
    SetFormation(FormationSettings),
    /// Fly to a position in the fleet frame (ENU about the fleet origin) and hold there,
    /// optionally facing `yaw_deg` (NED yaw: 0 = north, clockwise positive); the
    /// companion's safety layer still applies.
    GoTo {
        position_enu_m: [f64; 3],
        yaw_deg: Option<f64>,
    },
    /// Declare a teammate gone (crashed, powered off, radio dead and accounted for): the
    /// companions stop keeping out of its last known position and stop holding for it, until
    /// it is heard again. Refused for a teammate that is heard.
    ForgetTeammate {
        mav: MavId,
    },
}

/// An operator command; every receiver acknowledges it with the same `request_id`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OperatorCommand {
    pub request_id: u64,
    pub target: CommandTarget,
    pub issued: Timestamp,
    pub kind: CommandKind,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum AckResult {
    Accepted,
    /// Refused in the current state (e.g. takeoff while flying), with why.
    Rejected {
        reason: String,
    },
    /// Accepted but failed while executing (e.g. autopilot refused to arm).
    Failed {
        reason: String,
    },
    Completed,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CommandAck {
    pub request_id: u64,
    pub mav: MavId,
    pub stamp: Timestamp,
    pub result: AckResult,
}

/// A camera's calibration (intrinsics and its mount on the MAV).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraCalibration {
    pub mav: MavId,
    pub camera: String,
    pub intrinsics: Intrinsics,
    pub mount: CameraMount,
}

/// Mission state of a companion (the state machine's state, shared for the operator).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum MissionState {
    Idle,
    Armed,
    TakingOff,
    Searching,
    Following,
    Holding,
    Landing,
    Landed,
    ReturningToLaunch,
    /// A failsafe took over; the field says which in the heartbeat's alerts.
    Failsafe,
    /// A pilot (RC) or another ground station changed the flight mode: the companion sends
    /// nothing until the operator re-engages (Hold, Follow, GoTo).
    PilotControl,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum NodeRole {
    Companion,
    GroundStation,
    Simulator,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Severity {
    Info,
    Warning,
    Critical,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Alert {
    pub severity: Severity,
    /// Stable machine-readable code, e.g. `recording.disk_full`.
    pub code: String,
    pub text: String,
}

/// Periodic liveness and health of a node (≈ 1–2 Hz).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Heartbeat {
    pub node: String,
    pub role: NodeRole,
    pub mav: Option<MavId>,
    pub stamp: Timestamp,
    pub uptime_s: f64,
    pub mission: Option<MissionState>,
    pub recording: bool,
    pub alerts: Vec<Alert>,
    // --- recorder status for the operator's per-MAV panel (issue 13, `gui`) ---
    /// The recorder's counters and the recording disk; `None` from nodes that do not record.
    #[serde(default)]
    pub recorder: Option<RecorderStatus>,
    // --- end of the recorder status block ---
    /// The companion's health over its last window (issue 14: degrade visibly); `None` from
    /// nodes that do not measure it.
    #[serde(default)]
    pub health: Option<HealthReport>,
}

/// A companion's pipeline health over one window (≈ 0.5 s), as its budgets judge it
/// (`companion/src/control/health.rs`). Counters are for the window, not totals.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct HealthReport {
    pub window_s: f64,
    /// Detector runs per second; `None` without perception.
    pub detector_hz: Option<f64>,
    /// Age of the newest person measurement at the control loop; `None` when none.
    pub data_age_s: Option<f64>,
    pub frames_captured: u64,
    pub frames_recorded: u64,
    /// Frames the recorder could not take (its queue was full).
    pub frames_recorder_dropped: u64,
    /// Frames the detector skipped by policy (it was busy).
    pub frames_detector_skipped: u64,
    pub loop_overruns: u64,
}

/// A companion's recording state as the operator sees it (in its heartbeat).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct RecorderStatus {
    /// Camera frames written to the current recording (0 when not recording).
    pub frames_recorded: u64,
    /// Frames the current recording dropped (its encoder queue was full).
    pub frames_dropped: u64,
    /// Free space for an unprivileged writer on the recording directory's file system;
    /// `None` when it could not be read.
    pub free_disk_bytes: Option<u64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ImageEncoding {
    /// Packed 8-bit RGB, row-major, no padding.
    Rgb8,
    Jpeg,
}

/// Ground truth the simulator attaches to a rendered frame (hil only; never in the field).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameTruth {
    /// Tight box of the visible person, `None` when not in view.
    pub person_box: Option<PixelRect>,
    /// SMPL-24 joints in pixels; `None` for joints behind the camera.
    pub joints_px: Vec<Option<[f64; 2]>>,
    /// True camera pose at capture (`enu_from_optical`).
    pub camera_pose: WirePose,
}

/// One camera image (hil camera transport, and thumbnails for the operator).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraFrame {
    pub mav: MavId,
    /// Capture time (mid-exposure).
    pub stamp: Timestamp,
    pub seq: u64,
    pub width_px: u32,
    pub height_px: u32,
    pub encoding: ImageEncoding,
    #[serde(with = "serde_bytes_compat")]
    pub data: Vec<u8>,
    pub truth: Option<FrameTruth>,
}

/// A small, low-rate JPEG of a MAV's camera for the operator (≈ 2 Hz, a few kB), with the
/// detector's region of interest and boxes of the newest detections, in full-image pixels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Thumbnail {
    pub mav: MavId,
    /// Capture time of the source frame.
    pub stamp: Timestamp,
    pub seq: u64,
    /// Size of the full camera image that `roi` and `detections` refer to.
    pub source_width_px: u32,
    pub source_height_px: u32,
    /// Size of the JPEG.
    pub width_px: u32,
    pub height_px: u32,
    #[serde(with = "serde_bytes_compat")]
    pub jpeg: Vec<u8>,
    /// The detector's region of interest of the newest detections, if any arrived.
    pub roi: Option<PixelRect>,
    pub detections: Vec<BoxDetection>,
    /// Capture time of the frame the detections came from.
    pub detections_stamp: Option<Timestamp>,
}

/// The simulated person's ground truth at one instant (hil only).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PersonTruth {
    pub stamp: Timestamp,
    /// Pelvis position, world ENU.
    pub root_position_enu_m: [f64; 3],
    /// `enu_from_body` of the pelvis.
    pub root_orientation: Quat,
    /// Local joint rotations (axis-angle, radians) in SMPL-24 order.
    pub pose_axis_angle: Vec<[f64; 3]>,
    /// 3D joints, SMPL-24 order, world ENU.
    pub joints_enu_m: Vec<[f64; 3]>,
    /// Shape coefficients of the body model.
    pub shape: Vec<f64>,
}

/// The simulation clock (hil only, ~100 Hz of wall time and while paused): nodes configured
/// for sim time (`[clock] source = "sim"`) take every timestamp, timeout and rate from it,
/// like ROS `use_sim_time`, so a slow machine runs the whole loop slower than real time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SimClock {
    /// Simulated time, UNIX ns (the epoch the hil stamps frames and truth with).
    pub sim_time: Timestamp,
    /// Simulated seconds per wall second over the last second (0 while paused).
    pub real_time_factor: f64,
    /// The world waits for the render workers (lockstep: no capture is dropped).
    pub paused: bool,
}

/// A MAV's true state (hil only), for evaluating self-pose and tracking.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleTruth {
    pub mav: MavId,
    pub stamp: Timestamp,
    pub position_enu_m: [f64; 3],
    pub velocity_enu_mps: [f64; 3],
    pub attitude: Quat,
}

/// `Vec<u8>` as a length-prefixed byte string (postcard does this efficiently either way; the
/// module keeps the intent explicit without another dependency).
mod serde_bytes_compat {
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(v)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Vec<u8>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a byte string")
            }
            fn visit_bytes<E: serde::de::Error>(self, v: &[u8]) -> Result<Vec<u8>, E> {
                Ok(v.to_vec())
            }
            fn visit_byte_buf<E: serde::de::Error>(self, v: Vec<u8>) -> Result<Vec<u8>, E> {
                Ok(v)
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<u8>, A::Error> {
                let mut out = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(1 << 16));
                while let Some(b) = seq.next_element()? {
                    out.push(b);
                }
                Ok(out)
            }
        }
        d.deserialize_bytes(V)
    }
}
