//! Value checks applied to every decoded message: a message that parses but carries NaN, an
//! unnormalised quaternion or an inconsistent image is rejected with the field named.

use crate::camera::Intrinsics;
use crate::frames::{CameraMount, Quat, WirePose};
use crate::messages::*;

/// Why a message's content is invalid.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid value in `{field}`: {reason}")]
pub struct InvalidValue {
    pub field: String,
    pub reason: String,
}

fn bad(field: &str, reason: impl Into<String>) -> InvalidValue {
    InvalidValue {
        field: field.to_string(),
        reason: reason.into(),
    }
}

pub type Checked = Result<(), InvalidValue>;

/// Content checks beyond what the type system expresses.
pub trait Validate {
    fn validate(&self) -> Checked;
}

pub fn finite(field: &str, x: f64) -> Checked {
    if x.is_finite() {
        Ok(())
    } else {
        Err(bad(field, format!("{x} is not finite")))
    }
}

pub fn non_negative(field: &str, x: f64) -> Checked {
    finite(field, x)?;
    if x >= 0.0 {
        Ok(())
    } else {
        Err(bad(field, format!("{x} is negative")))
    }
}

pub fn positive(field: &str, x: f64) -> Checked {
    finite(field, x)?;
    if x > 0.0 {
        Ok(())
    } else {
        Err(bad(field, format!("{x} is not positive")))
    }
}

pub fn finite_all(field: &str, xs: &[f64]) -> Checked {
    for (i, x) in xs.iter().enumerate() {
        if !x.is_finite() {
            return Err(bad(&format!("{field}[{i}]"), format!("{x} is not finite")));
        }
    }
    Ok(())
}

pub fn quat(field: &str, q: &Quat) -> Checked {
    finite_all(field, &[q.w, q.x, q.y, q.z])?;
    let n = q.norm();
    if (n - 1.0).abs() > 1e-3 {
        return Err(bad(field, format!("quaternion norm {n} is not 1")));
    }
    Ok(())
}

/// Symmetric (to a relative 1e-6) with a non-negative diagonal.
pub fn covariance<const N: usize>(field: &str, c: &[[f64; N]; N]) -> Checked {
    for (i, row) in c.iter().enumerate() {
        finite_all(&format!("{field}[{i}]"), row)?;
        if row[i] < 0.0 {
            return Err(bad(field, format!("negative variance {} at {i}", row[i])));
        }
        for (j, other) in c.iter().enumerate().take(i) {
            let (a, b) = (row[j], other[i]);
            if (a - b).abs() > 1e-6 * (1.0 + a.abs().max(b.abs())) {
                return Err(bad(field, format!("not symmetric at ({i},{j}): {a} vs {b}")));
            }
        }
    }
    Ok(())
}

pub fn rect(field: &str, r: &PixelRect) -> Checked {
    finite_all(field, &[r.x_min_px, r.y_min_px, r.x_max_px, r.y_max_px])?;
    if r.x_max_px < r.x_min_px || r.y_max_px < r.y_min_px {
        return Err(bad(field, "max corner is above or left of min corner"));
    }
    Ok(())
}

pub fn unit_interval(field: &str, x: f64) -> Checked {
    finite(field, x)?;
    if (0.0..=1.0).contains(&x) {
        Ok(())
    } else {
        Err(bad(field, format!("{x} is outside 0..1")))
    }
}

pub fn name(field: &str, s: &str) -> Checked {
    if s.len() > caps::NAME_BYTES {
        return Err(bad(field, format!("longer than {} bytes", caps::NAME_BYTES)));
    }
    Ok(())
}

/// Upper bounds on every variable-length field, so that no member can make the others
/// allocate or iterate without bound. Chosen with a wide margin over real use (noted per cap);
/// the codec also refuses oversized payloads before decoding ([`crate::codec::max_payload_bytes`]).
pub mod caps {
    /// Strings that name things (session, detector, node, camera, alert code, ack reason).
    pub const NAME_BYTES: usize = 256;
    /// Free alert text.
    pub const ALERT_TEXT_BYTES: usize = 1024;
    /// Boxes per detection message (a detector keeps a handful after NMS).
    pub const DETECTIONS: usize = 64;
    /// Points of a planned trajectory (the MPC horizon is tens of points).
    pub const PLAN_POINTS: usize = 256;
    /// Alerts in one heartbeat (alerts live 10 s).
    pub const ALERTS: usize = 32;
    /// Joints in truth messages (SMPL has 24).
    pub const JOINTS: usize = 64;
    /// Body-model shape coefficients (SMPL: 10, up to 300 in the full PCA basis).
    pub const SHAPE_COEFFS: usize = 300;
    /// Image side, pixels.
    pub const IMAGE_SIDE_PX: u32 = 8192;
}

/// `len <= cap`, else an error naming the field, the length and the cap.
pub fn at_most(field: &str, len: usize, cap: usize) -> Checked {
    if len > cap {
        return Err(bad(field, format!("{len} entries, more than the cap of {cap}")));
    }
    Ok(())
}

