//! `aircap-gs fit`: the whole offline job, stage by stage, with a progress bar per stage and
//! the time of each (throughput in the report). The stages are the pure cores in the sibling
//! modules; this file only moves data between them, the files and the models.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::time::Instant;

use aircap_body::BodyModel;
use aircap_perception::cdt::CdtParams;
use aircap_perception::projection::PersonModel;
use aircap_protocol::{CameraCalibration, Timestamp};
use indicatif::{ProgressBar, ProgressStyle};

use crate::fit::prior::GaussianPosePrior;
use crate::fit::{FitConfig, FrameFit, FrameObservation};
use crate::keypoints2d::ModelFiles;

use super::blocks::{BlockGrid, Shard};
use super::bvh::{TimedPose, resample, write_bvh};
use super::detect_stage;
use super::error::OfflineError;
use super::evaluate;
use super::evaluation_out::evaluation;
use super::frame_rate;
use super::keypoints_stage::{self, KeypointFamily};
use super::mcap_stream::for_each_message;
use super::outputs::{frames_out, write_json, write_npz};
use super::overlay_images::write_overlays;
use super::overlay_video::write_overlay_videos;
use super::part::{self, FitPart, PART_FORMAT, PartSettings, PartVariant};
use super::progress_lines;
use super::range::{RelativeRange, TimeRange};
use super::reference::Reference;
use super::report::{Report, StageTime, write_report};
use super::session::SessionIndex;
use super::session::{MavRecording, index_session, session_files};
use super::step2::RefinedImage;
use super::step2::refine;
use super::step3::{Extrinsics, VariantFit, camera_streams, fit_variants, frames, motion_shape, reference_camera};

/// Where the fit puts the ground plane (ENU up), if anywhere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Ground {
    /// No ground term: the default, since a level plane is wrong on sloped or hilly ground and
    /// the MAVs' GPS heights (their take-off points) scatter by metres.
    None,
    /// A level ground at this height (a surveyed flat field).
    Height(f64),
    /// The mean take-off point of the MAVs (recorded from the ground up) minus the height of
    /// their reference point above the ground when landed (landing gear).
    Takeoff { landing_gear_m: f64 },
}

impl std::str::FromStr for Ground {
    type Err = String;
    /// `none`, `takeoff`, `takeoff:<landing gear m>` or a height in metres.
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "none" => Ok(Ground::None),
            "takeoff" => Ok(Ground::Takeoff { landing_gear_m: 0.25 }),
            _ => {
                if let Some(g) = s.strip_prefix("takeoff:") {
                    return match g.parse::<f64>() {
                        Ok(v) if v.is_finite() && (0.0..5.0).contains(&v) => Ok(Ground::Takeoff { landing_gear_m: v }),
                        _ => Err(format!("landing gear height {g:?} is not a number of metres in [0, 5)")),
                    };
                }
                match s.parse::<f64>() {
                    Ok(h) if h.is_finite() => Ok(Ground::Height(h)),
                    _ => Err(format!(
                        "ground {s:?}: expected none, takeoff, takeoff:<m> or a height in metres"
                    )),
                }
            }
        }
    }
}

/// What to run.
#[derive(Debug, Clone)]
pub struct FitJob {
    pub session: PathBuf,
    pub out: PathBuf,
    pub range: RelativeRange,
    /// The reference (hil `truth.mcap`); default: a `truth*.mcap` in the session folder.
    pub reference: Option<PathBuf>,
    pub body_model: Option<PathBuf>,
    pub models_dir: PathBuf,
    /// Keypoint cache; default `<session>/cache`.
    pub cache_dir: Option<PathBuf>,
    /// Other cameras join a reference-camera frame within this many seconds.
    pub max_offset_s: f64,
    /// The ground term of the fit (feet on a level plane); see [`Ground`].
    pub ground: Ground,
    /// The 2D keypoint families run on every crop; each adds its own observations.
    pub keypoints: Vec<KeypointFamily>,
    /// How many evenly spaced fitted frames get overlay images (every camera of the frame).
    pub overlays: usize,
    /// Length of the overlay videos (`overlay_mav<N>.gif`, one per camera, centred on the
    /// fitted span); 0 for none.
    pub video_s: f64,
    pub progress: bool,
    /// Progress as `progress <stage> <pos>/<len>` lines on stderr (for a parent process such
    /// as the GUI; see `progress_lines.rs`) instead of terminal bars.
    pub progress_lines: bool,
    /// BVH frame rate.
    pub bvh_fps: f64,
    /// The fit's time blocks (see `blocks.rs`): length and the overlap each is fitted with.
    pub block_s: f64,
    pub overlap_s: f64,
    /// Step 2 over the range widened by this many seconds; `None` (default) = the whole
    /// session, so that a range's result equals the whole session's over it.
    pub step2_margin_s: Option<f64>,
    /// Shard K of N of the session's blocks: writes only `part.bin` (see `aircap-gs merge`).
    pub shard: Option<Shard>,
    /// Only the person detector over the range's (shard's) blocks, into the detection cache (a
    /// cluster's first pass); no fit.
    pub detect_only: bool,
    /// Step 3 at this frame rate (reference-camera images per second); `None`: every image.
    pub fit_hz: Option<f64>,
}

