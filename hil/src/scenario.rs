//! Scenario files (TOML in `hil/scenarios/`): fleet, MAVs, person script, cameras, sensors,
//! wind and faults. Parsing is strict (unknown keys are errors) and every value is checked, so a
//! typo fails loudly with the name of the offending field instead of silently using a default.

use std::path::Path;

use aircap_protocol::geodesy::Geodetic;
use serde::Deserialize;

#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("cannot read scenario file {path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("scenario {path} is not valid TOML for a scenario: {message}")]
    Parse { path: String, message: String },
    #[error("scenario field `{field}` is invalid: {reason}")]
    Invalid { field: String, reason: String },
}

fn invalid(field: impl Into<String>, reason: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        field: field.into(),
        reason: reason.into(),
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    /// Master seed; every random stream is derived from it.
    pub seed: u64,
    /// Zenoh fleet name.
    #[serde(default = "default_fleet")]
    pub fleet: String,
    /// Simulated UNIX time at the start (ns); the clock is virtual.
    #[serde(default = "default_start_unix_ns")]
    pub start_unix_ns: i64,
    pub origin: OriginConfig,
    #[serde(rename = "mav")]
    pub mavs: Vec<MavConfig>,
    #[serde(default)]
    pub camera: CameraConfig,
    #[serde(default)]
    pub person: PersonConfig,
    #[serde(default)]
    pub terrain: TerrainConfig,
    #[serde(default)]
    pub wind: WindConfig,
    #[serde(default)]
    pub gps: GpsConfig,
    #[serde(default)]
    pub vehicle: VehicleConfig,
    #[serde(default, rename = "fault")]
    pub faults: Vec<FaultConfig>,
}

