//! `aircap-gs fit`: the whole offline job, stage by stage, with a progress bar per stage and
//! the time of each (throughput in the report). The stages are the pure cores in the sibling
//! modules; this file only moves data between them, the files and the models.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::time::Instant;

use aircap_body::{BodyModel, Shape};
use aircap_perception::cdt::CdtParams;
use aircap_perception::projection::PersonModel;
use aircap_perception::{CropRect, DetectorConfig, OnnxDetector, RgbImage};
use aircap_protocol::{CameraCalibration, Timestamp};
use indicatif::{ProgressBar, ProgressStyle};

use crate::fit::prior::GaussianPosePrior;
use crate::fit::{FitConfig, FrameFit, FrameObservation};
use crate::keypoints2d::ModelFiles;

use super::bvh::{TimedPose, resample, write_bvh};
use super::error::OfflineError;
use super::evaluate;
use super::evaluation_out::evaluation;
use super::images::for_each_image;
use super::keypoints_stage::{self, KeypointFamily};
use super::mcap_stream::for_each_message;
use super::outputs::{frames_out, write_json, write_npz};
use super::overlay_images::write_overlays;
use super::overlay_video::write_overlay_videos;
use super::poses::camera_pose_at;
use super::progress_lines;
use super::range::{RelativeRange, TimeRange};
use super::reference::Reference;
use super::report::{Report, StageTime, write_report};
use super::session::{MavRecording, index_session, session_files};
use super::step2::{DetectedImage, refine};
use super::step3::{Extrinsics, camera_streams, fit_variants, frames};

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
}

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