impl FitJob {
    /// The defaults of the CLI for a session and an output folder.
    pub fn new(session: PathBuf, out: PathBuf) -> Self {
        FitJob {
            session,
            out,
            range: RelativeRange::default(),
            reference: None,
            body_model: None,
            models_dir: default_models_dir(),
            cache_dir: None,
            max_offset_s: 0.1,
            ground: Ground::None,
            keypoints: super::keypoints_stage::DEFAULT_FAMILIES.to_vec(),
            overlays: 8,
            video_s: 10.0,
            progress: false,
            progress_lines: false,
            bvh_fps: 25.0,
            block_s: DEFAULT_BLOCK_S,
            overlap_s: DEFAULT_OVERLAP_S,
            step2_margin_s: None,
            shard: None,
            detect_only: false,
            fit_hz: None,
        }
    }
}

/// Blocks of 10 s: ≈ 350 frames at 35 Hz (β is well determined in each); the overlap of 2 s
/// is far beyond the sequence smoother's reach (second differences, 3 sweeps: a few frames).
pub const DEFAULT_BLOCK_S: f64 = 10.0;
pub const DEFAULT_OVERLAP_S: f64 = 2.0;

/// Key numbers of a finished run (the one-screen summary).
#[derive(Debug, Clone)]
pub struct JobSummary {
    pub out: PathBuf,
    pub report: PathBuf,
    pub bvh: PathBuf,
    pub npz: PathBuf,
    pub frames_fitted: usize,
    pub text: String,
    pub report_data: Report,
}