fn image_side(field: &str, w: u32, h: u32) -> Checked {
    if w > caps::IMAGE_SIDE_PX || h > caps::IMAGE_SIDE_PX {
        return Err(bad(
            field,
            format!("{w}×{h} exceeds {} px per side", caps::IMAGE_SIDE_PX),
        ));
    }
    Ok(())
}

impl Validate for WirePose {
    fn validate(&self) -> Checked {
        finite_all("position_enu_m", &self.position_enu_m)?;
        quat("orientation", &self.orientation)
    }
}

impl Validate for Intrinsics {
    fn validate(&self) -> Checked {
        if self.width_px == 0 || self.height_px == 0 {
            return Err(bad("intrinsics.size", "zero width or height"));
        }
        positive("intrinsics.fx_px", self.fx_px)?;
        positive("intrinsics.fy_px", self.fy_px)?;
        finite("intrinsics.cx_px", self.cx_px)?;
        finite("intrinsics.cy_px", self.cy_px)?;
        finite_all("intrinsics.distortion", &self.distortion)
    }
}

impl Validate for CameraMount {
    fn validate(&self) -> Checked {
        finite_all("mount.translation_frd_m", &self.translation_frd_m)?;
        quat("mount.frd_from_optical", &self.frd_from_optical)
    }
}

impl Validate for VehicleState {
    fn validate(&self) -> Checked {
        finite_all("position_enu_m", &self.position_enu_m)?;
        finite("geodetic.lat_deg", self.geodetic.lat_deg)?;
        finite("geodetic.lon_deg", self.geodetic.lon_deg)?;
        finite("geodetic.alt_m", self.geodetic.alt_m)?;
        if self.geodetic.lat_deg.abs() > 90.0 || self.geodetic.lon_deg.abs() > 180.0 {
            return Err(bad("geodetic", "latitude or longitude out of range"));
        }
        finite_all("velocity_enu_mps", &self.velocity_enu_mps)?;
        quat("attitude", &self.attitude)?;
        covariance("position_cov_m2", &self.position_cov_m2)?;
        covariance("velocity_cov_m2ps2", &self.velocity_cov_m2ps2)?;
        finite("battery.voltage_v", self.battery.voltage_v)?;
        if let Some(r) = self.battery.remaining_frac {
            unit_interval("battery.remaining_frac", r)?;
        }
        if let Some(a) = self.gps.h_acc_m {
            non_negative("gps.h_acc_m", a)?;
        }
        if let Some(a) = self.gps.v_acc_m {
            non_negative("gps.v_acc_m", a)?;
        }
        non_negative("link.autopilot_silence_s", self.link.autopilot_silence_s)
    }
}

impl Validate for PersonDetections {
    fn validate(&self) -> Checked {
        if self.image_width_px == 0 || self.image_height_px == 0 {
            return Err(bad("image size", "zero width or height"));
        }
        image_side("image size", self.image_width_px, self.image_height_px)?;
        at_most("detections", self.detections.len(), caps::DETECTIONS)?;
        rect("roi", &self.roi)?;
        for (i, d) in self.detections.iter().enumerate() {
            rect(&format!("detections[{i}].rect"), &d.rect)?;
            unit_interval(&format!("detections[{i}].score"), d.score)?;
            for (k, v) in d.corner_var_px2.iter().enumerate() {
                non_negative(&format!("detections[{i}].corner_var_px2[{k}]"), *v)?;
            }
        }
        self.camera_pose.validate()?;
        name("detector", &self.detector)
    }
}

impl Validate for PersonEstimate {
    fn validate(&self) -> Checked {
        finite_all("position_enu_m", &self.position_enu_m)?;
        finite_all("velocity_enu_mps", &self.velocity_enu_mps)?;
        finite_all("self_offset_enu_m", &self.self_offset_enu_m)?;
        covariance("covariance", &self.covariance)
    }
}

impl Validate for PlannedTrajectory {
    fn validate(&self) -> Checked {
        positive("dt_s", self.dt_s)?;
        at_most("points", self.points.len(), caps::PLAN_POINTS)?;
        for (i, p) in self.points.iter().enumerate() {
            finite_all(&format!("points[{i}].position_enu_m"), &p.position_enu_m)?;
            finite_all(&format!("points[{i}].velocity_enu_mps"), &p.velocity_enu_mps)?;
        }
        Ok(())
    }
}

impl Validate for FormationSettings {
    fn validate(&self) -> Checked {
        positive("radius_m", self.radius_m)?;
        positive("altitude_above_person_m", self.altitude_above_person_m)?;
        positive("min_separation_m", self.min_separation_m)?;
        non_negative("person_keepout_m", self.person_keepout_m)?;
        positive("max_horizontal_speed_mps", self.max_horizontal_speed_mps)?;
        positive("max_vertical_speed_mps", self.max_vertical_speed_mps)
    }
}

