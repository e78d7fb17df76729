//! `aircap-gs`: the ground station's command line. Subcommands: `fit` (the offline job: a
//! session's recordings → fitted 3D motion, report, BVH). Others (`gui`, `merge`, `certs`)
//! plug in as further variants of [`Command`], each in its own module of the library.

use std::path::PathBuf;
use std::process::ExitCode;

use aircap_groundstation::offline::{self, FitJob, RelativeRange};
use clap::{Args, Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(name = "aircap-gs", about = "AirCap ground station", version)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Fit the person's 3D motion from a session's recordings (paper Steps 2–4).
    Fit(FitArgs),
}

#[derive(Debug, Args)]
struct FitArgs {
    /// Session folder: one MCAP per MAV (`<session>_mav<N>.mcap`), optionally the hil's `truth.mcap`.
    #[arg(long)]
    session: PathBuf,
    /// Output folder of this run (created).
    #[arg(long)]
    out: PathBuf,
    /// Only this time range, seconds from the session start: `START..END` (either may be left out).
    #[arg(long, value_name = "START..END")]
    range: Option<RelativeRange>,
    /// Reference motion for evaluation (hil `truth.mcap`); default: `truth*.mcap` in the session.
    #[arg(long)]
    reference: Option<PathBuf>,
    /// Body model (SMPL-format .npz); default: the embedded body (what the hil simulates by default).
    #[arg(long)]
    body_model: Option<PathBuf>,
    /// Prepared models (default: `AIRCAP_MODELS_DIR` or the workspace's models/cache).
    #[arg(long)]
    models_dir: Option<PathBuf>,
    /// Keypoint cache folder (default: `<session>/cache`).
    #[arg(long)]
    cache_dir: Option<PathBuf>,
    /// Other cameras join a reference-camera frame within this many seconds.
    #[arg(long, default_value_t = 0.1)]
    max_offset_s: f64,
    /// Ground term: `none` (default; right for sloped or hilly ground), a level ground's height
    /// (ENU up, metres), `takeoff` (the MAVs' mean take-off point less 0.25 m of landing gear)
    /// or `takeoff:<landing gear m>`.
    #[arg(long, default_value = "none")]
    ground: offline::Ground,
    /// 2D keypoint families, comma-separated (each adds its own observations to the fit).
    #[arg(long, value_delimiter = ',', default_value = "blazepose_full,movenet_thunder")]
    keypoints: Vec<offline::KeypointFamily>,
    /// Overlay images (the fitted skeleton over every camera's frame) for this many evenly
    /// spaced fitted frames; 0 for none.
    #[arg(long, default_value_t = 8)]
    overlays: usize,
    /// Overlay videos (`overlay_mav<N>.gif`: every fitted frame with the skeleton drawn, one
    /// per camera) of this many seconds around the middle of the fitted span; 0 for none.
    #[arg(long, default_value_t = 10.0)]
    video_s: f64,
    /// BVH frame rate.
    #[arg(long, default_value_t = 25.0)]
    bvh_fps: f64,
    /// No progress bars.
    #[arg(long)]
    quiet: bool,
    /// Progress as `progress <stage> <pos>/<len>` lines on stderr (for a parent process, e.g.
    /// the GUI) instead of terminal bars.
    #[arg(long)]
    progress_lines: bool,
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()))
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match cli.command {
        Command::Fit(a) => {
            if !(a.max_offset_s > 0.0 && a.bvh_fps > 0.0 && a.bvh_fps <= 1000.0) {
                eprintln!("aircap-gs fit: --max-offset-s must be > 0 and --bvh-fps in (0, 1000]");
                return ExitCode::from(2);
            }
            let job = FitJob {
                session: a.session,
                out: a.out,
                range: a.range.unwrap_or_default(),
                reference: a.reference,
                body_model: a.body_model,
                models_dir: a.models_dir.unwrap_or_else(offline::job::default_models_dir),
                cache_dir: a.cache_dir,
                max_offset_s: a.max_offset_s,
                ground: a.ground,
                keypoints: a.keypoints,
                overlays: a.overlays,
                video_s: a.video_s,
                progress: !a.quiet,
                progress_lines: a.progress_lines,
                bvh_fps: a.bvh_fps,
            };
            match offline::run(&job) {
                Ok(s) => {
                    print!("{}", s.text);
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("aircap-gs fit: {e}");
                    ExitCode::FAILURE
                }
            }
        }
    }
}