fn bar(job: &FitJob, len: u64, stage: &str) -> ProgressBar {
    if job.progress_lines {
        let b = ProgressBar::with_draw_target(
            Some(len),
            indicatif::ProgressDrawTarget::term_like_with_hz(Box::new(progress_lines::LineTerm), 4),
        );
        b.set_style(
            ProgressStyle::with_template(progress_lines::TEMPLATE).unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        b.set_prefix(stage.to_string());
        // The first line at once (the draw target is rate-limited).
        eprintln!("{}", progress_lines::format_line(stage, 0, len));
        return b;
    }
    if !job.progress {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(len);
    b.set_style(
        ProgressStyle::with_template("{prefix:>10} [{bar:40}] {pos}/{len} {per_sec} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    b.set_prefix(stage.to_string());
    b
}

fn session_start(files: &[PathBuf]) -> Option<Timestamp> {
    files
        .iter()
        .filter_map(|f| {
            let mut first = None;
            for_each_message(f, |m| {
                if super::session::is_latched(&m.topic) {
                    return std::ops::ControlFlow::Continue(());
                }
                first = Some(m.log_time);
                std::ops::ControlFlow::Break(())
            })
            .ok()?;
            first
        })
        .min()
}

/// The session as the job sees it before touching an image.
pub struct SessionContext {
    pub start: Timestamp,
    /// The kept range (absolute).
    pub range: TimeRange,
    /// Step 2's window: the whole session unless `--step2-margin-s`.
    pub step2_window: TimeRange,
    pub index: SessionIndex,
    /// The MAVs with a calibration, and their calibrations (index = camera index of the fit).
    pub mavs: Vec<MavRecording>,
    pub calibrations: Vec<CameraCalibration>,
    pub reference: Option<Reference>,
    pub reference_path: Option<PathBuf>,
    pub skipped: Vec<super::mcap_stream::Skipped>,
    pub files: usize,
}

/// Opens the session: finds the files and the start, resolves the range (`range_abs` given,
/// or the job's range / shard), indexes Step 2's window, reads calibrations and the reference.
/// `Ok(None)`: the job's shard holds no block (more shards than blocks).
pub fn open_session(job: &FitJob, range_abs: Option<TimeRange>) -> Result<Option<SessionContext>, OfflineError> {
    let (files, refs) = session_files(&job.session)?;
    let start = session_start(&files).ok_or_else(|| OfflineError::Session {
        path: job.session.clone(),
        reason: "no MAV recording holds a readable message".into(),
    })?;
    let asked = range_abs.unwrap_or_else(|| job.range.resolve(start));
    let step2_window = match job.step2_margin_s {
        None => TimeRange::ALL,
        Some(m) => {
            let ns = (m * 1e9).round() as i64;
            TimeRange {
                start: asked.start.map(|t| t.plus_nanos(-ns)),
                end: asked.end.map(|t| t.plus_nanos(ns)),
            }
        }
    };
    let index = index_session(&job.session, &step2_window)?;
    let range = match job.shard {
        None => asked,
        Some(shard) => {
            if job.step2_margin_s.is_some() {
                return Err(OfflineError::Range {
                    range: format!("{}/{}", shard.k, shard.n),
                    reason: "a shard runs Step 2 over the whole session (its parts must merge exactly): drop --step2-margin-s".into(),
                });
            }
            let grid = job.grid(start)?;
            let times = index
                .mavs
                .iter()
                .flat_map(|m| m.image_stamps.iter().copied())
                .filter(|t| asked.contains(*t));
            match grid.shard_range(times, shard.k, shard.n) {
                None => return Ok(None),
                Some(r) => TimeRange {
                    start: [r.start, asked.start].into_iter().flatten().max(),
                    end: [r.end, asked.end].into_iter().flatten().min(),
                },
            }
        }
    };
    let n_images: usize = index
        .mavs
        .iter()
        .map(|m| m.image_stamps.iter().filter(|t| range.contains(**t)).count())
        .sum();
    if n_images == 0 {
        let (a, b) = index.span().unwrap_or((start, start));
        return Err(OfflineError::Range {
            range: job.range.to_string(),
            reason: format!(
                "no images in it; the session's recordings span 0..{:.1} s",
                b.seconds_since(a.min(start)).max(0.0)
            ),
        });
    }
    let mut skipped = index.skipped.clone();
    let mut calibrations: Vec<CameraCalibration> = Vec::new();
    let mut mavs = Vec::new();
    for m in &index.mavs {
        match m.calibration() {
            Ok(c) => {
                calibrations.push(c);
                mavs.push(m.clone());
            }
            Err(e) => skipped.push(super::mcap_stream::Skipped {
                file: m.file.clone(),
                channel: None,
                time: None,
                reason: e.to_string(),
            }),
        }
    }
    if mavs.is_empty() {
        return Err(OfflineError::NothingToFit(
            "no MAV recorded a camera calibration with its mount".into(),
        ));
    }
    let reference_path = job.reference.clone().or_else(|| refs.first().cloned());
    let reference = reference_path.as_deref().map(Reference::load).transpose()?;
    if let Some(r) = &reference {
        skipped.extend(r.skipped.iter().cloned());
    }
    Ok(Some(SessionContext {
        start,
        range,
        step2_window,
        index,
        mavs,
        calibrations,
        reference,
        reference_path,
        skipped,
        files: files.len(),
    }))
}

impl FitJob {
    fn grid(&self, start: Timestamp) -> Result<BlockGrid, OfflineError> {
        BlockGrid::new(start, self.block_s, self.overlap_s).map_err(|reason| OfflineError::Range {
            range: self.range.to_string(),
            reason,
        })
    }

    fn body_model(&self) -> Result<BodyModel, OfflineError> {
        match &self.body_model {
            Some(p) => BodyModel::load_smpl_npz(p).map_err(|e| OfflineError::Models(format!("{}: {e}", p.display()))),
            None => Ok(BodyModel::embedded_default()),
        }
    }

    /// What must agree between the parts of one merge.
    fn part_settings(&self, ctx: &SessionContext, model: &BodyModel) -> PartSettings {
        PartSettings {
            session_start_ns: ctx.start.as_nanos(),
            recordings: ctx
                .index
                .mavs
                .iter()
                .map(|m| {
                    m.file
                        .file_name()
                        .map(|n| n.to_string_lossy().to_string())
                        .unwrap_or_default()
                })
                .collect(),
            body_model: model.name().to_string(),
            keypoints: self.keypoints.iter().map(|f| f.id().to_string()).collect(),
            block_s: self.block_s,
            overlap_s: self.overlap_s,
            max_offset_s: self.max_offset_s,
            ground: format!("{:?}", self.ground),
            step2_margin_s: self.step2_margin_s,
            fit_hz: self.fit_hz,
            reference: ctx
                .reference_path
                .as_ref()
                .and_then(|p| p.file_name())
                .map(|n| n.to_string_lossy().to_string()),
        }
    }
}

/// What `run` did: the whole job, or (a `--shard`) the part only.
#[derive(Debug)]
pub enum RunOutcome {
    Done(Box<JobSummary>),
    /// A shard's part, to be merged (`aircap-gs merge`).
    Part {
        path: PathBuf,
        frames: usize,
        range_s: (f64, f64),
    },
    /// The shard holds no block: nothing to do.
    EmptyShard {
        blocks: usize,
    },
    /// `--detect-only`: the detector's boxes of the shard's blocks are in the cache.
    Detected {
        blocks: usize,
        computed: usize,
        cached: usize,
    },
}

/// The whole job (`aircap-gs fit`). A `--shard` run stops after its part (`part.bin`).
pub fn run(job: &FitJob) -> Result<RunOutcome, OfflineError> {
    let t_job = Instant::now();
    std::fs::create_dir_all(&job.out).map_err(|e| OfflineError::output(&job.out, e))?;
    let t = Instant::now();
    progress_lines::announce(job.progress_lines, "index");
    let Some(ctx) = open_session(job, None)? else {
        let ctx = open_session(
            &FitJob {
                shard: None,
                ..job.clone()
            },
            None,
        )?;
        let blocks = match ctx {
            Some(c) => job
                .grid(c.start)?
                .blocks_for(
                    c.index.mavs.iter().flat_map(|m| m.image_stamps.iter().copied()),
                    &c.range,
                )
                .len(),
            None => 0,
        };
        return Ok(RunOutcome::EmptyShard { blocks });
    };
    let index_s = t.elapsed().as_secs_f64();
    if job.detect_only {
        return detect_only(job, &ctx);
    }
    let mut part = fit_part(job, &ctx)?;
    part.stages
        .insert(0, StageTime::new("index", ctx.files, "files", index_s));
    let path = job.out.join(PART_FILE);
    write_part(&path, &part)?;
    if job.shard.is_some() {
        let frames = part.variants.first().map_or(0, |v| v.frames.len());
        let s = |t: Option<Timestamp>| t.map_or(0.0, |t| t.seconds_since(ctx.start));
        return Ok(RunOutcome::Part {
            path,
            frames,
            range_s: (s(part.range_start), s(part.range_end)),
        });
    }
    Ok(RunOutcome::Done(Box::new(finish(job, &ctx, part, t_job)?)))
}

/// A cluster's first pass: the detector on the range's (the shard's) blocks only, into the
/// block cache, so that the fit shards after it find Step 2's whole window cached.
fn detect_only(job: &FitJob, ctx: &SessionContext) -> Result<RunOutcome, OfflineError> {
    let files_m = ModelFiles::in_dir(&job.models_dir).map_err(|e| OfflineError::Models(e.to_string()))?;
    let cache_dir = job.cache_dir.clone().unwrap_or_else(|| job.session.join("cache"));
    let grid = job.grid(ctx.start)?;
    // Whole blocks: every block holding an image of the range, on every MAV.
    let blocks: BTreeSet<i64> = ctx
        .mavs
        .iter()
        .flat_map(|m| m.image_stamps.iter())
        .filter(|t| ctx.range.contains(**t))
        .map(|t| grid.index_of(*t))
        .collect();
    let (first, last) = match (blocks.first(), blocks.last()) {
        (Some(a), Some(b)) => (grid.block(*a).core.0, grid.block(*b).core.1.plus_nanos(-1)),
        _ => return Ok(RunOutcome::EmptyShard { blocks: 0 }),
    };
    let window = TimeRange {
        start: Some(first),
        end: Some(last),
    };
    let n: usize = ctx
        .mavs
        .iter()
        .map(|m| m.image_stamps.iter().filter(|t| window.contains(**t)).count())
        .sum();
    let pb = bar(job, n as u64, "detect");
    let det = detect_stage::run(
        &ctx.mavs,
        &ctx.calibrations,
        &window,
        &ctx.range,
        &grid,
        &cache_dir,
        &files_m,
        true,
        &pb,
    )?;
    pb.finish_and_clear();
    Ok(RunOutcome::Detected {
        blocks: blocks.len(),
        computed: det.computed,
        cached: det.cached,
    })
}

/// The part file every run writes into its folder.
pub const PART_FILE: &str = "part.bin";

fn write_part(path: &Path, part: &FitPart) -> Result<(), OfflineError> {
    // Whole or not at all: a part cut short by a crash must not look like a smaller part.
    let tmp = path.with_extension("bin.tmp");
    std::fs::write(&tmp, part.to_bytes()).map_err(|e| OfflineError::output(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| OfflineError::output(path, e))
}

/// Reads a part: a `part.bin` or a run's folder holding one.
pub fn read_part(path: &Path) -> Result<FitPart, OfflineError> {
    let file = if path.is_dir() {
        path.join(PART_FILE)
    } else {
        path.to_path_buf()
    };
    let bytes = std::fs::read(&file).map_err(|e| OfflineError::Session {
        path: file.clone(),
        reason: format!("cannot read the part: {e}"),
    })?;
    FitPart::from_bytes(&bytes).map_err(|reason| OfflineError::Session { path: file, reason })
}

/// Steps 2–3 over the context's range: the detector over Step 2's window, the fleet filter and
/// smoother, keypoints and the block fits for the range's blocks.
fn fit_part(job: &FitJob, ctx: &SessionContext) -> Result<FitPart, OfflineError> {
    let mut stages: Vec<StageTime> = Vec::new();
    let mut skipped = ctx.skipped.clone();
    let (mavs, calibrations, range) = (&ctx.mavs, &ctx.calibrations, &ctx.range);

    // --- Step 2a: the person detector on every frame of Step 2's window (block cache)
    let t = Instant::now();
    let files_m = ModelFiles::in_dir(&job.models_dir).map_err(|e| OfflineError::Models(e.to_string()))?;
    let cache_dir = job.cache_dir.clone().unwrap_or_else(|| job.session.join("cache"));
    let grid = job.grid(ctx.start)?;
    let n_window: usize = mavs.iter().map(|m| m.image_stamps.len()).sum();
    let pb = bar(job, n_window as u64, "detect");
    let det = detect_stage::run(
        mavs,
        calibrations,
        &ctx.step2_window,
        range,
        &grid,
        &cache_dir,
        &files_m,
        false,
        &pb,
    )?;
    pb.finish_and_clear();
    skipped.extend(det.skipped.iter().cloned());
    let (detected, no_pose, detector_name) = (det.detected, det.no_pose, det.detector);
    stages.push(StageTime::new(
        "detect",
        det.computed,
        "frames",
        t.elapsed().as_secs_f64(),
    ));

    // --- Step 2b: fleet filter + RTS smoother, ROIs, corrected extrinsics
    let t = Instant::now();
    progress_lines::announce(job.progress_lines, "smooth");
    let person = PersonModel::default();
    let mut step2 = refine(calibrations, &detected, &CdtParams::default(), &person, 2.0);
    stages.push(StageTime::new(
        "smooth",
        step2.images.len(),
        "frames",
        t.elapsed().as_secs_f64(),
    ));

    // --- the blocks to fit, and the images they need keypoints for
    let counts: Vec<usize> = mavs.iter().map(|m| m.image_stamps.len()).collect();
    let reference_camera = reference_camera(&counts).unwrap_or(0);
    let blocks = grid.blocks_for(mavs[reference_camera].image_stamps.iter().copied(), range);
    // Keypoints on the windows' frames and every image that may join them (within
    // `max_offset_s`), and whole `--fit-hz` slots at the edges: then a block's frames are the
    // same whichever range asked for it.
    let slot_s = job.fit_hz.map_or(0.0, |h| 1.0 / h);
    let margin_ns = ((job.max_offset_s + slot_s) * 1e9).ceil() as i64 + 1;
    let hull = TimeRange {
        start: blocks.first().map(|b| b.window.0.plus_nanos(-margin_ns)),
        end: blocks.last().map(|b| b.window.1.plus_nanos(margin_ns)),
    };
    let hull = if blocks.is_empty() { *range } else { hull };
    let in_hull: Vec<RefinedImage> = step2
        .images
        .iter()
        .filter(|i| hull.contains(i.stamp))
        .cloned()
        .collect();
    let images = frame_rate::select(&in_hull, reference_camera, ctx.start, job.fit_hz, job.max_offset_s);

    // --- 2D keypoints on the ROI crops (cached per frame and family)
    let t = Instant::now();
    let with_box: usize = images.iter().filter(|i| i.person_box.is_some()).count();
    let pb = bar(job, with_box as u64, "keypoints");
    let kp = keypoints_stage::run(&job.keypoints, mavs, &images, &hull, &cache_dir, &files_m, &pb)?;
    pb.finish_and_clear();
    skipped.extend(kp.skipped.iter().cloned());
    let (hits, misses) = (kp.hits, kp.computed);
    let keypoints = kp.keypoints;
    stages.push(StageTime::new(
        "keypoints",
        with_box * job.keypoints.len(),
        "crops",
        t.elapsed().as_secs_f64(),
    ));

    // --- Step 3: the fits, block by block
    let t = Instant::now();
    let model = job.body_model()?;
    let (prior, _training) = GaussianPosePrior::default_for_model(&model, &job.models_dir);
    let takeoff: Vec<f64> = mavs
        .iter()
        .filter_map(|m| m.takeoff_point_enu_m())
        .map(|p| p.z)
        .collect();
    let ground = match job.ground {
        Ground::None => None,
        Ground::Height(h) => Some(h),
        Ground::Takeoff { landing_gear_m } => (!takeoff.is_empty()).then(|| evaluate::mean(&takeoff) - landing_gear_m),
    };
    let base = FitConfig {
        ground_height_enu_m: ground,
        ..FitConfig::default()
    };
    let intrinsics: Vec<_> = calibrations.iter().map(|c| c.intrinsics).collect();
    let frames_of = |e: Extrinsics| -> Vec<FrameObservation> {
        let streams = camera_streams(&intrinsics, &images, &keypoints, e);
        frames(&streams, reference_camera, job.max_offset_s)
    };
    let n_frames = frames_of(Extrinsics::Step2Corrected)
        .iter()
        .filter(|f| range.contains(f.timestamp))
        .count();
    // A shard may hold only the take-off (nobody in view): an empty part, not a failed task.
    if n_frames == 0 && job.shard.is_none() {
        return Err(OfflineError::NothingToFit(format!(
            "no image has 2D keypoints ({} images, {} with a person box)",
            images.len(),
            with_box
        )));
    }
    let pb = bar(job, 1, "fit");
    pb.set_message(format!(
        "{n_frames} frames × {} variants in {} blocks",
        super::step3::VARIANTS.len(),
        blocks.len()
    ));
    pb.enable_steady_tick(std::time::Duration::from_millis(200));
    let fitted = fit_variants(&model, &prior, &base, calibrations.len(), &blocks, range, &frames_of);
    pb.finish_and_clear();
    stages.push(StageTime::new(
        "fit",
        n_frames * fitted.len(),
        "frame fits",
        t.elapsed().as_secs_f64(),
    ));
    step2.images.retain(|i| range.contains(i.stamp));
    Ok(FitPart {
        format: PART_FORMAT,
        settings: job.part_settings(ctx, &model),
        range_start: range.start,
        range_end: range.end,
        detector: detector_name,
        prior: prior.source.clone(),
        ground_height_m: ground,
        step2,
        variants: fitted
            .into_iter()
            .map(|(v, frames, fits)| PartVariant {
                name: v.name.to_string(),
                frames,
                fits,
            })
            .collect(),
        skipped,
        cache: (hits, misses),
        images_without_pose: no_pose,
        stages,
        merged_from: 1,
    })
}

/// `aircap-gs merge`: parts of one session (shards or ranges) → the outputs of one run. The
/// job's settings come from the parts; `job` gives the session, the output folder and the
/// output options.
pub fn merge(job: &FitJob, part_paths: &[PathBuf]) -> Result<JobSummary, OfflineError> {
    let t_job = Instant::now();
    std::fs::create_dir_all(&job.out).map_err(|e| OfflineError::output(&job.out, e))?;
    let parts = part_paths.iter().map(|p| read_part(p)).collect::<Result<Vec<_>, _>>()?;
    let merged = part::merge(parts).map_err(|e| OfflineError::Session {
        path: job.out.clone(),
        reason: format!("cannot merge: {e}"),
    })?;
    let st = &merged.settings;
    let keypoints = st
        .keypoints
        .iter()
        .map(|k| k.parse::<KeypointFamily>())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| OfflineError::Session {
            path: job.out.clone(),
            reason: format!("part settings: {e}"),
        })?;
    let start = Timestamp(st.session_start_ns);
    let rel = |t: Option<Timestamp>| t.map(|t| t.seconds_since(start).max(0.0));
    let job = FitJob {
        range: RelativeRange {
            start_s: rel(merged.range_start),
            end_s: rel(merged.range_end),
        },
        keypoints,
        block_s: st.block_s,
        overlap_s: st.overlap_s,
        max_offset_s: st.max_offset_s,
        step2_margin_s: st.step2_margin_s,
        fit_hz: st.fit_hz,
        shard: None,
        ..job.clone()
    };
    let ctx = open_session(&job, Some(merged.range()))?
        .ok_or_else(|| OfflineError::NothingToFit("the merged range holds no block".into()))?;
    let here = job.part_settings(&ctx, &job.body_model()?);
    if here.session_start_ns != st.session_start_ns || here.recordings != st.recordings {
        return Err(OfflineError::Session {
            path: job.session.clone(),
            reason: format!(
                "the parts were fitted from another session (recordings {:?}, start {} ns; here {:?}, start {} ns)",
                st.recordings, st.session_start_ns, here.recordings, here.session_start_ns
            ),
        });
    }
    if here.body_model != st.body_model {
        return Err(OfflineError::Session {
            path: job.out.clone(),
            reason: format!(
                "the parts were fitted with the body model {:?}, this merge loads {:?} (--body-model)",
                st.body_model, here.body_model
            ),
        });
    }
    write_part(&job.out.join(PART_FILE), &merged)?;
    finish(&job, &ctx, merged, t_job)
}

/// The outputs, the evaluation and the report from a (run's or merged) part.
fn finish(job: &FitJob, ctx: &SessionContext, part: FitPart, t_job: Instant) -> Result<JobSummary, OfflineError> {
    let mut stages = part.stages.clone();
    let mut skipped = part.skipped.clone();
    let (mavs, calibrations, range, start) = (&ctx.mavs, &ctx.calibrations, &ctx.range, ctx.start);
    let model = job.body_model()?;
    let intrinsics: Vec<_> = calibrations.iter().map(|c| c.intrinsics).collect();
    let fitted: Vec<VariantFit> = part
        .variants
        .into_iter()
        .filter_map(|v| {
            let variant = *super::step3::VARIANTS.iter().find(|x| x.name == v.name)?;
            Some((variant, v.frames, v.fits))
        })
        .collect();
    if fitted.is_empty() || fitted[0].1.is_empty() {
        return Err(OfflineError::NothingToFit(
            "no fitted frame: no image of the range has 2D keypoints".into(),
        ));
    }
    let n_frames = fitted[0].1.len();

    // --- outputs
    let t = Instant::now();
    progress_lines::announce(job.progress_lines, "write");
    let (main_variant, main_frames, main_fits) = &fitted[0];
    let mav_ids: Vec<u16> = mavs.iter().map(|m| m.mav.0).collect();
    let out_frames = frames_out(&model, start, main_frames, main_fits, &mav_ids);
    let npz = job.out.join("fit.npz");
    let json = job.out.join("fit.json");
    let bvh_path = job.out.join("motion.bvh");
    let good: Vec<TimedPose> = main_frames
        .iter()
        .zip(main_fits)
        .filter(|(_, f)| f.cost.is_finite())
        .map(|(o, f)| TimedPose {
            time_s: o.timestamp.seconds_since(start),
            pose: f.state.pose.clone(),
        })
        .collect();
    let shape = motion_shape(main_fits, model.num_shape());
    let bvh_frames = resample(&good, job.bvh_fps);
    std::fs::write(&bvh_path, write_bvh(&model, &shape, &bvh_frames, job.bvh_fps))
        .map_err(|e| OfflineError::output(&bvh_path, e))?;
    write_npz(&npz, &out_frames, calibrations.len(), &model, &bvh_frames, &shape)?;
    // The skinned body with the motion keyed at the fitted frames' own times (no resampling).
    // Not written when no frame fitted (the BVH then has no frames either).
    let glb_path = job.out.join("motion.glb");
    let glb_stats = if good.is_empty() {
        None
    } else {
        let (glb, stats) =
            super::glb::write_glb(&model, &shape, &good).map_err(|e| OfflineError::output(&glb_path, e))?;
        std::fs::write(&glb_path, glb).map_err(|e| OfflineError::output(&glb_path, e))?;
        Some(stats)
    };
    // Foxglove: the skeleton and the refined cameras in the recordings' frame and clock.
    let image_sources = result_image_sources(mavs, main_frames, main_fits);
    let result_mcap = super::result_mcap::write_result_mcap(
        &job.out.join("result.mcap"),
        &out_frames,
        model.parents(),
        &intrinsics,
        &image_sources,
        range,
    )?;
    skipped.extend(result_mcap.skipped.iter().cloned());
    write_json(
        &json,
        &serde_json::json!({
            "session": job.session.display().to_string(),
            "variant": main_variant.name,
            "session_start_ns": start.as_nanos(),
            "body_model": model.name(),
            "joint_names": model.joint_names(),
            "joint_parents": model.parents(),
            "mavs": mav_ids,
            // Each camera's intrinsics (index = `frames[].cameras[].camera`), to project the
            // fitted joints into its images without the recordings.
            "intrinsics": intrinsics,
            "frames": out_frames,
            // The BVH's own frames as joint positions (body-model frame, metres), to check any
            // BVH reader's forward kinematics against.
            "result_mcap": {
                "file": "result.mcap",
                "skeleton_messages": result_mcap.skeleton_messages,
                "transform_messages": result_mcap.transform_messages,
                "calibration_messages": result_mcap.calibration_messages,
                "image_messages": result_mcap.image_messages,
            },
            "glb": glb_stats.as_ref().map(|g| serde_json::json!({
                "file": "motion.glb",
                "vertices": g.vertices,
                "triangles": g.triangles,
                "joints": g.joints,
                "keyframes": g.keyframes,
                "truncated_influences": g.truncated_influences,
            })),
            "bvh": {
                "fps": job.bvh_fps,
                "time_s": bvh_frames.iter().map(|p| p.time_s).collect::<Vec<_>>(),
                "joints_m": bvh_frames
                    .iter()
                    .map(|p| model.joints(&p.pose, &shape).iter().map(|q| [q.x, q.y, q.z]).collect::<Vec<_>>())
                    .collect::<Vec<_>>(),
            },
        }),
    )?;
    stages.push(StageTime::new(
        "write",
        out_frames.len(),
        "frames",
        t.elapsed().as_secs_f64(),
    ));

    // --- overlays: the fitted skeleton over the cameras' frames (paper Fig. 3)
    let t = Instant::now();
    progress_lines::announce(job.progress_lines, "overlays");
    let (overlays, s) = write_overlays(
        &job.out.join("overlays"),
        &model,
        mavs,
        start,
        main_frames,
        main_fits,
        job.overlays,
        range,
    )?;
    skipped.extend(s);
    stages.push(StageTime::new(
        "overlays",
        overlays.len(),
        "images",
        t.elapsed().as_secs_f64(),
    ));
    let t = Instant::now();
    progress_lines::announce(job.progress_lines, "video");
    let (videos, s) = write_overlay_videos(&job.out, &model, mavs, main_frames, main_fits, job.video_s, range)?;
    skipped.extend(s);
    stages.push(StageTime::new(
        "video",
        videos.iter().map(|v| v.frames).sum(),
        "frames",
        t.elapsed().as_secs_f64(),
    ));

    // --- Step 4: evaluation and the report
    let t = Instant::now();
    progress_lines::announce(job.progress_lines, "evaluate");
    let mut report = Report::build(
        job,
        &ctx.index,
        mavs,
        start,
        range,
        &part.detector,
        &part.step2,
        &fitted,
        &model,
        ctx.reference.as_ref(),
        ctx.reference_path.as_deref(),
        &skipped,
        part.ground_height_m,
        &part.prior,
        part.cache,
        part.images_without_pose,
    );
    report.merged_from = part.merged_from;
    let report_path = job.out.join("report.md");
    stages.push(StageTime::new(
        "evaluate",
        n_frames,
        "frames",
        t.elapsed().as_secs_f64(),
    ));
    report.stages = stages;
    report.total_s = t_job.elapsed().as_secs_f64();
    write_report(&report_path, &job.out, &report, &model)?;
    write_json(&job.out.join("summary.json"), &report.summary_json())?;
    write_json(&job.out.join("evaluation.json"), &evaluation(&report, start))?;
    let text = report.summary_text(&job.out);
    Ok(JobSummary {
        out: job.out.clone(),
        report: report_path,
        bvh: bvh_path,
        npz,
        frames_fitted: n_frames,
        text,
        report_data: report,
    })
}

/// The images `result.mcap` carries: per camera, the views of the fitted frames.
fn result_image_sources(
    mavs: &[MavRecording],
    frames: &[FrameObservation],
    fits: &[FrameFit],
) -> Vec<super::result_mcap::ImageSource> {
    let mut stamps: BTreeMap<usize, BTreeSet<Timestamp>> = BTreeMap::new();
    for (f, fit) in frames.iter().zip(fits) {
        if fit.cost.is_finite() {
            for v in &f.views {
                stamps.entry(v.camera).or_default().insert(v.timestamp);
            }
        }
    }
    stamps
        .into_iter()
        .filter_map(|(camera, stamps)| {
            let m = mavs.get(camera)?;
            Some(super::result_mcap::ImageSource {
                camera,
                mav: m.mav.0,
                file: m.file.clone(),
                stamps,
            })
        })
        .collect()
}

/// The models directory the binaries use by default.
pub fn default_models_dir() -> PathBuf {
    aircap_perception::runtime::default_models_dir()
}

/// Whether `p` looks like a session folder (for CLI messages).
pub fn is_session_dir(p: &Path) -> bool {
    session_files(p).is_ok()
}

/// Range helper for callers that already have absolute times.
pub fn whole_session() -> TimeRange {
    TimeRange::ALL
}

#[cfg(test)]
mod tests {
    use super::Ground;

    #[test]
    fn ground_choices_parse_and_bad_ones_are_named() {
        assert_eq!("none".parse::<Ground>(), Ok(Ground::None));
        assert_eq!(
            "takeoff".parse::<Ground>(),
            Ok(Ground::Takeoff { landing_gear_m: 0.25 })
        );
        assert_eq!(
            "takeoff:0.4".parse::<Ground>(),
            Ok(Ground::Takeoff { landing_gear_m: 0.4 })
        );
        assert_eq!("-1.5".parse::<Ground>(), Ok(Ground::Height(-1.5)));
        for bad in ["flat", "NaN", "takeoff:-1", "takeoff:x", "inf"] {
            let e = bad.parse::<Ground>().unwrap_err();
            assert!(e.contains(bad.trim_start_matches("takeoff:")), "{bad}: {e}");
        }
    }
}
