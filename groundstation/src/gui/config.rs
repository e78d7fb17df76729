//! What the GUI needs to start: which fleet, how to reach it, what to draw the limits from.

use std::path::PathBuf;

use aircap_transport::ZenohEndpoints;

use super::model::Geofence;

#[derive(Debug, Clone)]
pub struct GuiConfig {
    pub fleet: String,
    /// A Zenoh client attached to one router (the hil hub, a base station, any companion).
    pub zenoh: ZenohEndpoints,
    /// How long a command waits for each MAV's first answer before showing the timeout.
    pub ack_timeout_s: f64,
    /// The flight area to draw (and check), usually from a companion config.
    pub geofence: Option<Geofence>,
    /// Where recorded sessions live (the after-the-flight tab).
    pub recordings_dir: PathBuf,
    /// The offline job's executable (`aircap-gs`, run as
    /// `aircap-gs fit --session S --out S/fit --progress-lines`).
    pub fit_program: PathBuf,
    /// Open the after-the-flight tab on this fitted run folder (inside its session folder).
    pub show_run: Option<PathBuf>,
    /// Save a PNG of the window after this many seconds, then exit (smoke tests, docs).
    pub screenshot: Option<(PathBuf, f64)>,
    /// Initial window size, logical points.
    pub window_size: [f32; 2],
}

impl GuiConfig {
    pub fn new(fleet: &str, zenoh: ZenohEndpoints) -> Self {
        GuiConfig {
            fleet: fleet.to_string(),
            zenoh,
            ack_timeout_s: 5.0,
            geofence: None,
            recordings_dir: PathBuf::from("recordings"),
            fit_program: PathBuf::from("aircap-gs"),
            show_run: None,
            screenshot: None,
            window_size: [1440.0, 900.0],
        }
    }
}

/// The geofence of a companion config file (every companion of a fleet flies the same one).
/// Only the `[limits] geofence` entry is read: the ground station does not link the daemon.
pub fn geofence_from_companion_config(path: &std::path::Path) -> anyhow::Result<Geofence> {
    #[derive(serde::Deserialize)]
    struct File {
        limits: Limits,
    }
    #[derive(serde::Deserialize)]
    struct Limits {
        geofence: GeofenceEntry,
    }
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields, tag = "kind", rename_all = "snake_case")]
    enum GeofenceEntry {
        Box {
            east_min_m: f64,
            east_max_m: f64,
            north_min_m: f64,
            north_max_m: f64,
        },
        Cylinder {
            radius_m: f64,
        },
    }
    let text = std::fs::read_to_string(path).map_err(|e| anyhow::anyhow!("reading {}: {e}", path.display()))?;
    let file: File = toml::from_str(&text)
        .map_err(|e| anyhow::anyhow!("reading the geofence ([limits] geofence) from {}: {e}", path.display()))?;
    Ok(match file.limits.geofence {
        GeofenceEntry::Box {
            east_min_m,
            east_max_m,
            north_min_m,
            north_max_m,
        } => Geofence::Box {
            east_min_m,
            east_max_m,
            north_min_m,
            north_max_m,
        },
        GeofenceEntry::Cylinder { radius_m } => Geofence::Cylinder { radius_m },
    })
}
