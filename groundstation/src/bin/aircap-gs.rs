//! `aircap-gs`: the ground station's command line. Subcommands: `fit` (the offline job: a
//! session's recordings → fitted 3D motion, report, BVH; `--shard K/N` for one part of a
//! cluster job) and `merge` (parts → the outputs of one run). Others plug in as further
//! variants of [`Command`], each in its own module of the library.

use std::path::PathBuf;
use std::process::ExitCode;

use aircap_groundstation::offline::{self, FitJob, RelativeRange, RunOutcome};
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
    /// Merge the parts of a session fitted as separate processes (`fit --shard K/N` or
    /// `fit --range`) into the outputs of one run: equal to a single `fit` over their union.
    Merge(MergeArgs),
}

#[derive(Debug, Args)]
struct MergeArgs {
    /// The session folder the parts were fitted from (images for overlays, the reference).
    #[arg(long)]
    session: PathBuf,
    /// Output folder (created).
    #[arg(long)]
    out: PathBuf,
    /// Parts: `part.bin` files or the folders of the runs that wrote them.
    #[arg(required = true, value_name = "PART")]
    parts: Vec<PathBuf>,
    /// Reference motion (default: `truth*.mcap` in the session).
    #[arg(long)]
    reference: Option<PathBuf>,
    /// Body model the parts were fitted with (default: the embedded body).
    #[arg(long)]
    body_model: Option<PathBuf>,
    #[arg(long)]
    models_dir: Option<PathBuf>,
    #[command(flatten)]
    outputs: OutputArgs,
}

/// Options of the outputs (shared by `fit` and `merge`).
#[derive(Debug, Args)]
struct OutputArgs {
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
    /// Length of the fit's time blocks, seconds: each block is fitted on its own (in
    /// parallel), so any range's or shard's result equals the whole session's over it.
    #[arg(long, default_value_t = offline::job::DEFAULT_BLOCK_S)]
    block_s: f64,
    /// Each block is fitted over its span widened by this many seconds on both sides.
    #[arg(long, default_value_t = offline::job::DEFAULT_OVERLAP_S)]
    overlap_s: f64,
    /// Step 2 (detector, fleet filter and smoother) over the range widened by this many seconds
    /// instead of the whole session: faster for a short range of a long session, but then the
    /// result differs (slightly) from the whole session's.
    #[arg(long, value_name = "S")]
    step2_margin_s: Option<f64>,
    /// Fit only shard K of N of the session's blocks and write `part.bin` (a cluster array
    /// job's task; `aircap-gs merge` combines the parts). Step 2 runs over the whole session.
    #[arg(long, value_name = "K/N")]
    shard: Option<offline::Shard>,
    /// Step 3 at this many frames per second (the reference camera's images, one per slot of
    /// 1/HZ s, and the other cameras' nearest): fewer keypoint crops, the costliest stage.
    /// Default: every image. The detector and Step 2 still run on every frame.
    #[arg(long, value_name = "HZ")]
    fit_hz: Option<f64>,
    /// Only run the person detector over the range's (the shard's) blocks into the detection
    /// cache (`--cache-dir`): a cluster's first pass, so that every fit shard after it finds
    /// Step 2's whole window cached instead of running the detector over the whole session.
    #[arg(long)]
    detect_only: bool,
    #[command(flatten)]
    outputs: OutputArgs,
}