fn default_fleet() -> String {
    "aircap".into()
}
fn default_start_unix_ns() -> i64 {
    // 2026-06-01T10:00:00Z: a plausible field day.
    1_780_308_000_000_000_000
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OriginConfig {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
}

impl OriginConfig {
    pub fn geodetic(&self) -> Geodetic {
        Geodetic::new(self.lat_deg, self.lon_deg, self.alt_m)
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MavConfig {
    /// Fleet MAV id (also the MAVLink system id).
    pub id: u16,
    /// Start (home) position on the ground, world ENU; z is ignored (placed on the terrain).
    pub start_enu_m: [f64; 2],
    /// Initial heading, degrees clockwise from north.
    #[serde(default)]
    pub yaw_deg: f64,
    /// MAVLink endpoint the hil serves for this MAV; default `udpin:127.0.0.1:<14550 + 10·index>`.
    #[serde(default)]
    pub mavlink: Option<String>,
    /// The autopilot firmware this MAV behaves like: `"ardupilot"` (default) or `"px4"`
    /// (PX4's modes, OFFBOARD rules, takeoff/land/RTL semantics, ACKs and default streams).
    #[serde(default)]
    pub autopilot: crate::world::vehicle::autopilot::Personality,
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    pub width_px: u32,
    pub height_px: u32,
    pub hfov_deg: f64,
    pub rate_hz: f64,
    /// Capture-time jitter (1σ), milliseconds.
    pub jitter_ms: f64,
    pub pitch_down_deg: f64,
    /// Optical centre in the body frame (FRD), metres.
    pub offset_frd_m: [f64; 3],
}

impl Default for CameraConfig {
    fn default() -> Self {
        CameraConfig {
            width_px: 640,
            height_px: 480,
            hfov_deg: 70.0,
            rate_hz: 35.0,
            jitter_ms: 2.0,
            pitch_down_deg: 45.0,
            offset_frd_m: [0.15, 0.0, 0.08],
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PersonConfig {
    /// Where the walk starts, world ENU (x, y); the feet stand on the terrain.
    pub start_enu_m: [f64; 2],
    /// Zig-zag walk: number of legs, leg length, walking speed range.
    pub zigzag_legs: u32,
    pub zigzag_leg_m: f64,
    pub zigzag_heading_deg: f64,
    pub walk_speed_min_mps: f64,
    pub walk_speed_max_mps: f64,
    /// In-place actions after the walk, each `action_s` long.
    pub actions: Vec<String>,
    pub action_s: f64,
    /// Directory of prepared motion clips (`<action>.npz`); used when the files exist.
    pub motion_dir: Option<String>,
}

impl Default for PersonConfig {
    fn default() -> Self {
        PersonConfig {
            start_enu_m: [0.0, 0.0],
            zigzag_legs: 4,
            zigzag_leg_m: 8.0,
            zigzag_heading_deg: 0.0,
            walk_speed_min_mps: 0.5,
            walk_speed_max_mps: 1.5,
            actions: [
                "jumping_jacks",
                "bending",
                "arm_swing",
                "punching",
                "kicking",
                "dancing",
            ]
            .map(String::from)
            .to_vec(),
            action_s: 6.0,
            motion_dir: Some("models/cache/motion".into()),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TerrainConfig {
    /// Mean slope (rise over run) towards +x east and +y north.
    pub slope_east: f64,
    pub slope_north: f64,
    /// Amplitude of the rolling hills, metres, and their wavelength.
    pub hill_amplitude_m: f64,
    pub hill_wavelength_m: f64,
}

impl Default for TerrainConfig {
    fn default() -> Self {
        TerrainConfig {
            slope_east: 0.03,
            slope_north: -0.02,
            hill_amplitude_m: 0.6,
            hill_wavelength_m: 40.0,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WindConfig {
    pub mean_enu_mps: [f64; 3],
    /// Turbulence (1σ per axis) and its correlation time.
    pub gust_sigma_mps: f64,
    pub gust_tau_s: f64,
}

impl Default for WindConfig {
    fn default() -> Self {
        WindConfig {
            mean_enu_mps: [2.0, 1.0, 0.0],
            gust_sigma_mps: 0.8,
            gust_tau_s: 3.0,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GpsConfig {
    pub rate_hz: f64,
    /// Time after boot until the first 3D fix (arming is refused before).
    pub fix_after_s: f64,
    /// Random-walk bias: stationary 1σ and correlation time (Gauss–Markov), per axis.
    pub bias_h_sigma_m: f64,
    pub bias_v_sigma_m: f64,
    pub bias_tau_s: f64,
    /// White noise (1σ) per fix.
    pub noise_h_m: f64,
    pub noise_v_m: f64,
    pub satellites: u8,
}

impl Default for GpsConfig {
    fn default() -> Self {
        GpsConfig {
            rate_hz: 5.0,
            fix_after_s: 3.0,
            bias_h_sigma_m: 0.5,
            bias_v_sigma_m: 1.0,
            bias_tau_s: 120.0,
            noise_h_m: 0.3,
            noise_v_m: 0.5,
            satellites: 14,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleConfig {
    pub max_tilt_deg: f64,
    /// Maximum thrust over weight.
    pub max_thrust_to_weight: f64,
    /// Linear aerodynamic drag coefficient (per second).
    pub drag_per_s: f64,
    pub max_speed_h_mps: f64,
    pub max_speed_up_mps: f64,
    pub max_speed_down_mps: f64,
    pub battery_capacity_mah: f64,
    /// Physics step.
    pub step_ms: f64,
}

impl Default for VehicleConfig {
    fn default() -> Self {
        VehicleConfig {
            max_tilt_deg: 30.0,
            max_thrust_to_weight: 2.0,
            drag_per_s: 0.3,
            max_speed_h_mps: 5.0,
            max_speed_up_mps: 2.5,
            max_speed_down_mps: 1.5,
            battery_capacity_mah: 5000.0,
            step_ms: 2.5,
        }
    }
}

/// One scheduled fault.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultConfig {
    pub kind: FaultKind,
    /// Affected MAV id; wind gusts affect everyone and ignore it.
    #[serde(default)]
    pub mav: Option<u16>,
    pub start_s: f64,
    #[serde(default)]
    pub duration_s: f64,
    /// GPS glitch: position jump (ENU, metres). Wind gust: added wind (ENU, m/s).
    #[serde(default)]
    pub vector: [f64; 3],
    /// Packet loss probability 0..1.
    #[serde(default)]
    pub probability: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    GpsGlitch,
    GpsLoss,
    LinkDrop,
    PacketLoss,
    WindGust,
    VehicleFailure,
}

fn finite(field: &str, v: f64) -> Result<(), ScenarioError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(invalid(field, format!("must be a finite number, got {v}")))
    }
}

fn in_range(field: &str, v: f64, lo: f64, hi: f64) -> Result<(), ScenarioError> {
    finite(field, v)?;
    if v < lo || v > hi {
        Err(invalid(field, format!("must be within [{lo}, {hi}], got {v}")))
    } else {
        Ok(())
    }
}

impl Scenario {
    pub fn from_toml_str(text: &str, path_for_errors: &str) -> Result<Self, ScenarioError> {
        let s: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            path: path_for_errors.to_string(),
            message: e.to_string(),
        })?;
        s.validate()?;
        Ok(s)
    }

    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read {
            path: p.clone(),
            source,
        })?;
        Self::from_toml_str(&text, &p)
    }

    /// The default scenario shipped in `hil/scenarios/default.toml`.
    pub fn default_scenario() -> Self {
        Self::from_toml_str(include_str!("../scenarios/default.toml"), "hil/scenarios/default.toml")
            .expect("the shipped default scenario is valid (checked by a test)")
    }

    pub fn validate(&self) -> Result<(), ScenarioError> {
        if self.name.trim().is_empty() {
            return Err(invalid("name", "must not be empty"));
        }
        aircap_protocol::keys::FleetKeys::new(&self.fleet).map_err(|e| invalid("fleet", e.to_string()))?;
        in_range("origin.lat_deg", self.origin.lat_deg, -89.0, 89.0)?;
        in_range("origin.lon_deg", self.origin.lon_deg, -180.0, 180.0)?;
        in_range("origin.alt_m", self.origin.alt_m, -500.0, 9000.0)?;
        if self.mavs.is_empty() {
            return Err(invalid("mav", "at least one [[mav]] is required"));
        }
        if self.mavs.len() > 16 {
            return Err(invalid("mav", format!("at most 16 MAVs, got {}", self.mavs.len())));
        }
        for (i, m) in self.mavs.iter().enumerate() {
            let f = |n: &str| format!("mav[{i}].{n}");
            if m.id == 0 || m.id > 255 {
                return Err(invalid(
                    f("id"),
                    format!("must be 1..=255 (it is the MAVLink system id), got {}", m.id),
                ));
            }
            if self.mavs[..i].iter().any(|o| o.id == m.id) {
                return Err(invalid(f("id"), format!("duplicate MAV id {}", m.id)));
            }
            for v in m.start_enu_m {
                in_range(&f("start_enu_m"), v, -10_000.0, 10_000.0)?;
            }
            finite(&f("yaw_deg"), m.yaw_deg)?;
            if let Some(ep) = &m.mavlink {
                crate::endpoints::parse_udp_endpoint(ep).map_err(|e| invalid(f("mavlink"), e.to_string()))?;
            }
        }
        let c = &self.camera;
        if c.width_px < 16 || c.width_px > 1920 || c.height_px < 16 || c.height_px > 1080 {
            return Err(invalid(
                "camera.width_px/height_px",
                format!("must be within 16×16 ..= 1920×1080, got {}×{}", c.width_px, c.height_px),
            ));
        }
        in_range("camera.hfov_deg", c.hfov_deg, 10.0, 150.0)?;
        in_range("camera.rate_hz", c.rate_hz, 1.0, 120.0)?;
        in_range("camera.jitter_ms", c.jitter_ms, 0.0, 20.0)?;
        in_range("camera.pitch_down_deg", c.pitch_down_deg, 0.0, 90.0)?;
        for v in c.offset_frd_m {
            in_range("camera.offset_frd_m", v, -2.0, 2.0)?;
        }
        let p = &self.person;
        for v in p.start_enu_m {
            in_range("person.start_enu_m", v, -10_000.0, 10_000.0)?;
        }
        if p.zigzag_legs > 1000 {
            return Err(invalid("person.zigzag_legs", "at most 1000"));
        }
        in_range("person.zigzag_leg_m", p.zigzag_leg_m, 0.5, 1000.0)?;
        finite("person.zigzag_heading_deg", p.zigzag_heading_deg)?;
        in_range("person.walk_speed_min_mps", p.walk_speed_min_mps, 0.1, 3.0)?;
        in_range(
            "person.walk_speed_max_mps",
            p.walk_speed_max_mps,
            p.walk_speed_min_mps,
            3.0,
        )?;
        in_range("person.action_s", p.action_s, 0.5, 600.0)?;
        for (i, a) in p.actions.iter().enumerate() {
            if crate::world::person::motion::Action::parse(a).is_none() {
                return Err(invalid(
                    format!("person.actions[{i}]"),
                    format!(
                        "unknown action {a:?}; known: {}",
                        crate::world::person::motion::Action::NAMES.join(", ")
                    ),
                ));
            }
        }
        let t = &self.terrain;
        in_range("terrain.slope_east", t.slope_east, -0.5, 0.5)?;
        in_range("terrain.slope_north", t.slope_north, -0.5, 0.5)?;
        in_range("terrain.hill_amplitude_m", t.hill_amplitude_m, 0.0, 20.0)?;
        in_range("terrain.hill_wavelength_m", t.hill_wavelength_m, 1.0, 10_000.0)?;
        let w = &self.wind;
        for v in w.mean_enu_mps {
            in_range("wind.mean_enu_mps", v, -20.0, 20.0)?;
        }
        in_range("wind.gust_sigma_mps", w.gust_sigma_mps, 0.0, 10.0)?;
        in_range("wind.gust_tau_s", w.gust_tau_s, 0.1, 600.0)?;
        let g = &self.gps;
        in_range("gps.rate_hz", g.rate_hz, 1.0, 20.0)?;
        in_range("gps.fix_after_s", g.fix_after_s, 0.0, 600.0)?;
        in_range("gps.bias_h_sigma_m", g.bias_h_sigma_m, 0.0, 50.0)?;
        in_range("gps.bias_v_sigma_m", g.bias_v_sigma_m, 0.0, 50.0)?;
        in_range("gps.bias_tau_s", g.bias_tau_s, 1.0, 1e6)?;
        in_range("gps.noise_h_m", g.noise_h_m, 0.0, 20.0)?;
        in_range("gps.noise_v_m", g.noise_v_m, 0.0, 20.0)?;
        let v = &self.vehicle;
        in_range("vehicle.max_tilt_deg", v.max_tilt_deg, 5.0, 60.0)?;
        in_range("vehicle.max_thrust_to_weight", v.max_thrust_to_weight, 1.2, 5.0)?;
        in_range("vehicle.drag_per_s", v.drag_per_s, 0.0, 5.0)?;
        in_range("vehicle.max_speed_h_mps", v.max_speed_h_mps, 0.5, 30.0)?;
        in_range("vehicle.max_speed_up_mps", v.max_speed_up_mps, 0.2, 10.0)?;
        in_range("vehicle.max_speed_down_mps", v.max_speed_down_mps, 0.2, 10.0)?;
        in_range("vehicle.battery_capacity_mah", v.battery_capacity_mah, 100.0, 100_000.0)?;
        in_range("vehicle.step_ms", v.step_ms, 0.5, 20.0)?;
        for (i, fault) in self.faults.iter().enumerate() {
            let f = |n: &str| format!("fault[{i}].{n}");
            in_range(&f("start_s"), fault.start_s, 0.0, 1e7)?;
            in_range(&f("duration_s"), fault.duration_s, 0.0, 1e7)?;
            for v in fault.vector {
                in_range(&f("vector"), v, -1000.0, 1000.0)?;
            }
            in_range(&f("probability"), fault.probability, 0.0, 1.0)?;
            match (fault.kind, fault.mav) {
                (FaultKind::WindGust, _) => {}
                (_, None) => {
                    return Err(invalid(
                        f("mav"),
                        format!("{:?} needs the id of the affected MAV", fault.kind),
                    ));
                }
                (_, Some(id)) if !self.mavs.iter().any(|m| m.id == id) => {
                    return Err(invalid(f("mav"), format!("no [[mav]] with id {id}")));
                }
                _ => {}
            }
            if fault.kind != FaultKind::VehicleFailure && fault.duration_s <= 0.0 {
                return Err(invalid(
                    f("duration_s"),
                    format!("{:?} needs a positive duration", fault.kind),
                ));
            }
        }
        Ok(())
    }

    /// The MAVLink endpoint served for the MAV at `index`.
    pub fn mavlink_endpoint(&self, index: usize) -> String {
        self.mavs
            .get(index)
            .and_then(|m| m.mavlink.clone())
            .unwrap_or_else(|| crate::endpoints::default_mavlink_endpoint(index))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_scenario_is_valid_and_has_three_mavs() {
        let s = Scenario::default_scenario();
        assert_eq!(s.mavs.len(), 3);
        assert_eq!(s.mavlink_endpoint(1), "udpin:127.0.0.1:14560");
    }

    fn base() -> String {
        include_str!("../scenarios/default.toml").to_string()
    }

    #[test]
    fn unknown_keys_and_bad_values_are_named() {
        let e = Scenario::from_toml_str(&(base() + "\nbogus = 1\n"), "x.toml").unwrap_err();
        assert!(e.to_string().contains("bogus"), "{e}");
        let bad = base().replace("seed = 7", "seed = -1");
        assert!(matches!(
            Scenario::from_toml_str(&bad, "x").unwrap_err(),
            ScenarioError::Parse { .. }
        ));
        let bad = base() + "\n[[fault]]\nkind = \"gps_loss\"\nstart_s = 5.0\nduration_s = 2.0\n";
        let e = Scenario::from_toml_str(&bad, "x").unwrap_err();
        assert!(e.to_string().contains("fault[0].mav"), "{e}");
        let bad = base() + "\n[[fault]]\nkind = \"gps_lost\"\nmav = 1\nstart_s = 5.0\n";
        assert!(
            Scenario::from_toml_str(&bad, "x")
                .unwrap_err()
                .to_string()
                .contains("gps_lost")
        );
        let bad = base().replace("width_px = 640", "width_px = 4000");
        assert!(
            Scenario::from_toml_str(&bad, "x")
                .unwrap_err()
                .to_string()
                .contains("camera.width_px")
        );
        let bad = base().replace("\"jumping_jacks\"", "\"moonwalk\"");
        assert!(
            Scenario::from_toml_str(&bad, "x")
                .unwrap_err()
                .to_string()
                .contains("moonwalk")
        );
    }

    #[test]
    fn duplicate_mav_ids_are_rejected() {
        let bad = base().replace("id = 2", "id = 1");
        let e = Scenario::from_toml_str(&bad, "x").unwrap_err();
        assert!(e.to_string().contains("duplicate MAV id 1"), "{e}");
    }

    #[test]
    fn missing_file_is_a_read_error() {
        let e = Scenario::load(Path::new("/nonexistent/scenario.toml")).unwrap_err();
        assert!(matches!(e, ScenarioError::Read { .. }));
    }
}