impl Validate for OperatorCommand {
    fn validate(&self) -> Checked {
        match &self.kind {
            CommandKind::RecordStart { session } => {
                name("session", session)?;
                if session.is_empty() || !session.chars().all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c)) {
                    return Err(bad("session", "must be non-empty and use only A-Z a-z 0-9 - _ ."));
                }
                Ok(())
            }
            CommandKind::Takeoff { altitude_m } => positive("altitude_m", *altitude_m),
            CommandKind::SetFormation(f) => f.validate(),
            CommandKind::GoTo {
                position_enu_m,
                yaw_deg,
            } => {
                finite_all("position_enu_m", position_enu_m)?;
                yaw_deg.map_or(Ok(()), |y| finite("yaw_deg", y))
            }
            _ => Ok(()),
        }
    }
}

impl Validate for CommandAck {
    fn validate(&self) -> Checked {
        match &self.result {
            AckResult::Rejected { reason } | AckResult::Failed { reason } => name("reason", reason),
            _ => Ok(()),
        }
    }
}

impl Validate for CameraCalibration {
    fn validate(&self) -> Checked {
        name("camera", &self.camera)?;
        self.intrinsics.validate()?;
        self.mount.validate()
    }
}

impl Validate for Heartbeat {
    fn validate(&self) -> Checked {
        name("node", &self.node)?;
        non_negative("uptime_s", self.uptime_s)?;
        at_most("alerts", self.alerts.len(), caps::ALERTS)?;
        for (i, a) in self.alerts.iter().enumerate() {
            name(&format!("alerts[{i}].code"), &a.code)?;
            if a.text.len() > caps::ALERT_TEXT_BYTES {
                return Err(bad(
                    &format!("alerts[{i}].text"),
                    format!("longer than {} bytes", caps::ALERT_TEXT_BYTES),
                ));
            }
        }
        if let Some(h) = &self.health {
            positive("health.window_s", h.window_s)?;
            if let Some(hz) = h.detector_hz {
                non_negative("health.detector_hz", hz)?;
            }
            if let Some(age) = h.data_age_s {
                finite("health.data_age_s", age)?;
            }
        }
        Ok(())
    }
}

impl Validate for CameraFrame {
    fn validate(&self) -> Checked {
        if self.width_px == 0 || self.height_px == 0 {
            return Err(bad("size", "zero width or height"));
        }
        image_side("size", self.width_px, self.height_px)?;
        if self.encoding == ImageEncoding::Rgb8 {
            let want = self.width_px as u64 * self.height_px as u64 * 3;
            if self.data.len() as u64 != want {
                return Err(bad(
                    "data",
                    format!(
                        "{} bytes for a {}×{} RGB8 image (want {want})",
                        self.data.len(),
                        self.width_px,
                        self.height_px
                    ),
                ));
            }
        }
        if let Some(t) = &self.truth {
            if let Some(b) = &t.person_box {
                rect("truth.person_box", b)?;
            }
            at_most("truth.joints_px", t.joints_px.len(), caps::JOINTS)?;
            for (i, j) in t.joints_px.iter().enumerate() {
                if let Some(j) = j {
                    finite_all(&format!("truth.joints_px[{i}]"), j)?;
                }
            }
            t.camera_pose.validate()?;
        }
        Ok(())
    }
}

impl Validate for Thumbnail {
    fn validate(&self) -> Checked {
        if self.width_px == 0 || self.height_px == 0 || self.source_width_px == 0 || self.source_height_px == 0 {
            return Err(bad("size", "zero width or height"));
        }
        if self.jpeg.is_empty() {
            return Err(bad("jpeg", "empty image"));
        }
        if let Some(r) = &self.roi {
            rect("roi", r)?;
        }
        for (i, d) in self.detections.iter().enumerate() {
            rect(&format!("detections[{i}].rect"), &d.rect)?;
            unit_interval(&format!("detections[{i}].score"), d.score)?;
        }
        Ok(())
    }
}

impl Validate for PersonTruth {
    fn validate(&self) -> Checked {
        finite_all("root_position_enu_m", &self.root_position_enu_m)?;
        quat("root_orientation", &self.root_orientation)?;
        at_most("pose_axis_angle", self.pose_axis_angle.len(), caps::JOINTS)?;
        at_most("joints_enu_m", self.joints_enu_m.len(), caps::JOINTS)?;
        at_most("shape", self.shape.len(), caps::SHAPE_COEFFS)?;
        for (i, p) in self.pose_axis_angle.iter().enumerate() {
            finite_all(&format!("pose_axis_angle[{i}]"), p)?;
        }
        for (i, p) in self.joints_enu_m.iter().enumerate() {
            finite_all(&format!("joints_enu_m[{i}]"), p)?;
        }
        finite_all("shape", &self.shape)
    }
}

impl Validate for SimClock {
    fn validate(&self) -> Checked {
        non_negative("real_time_factor", self.real_time_factor)
    }
}

impl Validate for VehicleTruth {
    fn validate(&self) -> Checked {
        finite_all("position_enu_m", &self.position_enu_m)?;
        finite_all("velocity_enu_mps", &self.velocity_enu_mps)?;
        quat("attitude", &self.attitude)
    }
}
