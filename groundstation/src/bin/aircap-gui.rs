//! `aircap-gui`: the operator's window.
//!
//! `aircap-gui --fleet aircap --connect tcp/127.0.0.1:7447 [--geofence-from companion/config/hil-mav1.toml]`
//! attaches to one Zenoh router (the hil hub, a base station or any companion) as a client,
//! like the `aircap-gcs` CLI, and shows the fleet live. `--screenshot PATH --screenshot-after-s S`
//! saves the window as PNG after S seconds and exits (smoke test, documentation).

use std::path::PathBuf;
use std::process::ExitCode;

use aircap_groundstation::gui::{self, GuiConfig};
use aircap_transport::{SessionMode, ZenohEndpoints};
use clap::Parser;

#[derive(Parser)]
#[command(name = "aircap-gui", about = "AirCap operator GUI")]
struct Args {
    #[arg(long)]
    fleet: String,
    /// Zenoh endpoints to connect to (e.g. tcp/127.0.0.1:7447); repeatable.
    #[arg(long)]
    connect: Vec<String>,
    /// Zenoh endpoints to listen on; repeatable.
    #[arg(long)]
    listen: Vec<String>,
    /// Draw and check the geofence of this companion config.
    #[arg(long)]
    geofence_from: Option<PathBuf>,
    /// Seconds to wait for each MAV's acknowledgement of a command.
    #[arg(long, default_value_t = 5.0)]
    ack_timeout_s: f64,
    /// Directory of recorded sessions (after-the-flight tab).
    #[arg(long, default_value = "recordings")]
    recordings: PathBuf,
    /// The offline job's program, run as `PROGRAM fit --session S --out S/fit --progress-lines`.
    #[arg(long, default_value = "aircap-gs")]
    fit_program: PathBuf,
    /// Start on the after-the-flight tab showing this fitted run folder (its parent folder
    /// holds the session's recordings), e.g. `recordings/<session>/fit`.
    #[arg(long)]
    show_run: Option<PathBuf>,
    /// Save a PNG of the window and exit.
    #[arg(long)]
    screenshot: Option<PathBuf>,
    #[arg(long, default_value_t = 10.0)]
    screenshot_after_s: f64,
    /// Window size in logical points, WIDTHxHEIGHT.
    #[arg(long, default_value = "1440x900")]
    size: String,
}

fn parse_size(s: &str) -> anyhow::Result<[f32; 2]> {
    let (w, h) = s
        .split_once('x')
        .ok_or_else(|| anyhow::anyhow!("--size {s:?}: expected WIDTHxHEIGHT"))?;
    Ok([w.trim().parse()?, h.trim().parse()?])
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn,aircap_groundstation=info")),
        )
        .with_writer(std::io::stderr)
        .init();
    match real_main(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("aircap-gui: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn real_main(args: Args) -> anyhow::Result<()> {
    let zenoh = ZenohEndpoints {
        mode: SessionMode::Client,
        listen: args.listen,
        connect: args.connect,
        multicast_scouting: false,
        gossip: false,
        multicast_interface: None,
        tls: None,
        access_control: None,
        insecure_allow_plain: false,
    };
    let mut config = GuiConfig::new(&args.fleet, zenoh);
    config.ack_timeout_s = args.ack_timeout_s.max(0.5);
    config.recordings_dir = args.recordings;
    config.fit_program = args.fit_program;
    config.show_run = args.show_run;
    config.window_size = parse_size(&args.size)?;
    if let Some(p) = &args.geofence_from {
        config.geofence = Some(gui::config::geofence_from_companion_config(p)?);
    }
    config.screenshot = args.screenshot.map(|p| (p, args.screenshot_after_s.max(0.0)));
    gui::run(config)
}
