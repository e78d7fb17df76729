//! The configuration's shape. Units are in the key names; angles in the file are degrees
//! (`_deg`) because people write them, converted where used.

use std::path::PathBuf;

use aircap_protocol::camera::Intrinsics;
use aircap_transport::ZenohEndpoints;
use serde::Deserialize;

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CompanionConfig {
    /// This MAV's id in the fleet (not the MAVLink system id).
    pub mav_id: u16,
    /// Fleet name: the Zenoh key prefix (`aircap/<fleet>/…`).
    pub fleet: String,
    /// The fleet frame's origin; every MAV of the fleet must use the same one.
    pub origin: OriginConfig,
    pub autopilot: AutopilotConfig,
    pub camera: CameraConfig,
    pub zenoh: ZenohEndpoints,
    pub limits: LimitsConfig,
    pub failsafe: FailsafeConfig,
    pub mission: MissionConfig,
    pub recording: RecordingConfig,
    /// Person detection and tracking; absent = no perception (e.g. a pure flight test).
    #[serde(default)]
    pub perception: Option<crate::perception::PerceptionConfig>,
    /// The formation MPC (`mission.follow = "formation"`); missing fields = the reference's.
    #[serde(default)]
    pub formation: crate::formation::FormationMpcParams,
    /// Signed operator commands and acks (docs/security.md); absent = unsigned obeyed.
    #[serde(default)]
    pub command_auth: Option<crate::command_auth::CommandAuthConfig>,
    /// Wall clock (default) or the hil's simulation clock (`crate::clock`).
    #[serde(default)]
    pub clock: crate::clock::ClockConfig,
}

/// Geodetic origin of the fleet ENU frame. `alt_m` must be in the same vertical datum the
/// autopilot reports in GLOBAL_POSITION_INT.alt (AMSL for ArduPilot and PX4); the geoid's
/// slope over a flight area is centimetres, so heights above the origin stay consistent.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OriginConfig {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AutopilotConfig {
    /// `udpin:HOST:PORT`, `udpout:HOST:PORT`, `tcpout:HOST:PORT` (or `tcp:`), `serial:/dev/X:BAUD`.
    pub endpoint: String,
    /// The vehicle's MAVLink system id: the autopilot we bind to has it, and our own
    /// component sends with it (MAVLink: all components of a vehicle share one system id).
    /// Required: on a shared MAVLink network a default would let one MAV's companion
    /// command another MAV's autopilot.
    pub system_id: u8,
    /// The autopilot's component id (MAV_COMP_ID_AUTOPILOT1 = 1).
    #[serde(default = "default_autopilot_component_id")]
    pub autopilot_component_id: u8,
    /// Our component id (MAV_COMP_ID_ONBOARD_COMPUTER = 191).
    #[serde(default = "default_component_id")]
    pub component_id: u8,
    /// No autopilot HEARTBEAT for this long → link lost, reconnect.
    #[serde(default = "default_heartbeat_timeout_s")]
    pub heartbeat_timeout_s: f64,
    /// Per-attempt wait for COMMAND_ACK.
    #[serde(default = "default_command_timeout_s")]
    pub command_timeout_s: f64,
    /// Attempts per command when no ACK arrives.
    #[serde(default = "default_command_attempts")]
    pub command_attempts: u32,
    /// Keep retrying arming while the autopilot refuses (GPS not ready) for this long.
    #[serde(default = "default_arm_timeout_s")]
    pub arm_timeout_s: f64,
    #[serde(default = "default_arm_retry_interval_s")]
    pub arm_retry_interval_s: f64,
    /// Setpoint streaming rate (≥ 10 Hz).
    #[serde(default = "default_setpoint_rate_hz")]
    pub setpoint_rate_hz: f64,
    /// Requested rate of ATTITUDE / GLOBAL_POSITION_INT / LOCAL_POSITION_NED (≥ 50 Hz).
    #[serde(default = "default_position_rate_hz")]
    pub position_rate_hz: f64,
    /// Requested rate of GPS_RAW_INT, SYS_STATUS, BATTERY_STATUS.
    #[serde(default = "default_status_rate_hz")]
    pub status_rate_hz: f64,
    /// MAVLink 2 message signing on this link (docs/security.md); absent = unsigned.
    #[serde(default)]
    pub signing: Option<crate::mavlink_signing::MavlinkSigningConfig>,
}