pub fn run(job: &FitJob) -> Result<JobSummary, OfflineError> {
    let t_job = Instant::now();
    let mut stages: Vec<StageTime> = Vec::new();
    std::fs::create_dir_all(&job.out).map_err(|e| OfflineError::output(&job.out, e))?;

    // --- index
    let t = Instant::now();
    progress_lines::announce(job.progress_lines, "index");
    let (files, refs) = session_files(&job.session)?;
    let start = session_start(&files).ok_or_else(|| OfflineError::Session {
        path: job.session.clone(),
        reason: "no MAV recording holds a readable message".into(),
    })?;
    let range = job.range.resolve(start);
    let index = index_session(&job.session, &range)?;
    let n_images: usize = index.mavs.iter().map(|m| m.image_stamps.len()).sum();
    if n_images == 0 {
        let (a, b) = index.span().unwrap_or((start, start));
        return Err(OfflineError::Range {
            range: job.range.to_string(),
            reason: format!(
                "no images in it; the session's recordings span 0..{:.1} s",
                b.seconds_since(a).max(0.0)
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
    stages.push(StageTime::new("index", files.len(), "files", t.elapsed().as_secs_f64()));

    // --- Step 2a: the person detector on every frame
    let t = Instant::now();
    let files_m = ModelFiles::in_dir(&job.models_dir).map_err(|e| OfflineError::Models(e.to_string()))?;
    let mut detector = OnnxDetector::load(
        &files_m.ssd,
        &files_m.ort_library,
        DetectorConfig {
            intra_threads: 2,
            ..DetectorConfig::default()
        },
    )
    .map_err(|e| OfflineError::Models(e.to_string()))?;
    let detector_name = detector.description().name.clone();
    let pb = bar(job, n_images as u64, "detect");
    let mut detected: Vec<DetectedImage> = Vec::new();
    let mut no_pose = 0usize;
    for (mi, m) in mavs.iter().enumerate() {
        let mount = calibrations[mi].mount;
        let s = for_each_image(
            &m.file,
            &range,
            |_| true,
            |img| {
                pb.inc(1);
                let Some((pose, cov)) = camera_pose_at(&m.states, &mount, img.stamp) else {
                    no_pose += 1;
                    return;
                };
                let boxes = RgbImage::new(img.width_px, img.height_px, &img.rgb)
                    .ok()
                    .and_then(|rgb| {
                        detector
                            .detect_rgb(&rgb, CropRect::full(img.width_px, img.height_px))
                            .ok()
                    })
                    .unwrap_or_default();
                detected.push(DetectedImage {
                    mav_index: mi,
                    stamp: img.stamp,
                    believed_pose: pose,
                    antenna_cov_m2: cov,
                    boxes,
                });
            },
        )?;
        skipped.extend(s);
    }
    pb.finish_and_clear();
    stages.push(StageTime::new(
        "detect",
        detected.len(),
        "frames",
        t.elapsed().as_secs_f64(),
    ));

    // --- Step 2b: fleet filter + RTS smoother, ROIs, corrected extrinsics
    let t = Instant::now();
    progress_lines::announce(job.progress_lines, "smooth");
    let person = PersonModel::default();
    let step2 = refine(&calibrations, &detected, &CdtParams::default(), &person, 2.0);
    stages.push(StageTime::new(
        "smooth",
        step2.images.len(),
        "frames",
        t.elapsed().as_secs_f64(),
    ));

    // --- 2D keypoints on the ROI crops (cached per frame and family)
    let t = Instant::now();
    let cache_dir = job.cache_dir.clone().unwrap_or_else(|| job.session.join("cache"));
    let with_box: usize = step2.images.iter().filter(|i| i.person_box.is_some()).count();
    let pb = bar(job, with_box as u64, "keypoints");
    let kp = keypoints_stage::run(&job.keypoints, &mavs, &step2.images, &range, &cache_dir, &files_m, &pb)?;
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

    // --- Step 3: fits
    let t = Instant::now();
    let model = match &job.body_model {
        Some(p) => BodyModel::load_smpl_npz(p).map_err(|e| OfflineError::Models(format!("{}: {e}", p.display())))?,
        None => BodyModel::embedded_default(),
    };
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
        let streams = camera_streams(&intrinsics, &step2.images, &keypoints, e);
        frames(&streams, job.max_offset_s)
    };
    let n_frames = frames_of(Extrinsics::Step2Corrected).len();
    if n_frames == 0 {
        return Err(OfflineError::NothingToFit(format!(
            "no image has 2D keypoints ({} images, {} with a person box)",
            step2.images.len(),
            with_box
        )));
    }
    let pb = bar(job, 1, "fit");
    pb.set_message(format!("{n_frames} frames × {} variants", super::step3::VARIANTS.len()));
    pb.enable_steady_tick(std::time::Duration::from_millis(200));
    let fitted = fit_variants(&model, &prior, &base, calibrations.len(), &frames_of);
    pb.finish_and_clear();
    let fit_s = t.elapsed().as_secs_f64();
    stages.push(StageTime::new("fit", n_frames * fitted.len(), "frame fits", fit_s));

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
    let shape = main_fits
        .iter()
        .rev()
        .find(|f| f.cost.is_finite())
        .map(|f| f.state.shape.clone())
        .unwrap_or_else(|| Shape::zeros(model.num_shape()));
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
    let image_sources = result_image_sources(&mavs, main_frames, main_fits);
    let result_mcap = super::result_mcap::write_result_mcap(
        &job.out.join("result.mcap"),
        &out_frames,
        model.parents(),
        &intrinsics,
        &image_sources,
        &range,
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
        &mavs,
        start,
        main_frames,
        main_fits,
        job.overlays,
        &range,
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
    let (videos, s) = write_overlay_videos(&job.out, &model, &mavs, main_frames, main_fits, job.video_s, &range)?;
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
        &index,
        &mavs,
        start,
        &range,
        &detector_name,
        &step2,
        &fitted,
        &model,
        reference.as_ref(),
        reference_path.as_deref(),
        &skipped,
        ground,
        &prior.source,
        (hits, misses),
        no_pose,
    );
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
