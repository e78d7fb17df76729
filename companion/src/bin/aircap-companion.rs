//! `aircap-companion --config mav1.toml [--check-config]`: the onboard daemon.

use std::path::PathBuf;
use std::process::ExitCode;

use aircap_companion::config::CompanionConfig;
use clap::Parser;

#[derive(Parser)]
#[command(name = "aircap-companion", about = "AirCap companion daemon (one per MAV)")]
struct Args {
    /// The MAV's TOML config.
    #[arg(long)]
    config: PathBuf,
    /// Only parse and validate the config, print a summary, exit 0 (valid) or 2 (invalid).
    #[arg(long)]
    check_config: bool,
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    let args = Args::parse();
    let cfg = match CompanionConfig::load(&args.config) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("{}: {e}", args.config.display());
            return ExitCode::from(2);
        }
    };
    if args.check_config {
        println!(
            "{}: ok (mav {}, fleet {}, autopilot {}, camera {:?})",
            args.config.display(),
            cfg.mav_id,
            cfg.fleet,
            cfg.autopilot.endpoint,
            cfg.camera.source
        );
        for w in aircap_companion::command_auth::config_warnings(&cfg) {
            println!("warning: {w}");
        }
        return ExitCode::SUCCESS;
    }
    let rt = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("starting the runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    match rt.block_on(aircap_companion::daemon::run(cfg)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("aircap-companion: {e:#}");
            ExitCode::FAILURE
        }
    }
}