fn default_autopilot_component_id() -> u8 {
    1 // MAV_COMP_ID_AUTOPILOT1
}
fn default_component_id() -> u8 {
    191 // MAV_COMP_ID_ONBOARD_COMPUTER
}
fn default_heartbeat_timeout_s() -> f64 {
    3.0
}
fn default_command_timeout_s() -> f64 {
    1.5
}
fn default_command_attempts() -> u32 {
    3
}
fn default_arm_timeout_s() -> f64 {
    60.0
}
fn default_arm_retry_interval_s() -> f64 {
    2.0
}
fn default_setpoint_rate_hz() -> f64 {
    20.0
}
fn default_position_rate_hz() -> f64 {
    100.0
}
fn default_status_rate_hz() -> f64 {
    5.0
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// Name used in calibration messages and recordings.
    pub name: String,
    pub source: CameraSourceConfig,
    pub intrinsics: Intrinsics,
    pub mount: MountConfig,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "snake_case")]
pub enum CameraSourceConfig {
    /// Frames from `aircap-hil` on this MAV's camera key.
    Hil,
    /// A directory of JPEG/PNG images played back in name order at `fps`.
    ImageDir {
        path: PathBuf,
        fps: f64,
        #[serde(default)]
        looped: bool,
    },
    /// A V4L2 capture device (USB UVC, CSI through a V4L2 driver). The size must be the
    /// calibrated one (`camera.intrinsics`).
    V4l2 {
        device: PathBuf,
        width_px: u32,
        height_px: u32,
        fps: f64,
        /// `mjpeg` (passed through to the recorder), `yuyv` (converted to RGB) or `auto`.
        #[serde(default)]
        format: crate::camera::v4l2::FormatPreference,
        /// mmap buffers shared with the driver.
        #[serde(default = "default_v4l2_buffers")]
        buffers: u32,
    },
    /// A GStreamer launch description ending in `appsink name=aircap` (RTSP, Jetson CSI,
    /// `v4l2src`, …); needs the `gstreamer` feature.
    Gstreamer { pipeline: String },
    /// A video file decoded by GStreamer; `realtime` plays at the file's rate, otherwise as
    /// fast as the consumer takes frames. Needs the `gstreamer` feature.
    VideoFile {
        path: PathBuf,
        #[serde(default = "default_realtime")]
        realtime: bool,
    },
    /// No camera (flight-only tests).
    None,
}

fn default_v4l2_buffers() -> u32 {
    4
}
fn default_realtime() -> bool {
    true
}

