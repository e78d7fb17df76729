//! Fits the body to a user's own calibrated cameras and 2D keypoints (issue 12):
//! `aircap-fit-keypoints --calibration cams.json --keypoints DIR --out DIR`.
//! Input format: docs/fitting.md, "External inputs". Writes `parameters.json`, `joints.json`,
//! `refined_calibration.json` (same format as the input calibration), `motion.bvh` (the offline
//! job's writer, `offline::bvh`), `motion.glb` (the skinned body with the motion, `offline::glb`)
//! and `report.json`.

use std::path::PathBuf;

use aircap_body::{BodyModel, Shape};
use aircap_groundstation::external_files::{read_calibration, read_keypoints_dir};
use aircap_groundstation::fit::external::{
    FitReport, format_calibration, frame_joints, frame_parameters, refined_cameras,
};
use aircap_groundstation::fit::holdout::fit_with_holdout_check;
use aircap_groundstation::fit::prior::GaussianPosePrior;
use aircap_groundstation::fit::reprojection::{median, pixel_errors};
use aircap_groundstation::fit::sequence::SequenceConfig;
use aircap_groundstation::fit::{FitConfig, FrameFitter, Solver};
use aircap_groundstation::offline::bvh::{TimedPose, resample, write_bvh};
use aircap_groundstation::offline::glb::write_glb;
use anyhow::Context;
use clap::Parser;

#[derive(Parser)]
#[command(about = "Fit body pose and shape (and camera corrections) to multi-view 2D keypoints")]
struct Args {
    /// OpenCV calibration JSON (K, dist, R, t world→camera per camera).
    #[arg(long)]
    calibration: PathBuf,
    /// Directory of OpenPose-style keypoint files: <camera>/<layout>/<frame>.json.
    #[arg(long)]
    keypoints: PathBuf,
    /// Output directory (created).
    #[arg(long)]
    out: PathBuf,
    /// Frame rate of the keypoint files' frame indices.
    #[arg(long, default_value_t = 30.0)]
    fps: f64,
    /// Sequence mode (one shared shape, temporal smoothness) instead of per-frame fits.
    #[arg(long)]
    sequence: bool,
    /// Trust the calibration: no camera refinement.
    #[arg(long)]
    no_refine: bool,
    /// Every k-th keypoint is held out to check that refinement helps before it is accepted.
    #[arg(long, default_value_t = 5)]
    holdout_every: usize,
    /// Height of the ground the person stands on (world z, metres), if known.
    #[arg(long)]
    ground_height_m: Option<f64>,
    /// Known shape coefficients β, comma separated (held fixed).
    #[arg(long, value_delimiter = ',')]
    known_shape: Option<Vec<f64>>,
    /// Known standing height of the person (metres): a prior on the shape.
    #[arg(long)]
    known_height_m: Option<f64>,
    /// Frame rate of `motion.bvh` (the fitted frames are resampled to it); default: --fps.
    #[arg(long)]
    bvh_fps: Option<f64>,
    /// The prepared models cache (for the DeepMimic-fitted pose prior).
    #[arg(long, default_value = "models/cache")]
    models_cache: PathBuf,
}

fn write_json<T: serde::Serialize>(dir: &std::path::Path, name: &str, v: &T) -> anyhow::Result<()> {
    let path = dir.join(name);
    std::fs::write(&path, serde_json::to_string_pretty(v)?).with_context(|| format!("writing {}", path.display()))
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    // Checked before the fit: the BVH's frame count is (span · fps), as the offline job bounds it.
    let bvh_fps = args.bvh_fps.unwrap_or(args.fps);
    anyhow::ensure!(
        bvh_fps.is_finite() && bvh_fps > 0.0 && bvh_fps <= 1000.0,
        "--bvh-fps (default --fps) must be in (0, 1000], got {bvh_fps}"
    );
    let cameras = read_calibration(&args.calibration)?;
    let frames = read_keypoints_dir(&args.keypoints, &cameras, args.fps)?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let model = BodyModel::embedded_default();
    let (prior, _) = GaussianPosePrior::default_for_model(&model, &args.models_cache);
    let config = FitConfig {
        refine_cameras: !args.no_refine,
        ground_height_enu_m: args.ground_height_m,
        known_shape: args.known_shape.clone(),
        known_height_m: args.known_height_m,
        ..Default::default()
    };
    let min_confidence = config.min_confidence;
    let fitter = FrameFitter::new(&model, &prior, config, cameras.len(), Solver::LevenbergMarquardt);
    let seq = args.sequence.then(SequenceConfig::default);
    let (fits, decision) = fit_with_holdout_check(&fitter, &frames, args.holdout_every, seq.as_ref());
    let errors = fits
        .iter()
        .zip(&frames)
        .filter(|(f, _)| f.cost.is_finite())
        .flat_map(|(f, o)| pixel_errors(&model, &f.state, o, min_confidence))
        .collect();
    let finite = |v: f64| v.is_finite().then_some(v);
    // BVH: the confidently fitted frames (finite cost), resampled to a constant frame time, with
    // the last fitted shape (the shared one in sequence mode), as the offline job writes it.
    let good: Vec<TimedPose> = fits
        .iter()
        .zip(&frames)
        .filter(|(f, _)| f.cost.is_finite())
        .map(|(f, o)| TimedPose {
            time_s: o.timestamp.as_secs_f64(),
            pose: f.state.pose.clone(),
        })
        .collect();
    let shape = fits
        .iter()
        .rev()
        .find(|f| f.cost.is_finite())
        .map(|f| f.state.shape.clone())
        .unwrap_or_else(|| Shape::zeros(model.num_shape()));
    let bvh_frames = resample(&good, bvh_fps);
    let report = FitReport {
        frames: frames.len(),
        low_confidence_frames: fits.iter().filter(|f| f.low_confidence).count(),
        cameras: cameras.len(),
        mode: if args.sequence { "sequence" } else { "per-frame" }.into(),
        refine_cameras_requested: !args.no_refine,
        refinement_accepted: decision.refinement_accepted,
        holdout_refined_px: finite(decision.refined_px),
        holdout_logged_px: finite(decision.logged_px),
        median_reprojection_px: finite(median(errors)),
        bvh_frames: bvh_frames.len(),
        bvh_fps,
        bvh_start_s: bvh_frames.first().map(|p| p.time_s),
        note: format!("body model: embedded default; pose prior: {}", prior.source),
    };
    write_json(&args.out, "parameters.json", &frame_parameters(&fits, &frames))?;
    write_json(&args.out, "joints.json", &frame_joints(&model, &fits))?;
    let refined = refined_cameras(&cameras, &fits, &frames);
    let path = args.out.join("refined_calibration.json");
    std::fs::write(&path, format_calibration(&refined)).with_context(|| format!("writing {}", path.display()))?;
    let path = args.out.join("motion.bvh");
    std::fs::write(&path, write_bvh(&model, &shape, &bvh_frames, bvh_fps))
        .with_context(|| format!("writing {}", path.display()))?;
    if !good.is_empty() {
        // The skinned body keyed at the fitted frames' own times, in the calibration's world frame.
        let path = args.out.join("motion.glb");
        let (glb, _) = write_glb(&model, &shape, &good).with_context(|| format!("writing {}", path.display()))?;
        std::fs::write(&path, glb).with_context(|| format!("writing {}", path.display()))?;
    }
    write_json(&args.out, "report.json", &report)?;
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(())
}
