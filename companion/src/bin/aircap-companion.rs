//! `aircap-companion --config mav1.toml [--check-config]`: the onboard daemon.
//! `aircap-companion recover FILE…`: finish recordings a killed recorder left (summary, footer).

use std::path::PathBuf;
use std::process::ExitCode;

use aircap_companion::config::CompanionConfig;
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "aircap-companion", about = "AirCap companion daemon (one per MAV)")]
struct Args {
    /// The MAV's TOML config.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Only parse and validate the config, print a summary, exit 0 (valid) or 2 (invalid).
    #[arg(long)]
    check_config: bool,
    /// Override the config's `[clock] source`: `wall`, or `sim` (the clock of
    /// `aircap-hil --clock sim`, over the config's Zenoh session).
    #[arg(long, value_name = "wall|sim")]
    clock: Option<String>,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Finish MCAP recordings that a killed recorder left without a summary, or with a torn
    /// tail: keep every complete message, write summary and footer (exit 1 if one failed).
    Recover { files: Vec<PathBuf> },
}

fn recover(files: &[PathBuf]) -> ExitCode {
    let mut ok = true;
    for f in files {
        match aircap_companion::recording::recover::recover_file(f) {
            Ok(None) => println!("{}: finished already, left as it is", f.display()),
            Ok(Some(r)) => println!(
                "{}: recovered {} messages on {} channels ({:?} before, {} → {} bytes{})",
                f.display(),
                r.messages,
                r.channels,
                r.before,
                r.bytes_before,
                r.bytes_after,
                r.stopped_by
                    .map(|s| format!("; torn tail dropped: {s}"))
                    .unwrap_or_default()
            ),
            Err(e) => {
                eprintln!("{e}");
                ok = false;
            }
        }
    }
    if ok { ExitCode::SUCCESS } else { ExitCode::FAILURE }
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
    if let Some(Command::Recover { files }) = &args.command {
        return recover(files);
    }
    let Some(config) = &args.config else {
        eprintln!("--config FILE is required");
        return ExitCode::from(2);
    };
    let mut cfg = match CompanionConfig::load(config) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("{}: {e}", config.display());
            return ExitCode::from(2);
        }
    };
    if let Some(c) = &args.clock {
        use aircap_companion::clock::ClockSource;
        cfg.clock.source = match c.as_str() {
            "wall" => ClockSource::Wall,
            "sim" => ClockSource::Sim,
            other => {
                eprintln!("--clock {other:?}: expected wall or sim");
                return ExitCode::from(2);
            }
        };
        if let Err(e) = cfg.validate() {
            eprintln!("{} with --clock {c}: {e}", config.display());
            return ExitCode::from(2);
        }
    }
    if args.check_config {
        println!(
            "{}: ok (mav {}, fleet {}, autopilot {}, camera {:?})",
            config.display(),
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
    let heap = aircap_companion::process_memory::bound_heap();
    tracing::info!(?heap, "heap policy");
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
