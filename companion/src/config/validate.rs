//! Value checks with errors that name the offending field.

use aircap_protocol::keys::FleetKeys;

use super::schema::*;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("reading config {path}: {reason}")]
    Read { path: String, reason: String },
    #[error("config is not valid TOML for this schema: {0}")]
    Parse(String),
    #[error("config field `{field}` is invalid: {reason}")]
    Invalid { field: String, reason: String },
}

fn bad(field: &str, reason: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        field: field.to_string(),
        reason: reason.into(),
    }
}

fn finite(field: &str, x: f64) -> Result<(), ConfigError> {
    if x.is_finite() {
        Ok(())
    } else {
        Err(bad(field, format!("{x} is not a finite number")))
    }
}

fn positive(field: &str, x: f64) -> Result<(), ConfigError> {
    finite(field, x)?;
    if x > 0.0 {
        Ok(())
    } else {
        Err(bad(field, format!("{x} must be > 0")))
    }
}

fn at_least(field: &str, x: f64, min: f64) -> Result<(), ConfigError> {
    finite(field, x)?;
    if x >= min {
        Ok(())
    } else {
        Err(bad(field, format!("{x} must be ≥ {min}")))
    }
}

/// A duration in seconds within `min_s..=max_s`: every duration in the config becomes a
/// `std::time::Duration` or a deadline somewhere, and `Duration::from_secs_f64` panics on
/// values it cannot hold (1e20) while sub-millisecond ones (1e-320) make busy loops.
pub(crate) fn duration_s(field: &str, x: f64, min_s: f64, max_s: f64) -> Result<(), ConfigError> {
    finite(field, x)?;
    if (min_s..=max_s).contains(&x) {
        Ok(())
    } else {
        Err(bad(
            field,
            format!("{x} s is outside the sane range {min_s}..={max_s} s"),
        ))
    }
}

/// A rate in Hz within `min..=max` (its period becomes a `Duration`).
fn rate_hz(field: &str, x: f64, min: f64, max: f64) -> Result<(), ConfigError> {
    finite(field, x)?;
    if (min..=max).contains(&x) {
        Ok(())
    } else {
        Err(bad(field, format!("{x} Hz is outside {min}..={max} Hz")))
    }
}

/// GStreamer sources exist only in builds with the `gstreamer` feature.
fn gstreamer_built_in() -> Result<(), ConfigError> {
    if cfg!(feature = "gstreamer") {
        Ok(())
    } else {
        Err(bad(
            "camera.source.kind",
            "gstreamer/video_file sources are not built into this binary (built without the `gstreamer` feature)",
        ))
    }
}