/// The camera's fixed mount on the body.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MountConfig {
    pub pitch_down_deg: f64,
    #[serde(default)]
    pub yaw_right_deg: f64,
    /// Optical centre relative to the autopilot's reference point, body FRD, metres.
    #[serde(default)]
    pub translation_frd_m: [f64; 3],
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "snake_case")]
pub enum GeofenceConfig {
    /// Axis-aligned box in the fleet frame (east/north about the origin).
    Box {
        east_min_m: f64,
        east_max_m: f64,
        north_min_m: f64,
        north_max_m: f64,
    },
    /// Vertical cylinder about the fleet origin.
    Cylinder { radius_m: f64 },
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitsConfig {
    pub geofence: GeofenceConfig,
    /// Height above the fleet origin.
    pub min_altitude_m: f64,
    pub max_altitude_m: f64,
    pub max_horizontal_speed_mps: f64,
    pub max_vertical_speed_mps: f64,
    pub max_acceleration_mps2: f64,
    pub min_separation_m: f64,
    /// A teammate last seen airborne from which no state has arrived for this long (on this
    /// companion's clock) counts as silent, until two states in a row arrive again: the
    /// safety layer holds (its last position is still avoided, with a margin growing with the
    /// age; a teammate is never dropped).
    #[serde(default = "default_teammate_stale_s")]
    pub teammate_stale_s: f64,
    /// A plan (desired setpoint) older than this is replaced by holding.
    #[serde(default = "default_plan_stale_s")]
    pub plan_stale_s: f64,
    /// The fastest a teammate's autopilot may fly on its own (RTL, Land, a failsafe, a
    /// pilot), any direction, m/s: ≥ the teammates' ArduPilot `WPNAV_SPEED` / `RTL_SPEED`
    /// (10 m/s default) or PX4 `MPC_XY_VEL_MAX` (12 m/s) combined with their climb rate
    /// (`PILOT_SPEED_UP` 2.5, `MPC_Z_VEL_MAX_UP` 3 m/s). The region a silent teammate may
    /// have reached grows at this speed (review s7 m6).
    #[serde(default = "default_teammate_max_speed_mps")]
    pub teammate_max_speed_mps: f64,
}

fn default_teammate_max_speed_mps() -> f64 {
    // hypot(12, 3) = 12.4 (PX4's defaults), rounded up.
    13.0
}

fn default_teammate_stale_s() -> f64 {
    // 10 states at 10 Hz: ordinary loss bursts do not hold the fleet (review s7 N2).
    1.0
}
fn default_plan_stale_s() -> f64 {
    1.0
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NetworkLostAction {
    Land,
    Rtl,
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FailsafeConfig {
    /// Autopilot silent this long (no HEARTBEAT, while flying) → Failsafe state, alert;
    /// hold once back (or hand over if the pilot changed the mode meanwhile).
    pub autopilot_link_lost_s: f64,
    /// Ground station and teammates all silent for T₁ → hold; `None` disables.
    pub network_hold_s: Option<f64>,
    /// … and for T₂ → `network_action`.
    pub network_land_s: Option<f64>,
    pub network_action: NetworkLostAction,
    /// No person estimate for T₃ while following → hold and turn to search.
    pub person_lost_s: f64,
    /// Battery at or below this fraction → land.
    pub battery_land_frac: f64,
    /// Battery at or below this voltage → land (0 disables).
    #[serde(default)]
    pub battery_land_v: f64,
    /// Yaw rate while searching.
    pub search_yaw_rate_deg_s: f64,
    /// Holding this long for a silent teammate (review s7 m1) → a Critical alert to the
    /// operator, repeated every 30 s, while the MAV keeps holding (no autonomous landing:
    /// review s9 Q2); the operator ends the hold with `ForgetTeammate`, which keeps the
    /// teammate's possible area as a keep-out until it is heard again.
    #[serde(default = "default_teammate_silent_escalate_s")]
    pub teammate_silent_escalate_s: f64,
}

fn default_teammate_silent_escalate_s() -> f64 {
    30.0
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionConfig {
    /// The viewpoint (fleet ENU) "Following" flies to: held fixed, or kept at its offset from
    /// the person (`follow`), until the formation planner exists.
    pub viewpoint_enu_m: [f64; 3],
    /// `fixed_viewpoint` (default), `offset` (keep the viewpoint's horizontal offset from
    /// the person estimate, at the viewpoint's altitude) or `formation` (the formation MPC,
    /// `[formation]`, spaced against teammates' shared plans).
    #[serde(default)]
    pub follow: FollowMode,
    /// Where the person is expected (fleet ENU); the camera faces it while searching starts.
    pub person_expected_enu_m: [f64; 3],
    /// Takeoff counts as done at this fraction of the commanded altitude.
    #[serde(default = "default_takeoff_done_frac")]
    pub takeoff_done_frac: f64,
    /// Control loop rate (mission + safety).
    #[serde(default = "default_control_rate_hz")]
    pub control_rate_hz: f64,
    /// A GoTo command completes once the vehicle is this close to its target.
    #[serde(default = "default_goto_reached_m")]
    pub goto_reached_m: f64,
    /// Planners steer only by person estimates whose latest measurement is at most this old;
    /// older (up to `failsafe.person_lost_s`) the MAV holds where it is, then searches.
    #[serde(default = "default_max_person_age_s")]
    pub max_person_age_s: f64,
    /// How long a PX4 NAV_TAKEOFF without a clear answer is watched for its climb: motor
    /// spool-up (COM_SPOOLUP_TIME, 1 s) plus the takeoff ramp (MPC_TKO_RAMP_T, 3 s) by
    /// default; a heavy vehicle with a longer ramp needs more.
    #[serde(default = "default_px4_takeoff_verify_s")]
    pub px4_takeoff_verify_s: f64,
}

fn default_px4_takeoff_verify_s() -> f64 {
    6.0
}

fn default_max_person_age_s() -> f64 {
    1.0
}

/// How "Following" picks this MAV's position.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FollowMode {
    #[default]
    FixedViewpoint,
    Offset,
    Formation,
}

fn default_goto_reached_m() -> f64 {
    1.0
}

fn default_takeoff_done_frac() -> f64 {
    0.95
}
fn default_control_rate_hz() -> f64 {
    20.0
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordingConfig {
    pub dir: PathBuf,
    /// Uncompressed bytes per MCAP chunk before it is closed.
    #[serde(default = "default_chunk_size_bytes")]
    pub chunk_size_bytes: u64,
    /// A chunk is also closed after this much wall time (crash loss bound, ≤ 1 s).
    #[serde(default = "default_flush_interval_s")]
    pub flush_interval_s: f64,
    #[serde(default = "default_jpeg_quality")]
    pub jpeg_quality: u8,
    /// Frames waiting for JPEG encoding; beyond this frames are dropped and counted.
    #[serde(default = "default_image_queue_len")]
    pub image_queue_len: usize,
    #[serde(default = "default_encoder_threads")]
    pub encoder_threads: usize,
}

fn default_chunk_size_bytes() -> u64 {
    4 << 20
}
fn default_flush_interval_s() -> f64 {
    0.5
}
fn default_jpeg_quality() -> u8 {
    90
}
fn default_image_queue_len() -> usize {
    16
}
fn default_encoder_threads() -> usize {
    1
}