fn check_outputs(cmd: &str, o: &OutputArgs) -> Result<(), String> {
    if !(o.bvh_fps > 0.0 && o.bvh_fps <= 1000.0) {
        return Err(format!("aircap-gs {cmd}: --bvh-fps must be in (0, 1000]"));
    }
    if !(o.video_s.is_finite() && o.video_s >= 0.0) {
        return Err(format!("aircap-gs {cmd}: --video-s must be a number ≥ 0"));
    }
    Ok(())
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()))
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match cli.command {
        Command::Fit(a) => {
            if !(a.max_offset_s > 0.0 && a.max_offset_s.is_finite()) {
                eprintln!("aircap-gs fit: --max-offset-s must be > 0");
                return ExitCode::from(2);
            }
            if !(a.block_s.is_finite() && a.block_s > 0.0 && a.overlap_s.is_finite() && a.overlap_s >= 0.0) {
                eprintln!("aircap-gs fit: --block-s must be > 0 and --overlap-s ≥ 0");
                return ExitCode::from(2);
            }
            if a.step2_margin_s.is_some_and(|m| !(m.is_finite() && m >= 0.0)) {
                eprintln!("aircap-gs fit: --step2-margin-s must be a number ≥ 0");
                return ExitCode::from(2);
            }
            if a.fit_hz.is_some_and(|h| !(h.is_finite() && h > 0.0 && h <= 1000.0)) {
                eprintln!("aircap-gs fit: --fit-hz must be in (0, 1000]");
                return ExitCode::from(2);
            }
            if let Err(e) = check_outputs("fit", &a.outputs) {
                eprintln!("{e}");
                return ExitCode::from(2);
            }
            let job = FitJob {
                range: a.range.unwrap_or_default(),
                reference: a.reference,
                body_model: a.body_model,
                models_dir: a.models_dir.unwrap_or_else(offline::job::default_models_dir),
                cache_dir: a.cache_dir,
                max_offset_s: a.max_offset_s,
                ground: a.ground,
                keypoints: a.keypoints,
                overlays: a.outputs.overlays,
                video_s: a.outputs.video_s,
                progress: !a.outputs.quiet,
                progress_lines: a.outputs.progress_lines,
                bvh_fps: a.outputs.bvh_fps,
                block_s: a.block_s,
                overlap_s: a.overlap_s,
                step2_margin_s: a.step2_margin_s,
                shard: a.shard,
                detect_only: a.detect_only,
                fit_hz: a.fit_hz,
                ..FitJob::new(a.session, a.out)
            };
            match offline::run(&job) {
                Ok(RunOutcome::Done(s)) => {
                    print!("{}", s.text);
                    ExitCode::SUCCESS
                }
                Ok(RunOutcome::Part { path, frames, range_s }) => {
                    println!(
                        "aircap-gs fit: part {} written: {frames} frames over {:.2}..{:.2} s; merge the parts with `aircap-gs merge --session {} --out DIR PARTS...`",
                        path.display(),
                        range_s.0,
                        range_s.1,
                        job.session.display()
                    );
                    ExitCode::SUCCESS
                }
                Ok(RunOutcome::Detected {
                    blocks,
                    computed,
                    cached,
                }) => {
                    println!(
                        "aircap-gs fit: detections of {blocks} blocks in the cache ({computed} images detected, {cached} already cached)"
                    );
                    ExitCode::SUCCESS
                }
                Ok(RunOutcome::EmptyShard { blocks }) => {
                    let s = job.shard.map(|s| format!("{}/{}", s.k, s.n)).unwrap_or_default();
                    println!(
                        "aircap-gs fit: shard {s} holds no block (the session has {blocks} blocks of {} s): nothing to do",
                        job.block_s
                    );
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("aircap-gs fit: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Command::Merge(a) => {
            if let Err(e) = check_outputs("merge", &a.outputs) {
                eprintln!("{e}");
                return ExitCode::from(2);
            }
            let job = FitJob {
                reference: a.reference,
                body_model: a.body_model,
                models_dir: a.models_dir.unwrap_or_else(offline::job::default_models_dir),
                overlays: a.outputs.overlays,
                video_s: a.outputs.video_s,
                progress: !a.outputs.quiet,
                progress_lines: a.outputs.progress_lines,
                bvh_fps: a.outputs.bvh_fps,
                ..FitJob::new(a.session, a.out)
            };
            match offline::merge(&job, &a.parts) {
                Ok(s) => {
                    print!("{}", s.text);
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("aircap-gs merge: {e}");
                    ExitCode::FAILURE
                }
            }
        }
    }
}