impl CompanionConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        FleetKeys::new(&self.fleet).map_err(|e| bad("fleet", e.to_string()))?;
        let o = &self.origin;
        finite("origin.lat_deg", o.lat_deg)?;
        if o.lat_deg.abs() > 90.0 {
            return Err(bad("origin.lat_deg", format!("{} is outside −90..90", o.lat_deg)));
        }
        finite("origin.lon_deg", o.lon_deg)?;
        if o.lon_deg.abs() > 180.0 {
            return Err(bad("origin.lon_deg", format!("{} is outside −180..180", o.lon_deg)));
        }
        finite("origin.alt_m", o.alt_m)?;
        self.validate_autopilot()?;
        self.validate_camera()?;
        self.zenoh.validate().map_err(|e| bad("zenoh", e.to_string()))?;
        self.validate_limits()?;
        self.validate_failsafe()?;
        self.validate_mission()?;
        // The MPC's limits must fit inside the safety layer's, or the vehicle cannot fly the plan.
        let safety = crate::safety::Limits::from_config(&self.limits);
        self.formation
            .validate()
            .and_then(|()| self.formation.check_within_safety(&safety))
            .map_err(|e| {
                use crate::formation::ParamError as P;
                let field = match &e {
                    P::NotPositive { field, .. } | P::EmptyRange { field, .. } | P::ExceedsSafety { field, .. } => {
                        *field
                    }
                    P::Horizon(_) => "horizon_steps",
                    P::KeepoutInsideSlot { .. } => "person_keepout_m",
                };
                bad(&format!("formation.{field}"), e.to_string())
            })?;
        self.validate_clock()?;
        let r = &self.recording;
        if r.dir.as_os_str().is_empty() {
            return Err(bad("recording.dir", "empty path"));
        }
        if r.chunk_size_bytes < 4096 {
            return Err(bad("recording.chunk_size_bytes", "must be ≥ 4096"));
        }
        duration_s("recording.flush_interval_s", r.flush_interval_s, 0.01, 1.0)?;
        if !(1..=100).contains(&r.jpeg_quality) {
            return Err(bad("recording.jpeg_quality", "must be 1..=100"));
        }
        if r.image_queue_len == 0 {
            return Err(bad("recording.image_queue_len", "must be ≥ 1"));
        }
        if !(1..=8).contains(&r.encoder_threads) {
            return Err(bad("recording.encoder_threads", "must be 1..=8"));
        }
        Ok(())
    }

    fn validate_clock(&self) -> Result<(), ConfigError> {
        duration_s("clock.stall_alert_s", self.clock.stall_alert_s, 0.1, 3600.0)?;
        // The hil is the hub the companions connect to; its clock comes from there.
        if self.clock.source == crate::clock::ClockSource::Sim && self.zenoh.connect.is_empty() {
            return Err(bad(
                "clock.source",
                "\"sim\" takes the hil's sim clock over Zenoh: set zenoh.connect to the hil's endpoint",
            ));
        }
        Ok(())
    }

    fn validate_autopilot(&self) -> Result<(), ConfigError> {
        let a = &self.autopilot;
        crate::autopilot::endpoint::parse_endpoint(&a.endpoint).map_err(|e| bad("autopilot.endpoint", e))?;
        if a.system_id == 0 {
            return Err(bad("autopilot.system_id", "0 is the broadcast id"));
        }
        if a.component_id == 0 {
            return Err(bad("autopilot.component_id", "0 is the broadcast id"));
        }
        if a.autopilot_component_id == 0 {
            return Err(bad("autopilot.autopilot_component_id", "0 is the broadcast id"));
        }
        if a.autopilot_component_id == a.component_id {
            return Err(bad(
                "autopilot.component_id",
                "must differ from autopilot_component_id (our component is not the autopilot)",
            ));
        }
        duration_s("autopilot.heartbeat_timeout_s", a.heartbeat_timeout_s, 0.2, 60.0)?;
        duration_s("autopilot.command_timeout_s", a.command_timeout_s, 0.05, 30.0)?;
        if a.command_attempts == 0 || a.command_attempts > 20 {
            return Err(bad("autopilot.command_attempts", "must be 1..=20"));
        }
        duration_s("autopilot.arm_timeout_s", a.arm_timeout_s, 0.1, 600.0)?;
        duration_s("autopilot.arm_retry_interval_s", a.arm_retry_interval_s, 0.05, 60.0)?;
        rate_hz("autopilot.setpoint_rate_hz", a.setpoint_rate_hz, 10.0, 100.0)?;
        rate_hz("autopilot.position_rate_hz", a.position_rate_hz, 50.0, 400.0)?;
        rate_hz("autopilot.status_rate_hz", a.status_rate_hz, 0.1, 50.0)?;
        Ok(())
    }

    fn validate_camera(&self) -> Result<(), ConfigError> {
        let c = &self.camera;
        if c.name.is_empty()
            || !c
                .name
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
        {
            return Err(bad("camera.name", "use 1+ characters from a-z A-Z 0-9 - _"));
        }
        match &c.source {
            CameraSourceConfig::ImageDir { path, fps, .. } => {
                // A real rate (1/1e-320 s is not a frame period).
                rate_hz("camera.source.fps", *fps, 0.1, 240.0)?;
                if path.as_os_str().is_empty() {
                    return Err(bad("camera.source.path", "empty path"));
                }
            }
            CameraSourceConfig::V4l2 {
                device,
                width_px,
                height_px,
                fps,
                buffers,
                ..
            } => {
                if device.as_os_str().is_empty() {
                    return Err(bad("camera.source.device", "empty path"));
                }
                if *width_px != c.intrinsics.width_px {
                    return Err(bad(
                        "camera.source.width_px",
                        format!(
                            "must equal camera.intrinsics.width_px ({}): the calibration is for the streamed size",
                            c.intrinsics.width_px
                        ),
                    ));
                }
                if *height_px != c.intrinsics.height_px {
                    return Err(bad(
                        "camera.source.height_px",
                        format!(
                            "must equal camera.intrinsics.height_px ({}): the calibration is for the streamed size",
                            c.intrinsics.height_px
                        ),
                    ));
                }
                crate::camera::v4l2::negotiate::frame_interval(*fps)
                    .map_err(|e| bad("camera.source.fps", e.to_string()))?;
                if !(2..=32).contains(buffers) {
                    return Err(bad("camera.source.buffers", "must be 2..=32"));
                }
            }
            CameraSourceConfig::Gstreamer { pipeline } => {
                gstreamer_built_in()?;
                if pipeline.trim().is_empty() {
                    return Err(bad("camera.source.pipeline", "empty pipeline"));
                }
                if !pipeline.contains("name=aircap") {
                    return Err(bad("camera.source.pipeline", "must end in `appsink name=aircap`"));
                }
            }
            CameraSourceConfig::VideoFile { path, .. } => {
                gstreamer_built_in()?;
                if path.as_os_str().is_empty() {
                    return Err(bad("camera.source.path", "empty path"));
                }
            }
            CameraSourceConfig::Hil | CameraSourceConfig::None => {}
        }
        let i = &c.intrinsics;
        if i.width_px == 0 || i.height_px == 0 {
            return Err(bad("camera.intrinsics.width_px/height_px", "must be > 0"));
        }
        positive("camera.intrinsics.fx_px", i.fx_px)?;
        positive("camera.intrinsics.fy_px", i.fy_px)?;
        finite("camera.intrinsics.cx_px", i.cx_px)?;
        finite("camera.intrinsics.cy_px", i.cy_px)?;
        for (k, d) in i.distortion.iter().enumerate() {
            finite(&format!("camera.intrinsics.distortion[{k}]"), *d)?;
        }
        let m = &c.mount;
        finite("camera.mount.pitch_down_deg", m.pitch_down_deg)?;
        if !(-90.0..=90.0).contains(&m.pitch_down_deg) {
            return Err(bad("camera.mount.pitch_down_deg", "must be within −90..90"));
        }
        finite("camera.mount.yaw_right_deg", m.yaw_right_deg)?;
        for (k, t) in m.translation_frd_m.iter().enumerate() {
            finite(&format!("camera.mount.translation_frd_m[{k}]"), *t)?;
        }
        Ok(())
    }

    fn validate_limits(&self) -> Result<(), ConfigError> {
        let l = &self.limits;
        match l.geofence {
            GeofenceConfig::Box {
                east_min_m,
                east_max_m,
                north_min_m,
                north_max_m,
            } => {
                for (f, v) in [
                    ("limits.geofence.east_min_m", east_min_m),
                    ("limits.geofence.east_max_m", east_max_m),
                    ("limits.geofence.north_min_m", north_min_m),
                    ("limits.geofence.north_max_m", north_max_m),
                ] {
                    finite(f, v)?;
                }
                if east_min_m >= east_max_m {
                    return Err(bad("limits.geofence.east_min_m", "must be < east_max_m"));
                }
                if north_min_m >= north_max_m {
                    return Err(bad("limits.geofence.north_min_m", "must be < north_max_m"));
                }
            }
            GeofenceConfig::Cylinder { radius_m } => positive("limits.geofence.radius_m", radius_m)?,
        }
        finite("limits.min_altitude_m", l.min_altitude_m)?;
        finite("limits.max_altitude_m", l.max_altitude_m)?;
        if l.min_altitude_m >= l.max_altitude_m {
            return Err(bad("limits.min_altitude_m", "must be < max_altitude_m"));
        }
        positive("limits.max_horizontal_speed_mps", l.max_horizontal_speed_mps)?;
        positive("limits.max_vertical_speed_mps", l.max_vertical_speed_mps)?;
        positive("limits.max_acceleration_mps2", l.max_acceleration_mps2)?;
        at_least("limits.min_separation_m", l.min_separation_m, 0.0)?;
        // Silent longer than this → hold: more than a few seconds of flying on a guess is no limit.
        // At least 3 state periods (10 Hz): less holds on every late state (review s7 N2).
        duration_s("limits.teammate_stale_s", l.teammate_stale_s, 0.3, 5.0)?;
        duration_s("limits.plan_stale_s", l.plan_stale_s, 0.05, 60.0)?;
        // A teammate flies at least as fast as our own limits allow, and no multirotor the
        // companion flies reaches 40 m/s.
        finite("limits.teammate_max_speed_mps", l.teammate_max_speed_mps)?;
        let own = l.max_horizontal_speed_mps.hypot(l.max_vertical_speed_mps);
        if !(own..=40.0).contains(&l.teammate_max_speed_mps) {
            return Err(bad(
                "limits.teammate_max_speed_mps",
                format!(
                    "{} m/s outside {own:.2}..40 m/s (at least this fleet's own speed limits)",
                    l.teammate_max_speed_mps
                ),
            ));
        }
        Ok(())
    }

    fn validate_failsafe(&self) -> Result<(), ConfigError> {
        let f = &self.failsafe;
        // HEARTBEATs come at 1 Hz: under 2.5 s one late or lost frame flaps the failsafe; and
        // below the link's own heartbeat timeout the link is still "up" when it trips.
        duration_s("failsafe.autopilot_link_lost_s", f.autopilot_link_lost_s, 2.5, 60.0)?;
        if f.autopilot_link_lost_s < self.autopilot.heartbeat_timeout_s {
            return Err(bad(
                "failsafe.autopilot_link_lost_s",
                format!(
                    "{} s is shorter than autopilot.heartbeat_timeout_s ({} s)",
                    f.autopilot_link_lost_s, self.autopilot.heartbeat_timeout_s
                ),
            ));
        }
        if let Some(t1) = f.network_hold_s {
            duration_s("failsafe.network_hold_s", t1, 0.5, 3600.0)?;
        }
        if let Some(t2) = f.network_land_s {
            duration_s("failsafe.network_land_s", t2, 0.5, 3600.0)?;
            if let Some(t1) = f.network_hold_s
                && t2 <= t1
            {
                return Err(bad("failsafe.network_land_s", "must be > network_hold_s"));
            }
        }
        duration_s("failsafe.person_lost_s", f.person_lost_s, 0.1, 600.0)?;
        finite("failsafe.battery_land_frac", f.battery_land_frac)?;
        if !(0.0..1.0).contains(&f.battery_land_frac) {
            return Err(bad("failsafe.battery_land_frac", "must be within 0..1"));
        }
        at_least("failsafe.battery_land_v", f.battery_land_v, 0.0)?;
        positive("failsafe.search_yaw_rate_deg_s", f.search_yaw_rate_deg_s)?;
        // Long enough for the operator to act (ForgetTeammate, Land), short enough to land
        // before the batteries force every autopilot into its own RTL at one shared altitude.
        duration_s(
            "failsafe.teammate_silent_escalate_s",
            f.teammate_silent_escalate_s,
            5.0,
            600.0,
        )?;
        Ok(())
    }

    fn validate_mission(&self) -> Result<(), ConfigError> {
        let m = &self.mission;
        for (k, v) in m.viewpoint_enu_m.iter().enumerate() {
            finite(&format!("mission.viewpoint_enu_m[{k}]"), *v)?;
        }
        for (k, v) in m.person_expected_enu_m.iter().enumerate() {
            finite(&format!("mission.person_expected_enu_m[{k}]"), *v)?;
        }
        let fence = crate::safety::Limits::from_config(&self.limits);
        if !fence.contains(&m.viewpoint_enu_m) {
            return Err(bad(
                "mission.viewpoint_enu_m",
                "outside the geofence or altitude limits",
            ));
        }
        finite("mission.takeoff_done_frac", m.takeoff_done_frac)?;
        if !(0.5..=1.0).contains(&m.takeoff_done_frac) {
            return Err(bad("mission.takeoff_done_frac", "must be within 0.5..=1"));
        }
        rate_hz("mission.control_rate_hz", m.control_rate_hz, 10.0, 200.0)?;
        duration_s("mission.max_person_age_s", m.max_person_age_s, 0.05, 60.0)?;
        if m.max_person_age_s > self.failsafe.person_lost_s {
            return Err(bad(
                "mission.max_person_age_s",
                "must be ≤ failsafe.person_lost_s (older estimates are only held on, never steered by)",
            ));
        }
        positive("mission.goto_reached_m", m.goto_reached_m)?;
        duration_s("mission.px4_takeoff_verify_s", m.px4_takeoff_verify_s, 1.0, 60.0)?;
        Ok(())
    }
}
