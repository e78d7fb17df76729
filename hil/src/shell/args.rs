//! Command line of `aircap-hil`.

use std::path::PathBuf;

use clap::Parser;

#[derive(Debug, Clone, Parser)]
#[command(
    name = "aircap-hil",
    about = "AirCap world simulator: multirotors with ArduCopter-like autopilots over MAVLink, a person, cameras over Zenoh."
)]
pub struct Args {
    /// Scenario TOML (default: the shipped hil/scenarios/default.toml).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Override the scenario seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Override the time after boot until the GPS has its first 3D fix (arming is refused before).
    #[arg(long)]
    pub gps_fix_after_s: Option<f64>,
    /// Override the camera resolution, e.g. `1920x1080`.
    #[arg(long, value_name = "WxH")]
    pub camera_size: Option<String>,
    /// Simulation speed relative to the wall clock; 0 runs as fast as possible (only sensible
    /// when nothing external is attached).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Where the world's time comes from: `wall` paces it to the wall clock and drops captures
    /// the renderer cannot take; `sim` runs in lockstep (no capture dropped: the world waits
    /// for rendering, at most `--speed` × real time) and publishes the simulation clock on
    /// `aircap/<fleet>/hil/sim_clock` for companions with `[clock] source = "sim"`.
    #[arg(long, value_enum, default_value_t = crate::shell::lockstep::ClockMode::Wall)]
    pub clock: crate::shell::lockstep::ClockMode,
    /// Stop after this many simulated seconds (default: run until interrupted).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Base port of the default MAVLink endpoints: udpin:127.0.0.1:<base + 10·index>.
    #[arg(long, default_value_t = crate_endpoints::BASE_PORT)]
    pub mavlink_base_port: u16,
    /// Explicit endpoint for one MAV: `ID=udpin:HOST:PORT` or `ID=udpout:HOST:PORT` (repeatable).
    #[arg(long = "mavlink", value_name = "ID=ENDPOINT")]
    pub mavlink: Vec<String>,
    /// Zenoh: listen on tcp/127.0.0.1:PORT (repeatable; default: one free port, printed).
    #[arg(long = "zenoh-listen", value_name = "PORT")]
    pub zenoh_listen: Vec<u16>,
    /// Zenoh: connect to tcp/127.0.0.1:PORT (repeatable).
    #[arg(long = "zenoh-connect", value_name = "PORT")]
    pub zenoh_connect: Vec<u16>,
    /// Do not open Zenoh at all (no camera frames, no truth).
    #[arg(long)]
    pub no_zenoh: bool,
    /// Do not render camera frames (truth messages are still published).
    #[arg(long)]
    pub no_render: bool,
    /// Threads per rendered frame.
    #[arg(long, default_value_t = 1)]
    pub render_threads: usize,
    /// Render workers (each MAV's frames stay on one worker, so they are published in order;
    /// at most one per MAV).
    #[arg(long, default_value_t = 2)]
    pub render_workers: usize,
    /// Body model (SMPL-format .npz); default: the embedded body of aircap-body.
    #[arg(long)]
    pub body_model: Option<PathBuf>,
    /// Directory that relative scenario paths (motion clips) are resolved against.
    #[arg(long, default_value = ".")]
    pub workspace: PathBuf,
    /// Keep the scenario's virtual start time instead of starting the clock at the wall time
    /// (the default when speed > 0, so frame stamps compare with the companion's clock).
    #[arg(long)]
    pub keep_scenario_clock: bool,
    /// Render sample frames of the scenario into this directory and exit.
    #[arg(long, value_name = "DIR")]
    pub render_samples: Option<PathBuf>,
    /// Record the ground truth (person, vehicles, calibrations, camera shutters) into this MCAP
    /// file, e.g. `recordings/<session>/truth.mcap` for `aircap-gs fit --reference`.
    #[arg(long, value_name = "FILE")]
    pub truth_record: Option<PathBuf>,
    /// Print the endpoints and exit.
    #[arg(long)]
    pub print_endpoints: bool,
    /// MAVLink 2 signing key (64 hex digits, mode 0600): every link then signs what it sends
    /// and ignores (and counts) unsigned or wrongly signed frames, like a signing ArduPilot.
    #[arg(long, value_name = "FILE")]
    pub mavlink_signing_key: Option<PathBuf>,
}

use aircap_hil::endpoints as crate_endpoints;
