//! `report.md` (tables and PNG plots of the run) and the one-screen summary.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use aircap_body::BodyModel;
use aircap_protocol::Timestamp;

use crate::fit::eval::plots::{plot_error_over_time, plot_root_boxplots};
use crate::fit::eval::table::text_table;
use crate::fit::eval::{FrameErrors, SequenceSummary, summarize};
use crate::fit::{FrameFit, FrameObservation};

use super::error::OfflineError;
use super::evaluate::{self, TrackErrors};
use super::job::FitJob;
use super::mcap_stream::Skipped;
use super::range::TimeRange;
use super::reference::Reference;
use super::session::{MavRecording, SessionIndex};
use super::step2::Step2Result;
use super::step3::Variant;

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StageTime {
    pub stage: String,
    pub items: usize,
    pub unit: String,
    pub seconds: f64,
}

impl StageTime {
    pub fn new(stage: &str, items: usize, unit: &str, seconds: f64) -> Self {
        StageTime {
            stage: stage.to_string(),
            items,
            unit: unit.to_string(),
            seconds,
        }
    }
    pub fn per_s(&self) -> f64 {
        self.items as f64 / self.seconds.max(1e-9)
    }
}

/// Per MAV: what was recorded, what the job could use, and (hil) what was rendered.
#[derive(Debug, Clone)]
pub struct MavRow {
    pub mav: u16,
    pub file: String,
    pub span_s: f64,
    pub images: usize,
    pub images_per_s: f64,
    pub with_box: usize,
    pub with_keypoints: usize,
    /// Shutters simulated and frames rendered over the recording's span (reference only).
    pub shutters: Option<u64>,
    pub rendered: Option<u64>,
}

#[derive(Debug, Clone)]
pub struct VariantRow {
    pub name: &'static str,
    pub frames: usize,
    /// Mean root error with the fleet's common self-localisation error removed (hil only).
    pub root_less_shift_m: Option<f64>,
    pub summary: Option<SequenceSummary>,
    pub errors: Vec<FrameErrors>,
    /// The frame time of each entry of `errors`.
    pub error_stamps: Vec<Timestamp>,
}

#[derive(Debug, Clone)]
pub struct Report {
    pub session: PathBuf,
    pub range: String,
    pub detector: String,
    /// The 2D keypoint families that ran.
    pub keypoint_families: Vec<String>,
    pub prior: String,
    pub ground_height_m: Option<f64>,
    pub mavs: Vec<MavRow>,
    pub reference: Option<String>,
    pub reference_mismatch_m: Option<f64>,
    pub step1: Option<TrackErrors>,
    pub step2_forward: Option<TrackErrors>,
    pub step2_smoothed: Option<TrackErrors>,
    /// Step 2 smoothed against the truth moved by the fleet's common GPS error.
    pub step2_less_shift: Option<TrackErrors>,
    /// Mean norm of the fleet's common GPS error over the images (hil only).
    pub fleet_shift_mean_m: Option<f64>,
    pub step2_counts: (usize, usize, usize),
    pub variants: Vec<VariantRow>,
    pub skipped: Vec<String>,
    pub cache: (usize, usize),
    pub images_without_pose: usize,
    pub stages: Vec<StageTime>,
    pub total_s: f64,
    /// Parts merged into this run (1: a single run); their stage times are summed.
    pub merged_from: usize,
    /// How the fit ran: blocks, overlap, frame rate, Step 2's window.
    pub fitting: String,
}

fn rel(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default()
}

impl Report {
    #[allow(clippy::too_many_arguments)]
    pub fn build(
        job: &FitJob,
        _index: &SessionIndex,
        mavs: &[MavRecording],
        start: Timestamp,
        range: &TimeRange,
        detector: &str,
        step2: &Step2Result,
        fitted: &[(Variant, Vec<FrameObservation>, Vec<FrameFit>)],
        model: &BodyModel,
        reference: Option<&Reference>,
        reference_path: Option<&Path>,
        skipped: &[Skipped],
        ground_height_m: Option<f64>,
        prior: &str,
        cache: (usize, usize),
        images_without_pose: usize,
    ) -> Report {
        let _ = start;
        let mav_rows = mavs
            .iter()
            .enumerate()
            .map(|(mi, m)| {
                let (a, b) = (
                    range.start.map_or(m.first, |s| m.first.map(|f| f.max(s))),
                    range.end.map_or(m.last, |e| m.last.map(|l| l.min(e))),
                );
                let span_s = match (a, b) {
                    (Some(a), Some(b)) => b.seconds_since(a).max(0.0),
                    _ => 0.0,
                };
                let counts = match (reference, a, b) {
                    (Some(r), Some(a), Some(b)) => Some(r.captures_between(m.mav, a, b)),
                    _ => None,
                };
                let with_box = step2
                    .images
                    .iter()
                    .filter(|i| i.mav_index == mi && i.person_box.is_some())
                    .count();
                let with_keypoints = fitted
                    .first()
                    .map(|(_, frames, _)| {
                        let mut s: Vec<i64> = frames
                            .iter()
                            .flat_map(|f| &f.views)
                            .filter(|v| v.camera == mi)
                            .map(|v| v.timestamp.as_nanos())
                            .collect();
                        s.sort();
                        s.dedup();
                        s.len()
                    })
                    .unwrap_or(0);
                // The index covers Step 2's window (by default the whole session).
                let in_range = m.image_stamps.iter().filter(|t| range.contains(**t)).count();
                MavRow {
                    mav: m.mav.0,
                    file: rel(&m.file),
                    span_s,
                    images: in_range,
                    images_per_s: in_range as f64 / span_s.max(1e-9),
                    with_box,
                    with_keypoints,
                    shutters: counts.map(|c| c.shutters).filter(|&s| s > 0),
                    rendered: counts
                        .map(|c| c.rendered)
                        .filter(|_| counts.is_some_and(|c| c.shutters > 0)),
                }
            })
            .collect();
        let online: Vec<_> = mavs.iter().flat_map(|m| m.online_estimates.iter().cloned()).collect();
        let (step1, f2, s2) = match reference {
            Some(r) => {
                let (f, s) = evaluate::step2_errors(&step2.images, r);
                (Some(evaluate::online_errors(&online, r)), Some(f), Some(s))
            }
            None => (None, None, None),
        };
        let step2_less_shift = reference
            .map(|r| evaluate::step2_errors_less_shift(&step2.images, r, mavs))
            .filter(|t| !t.errors_m.is_empty());
        let fleet_shift_mean_m = reference.and_then(|r| {
            let v: Vec<f64> = step2
                .images
                .iter()
                .filter_map(|im| evaluate::fleet_shift_enu_m(r, mavs, im.stamp).map(|d| d.norm()))
                .collect();
            (!v.is_empty()).then(|| evaluate::mean(&v))
        });
        let variants = fitted
            .iter()
            .map(|(v, frames, fits)| {
                let times: Vec<Timestamp> = frames.iter().map(|f| f.timestamp).collect();
                let (error_stamps, errors): (Vec<Timestamp>, Vec<FrameErrors>) = match reference {
                    Some(r) => evaluate::fit_errors(model, &times, fits, r).into_iter().unzip(),
                    None => (Vec::new(), Vec::new()),
                };
                let less_shift = reference
                    .map(|r| evaluate::fit_root_errors_less_shift(model, &times, fits, r, mavs))
                    .unwrap_or_default();
                VariantRow {
                    name: v.name,
                    frames: frames.len(),
                    root_less_shift_m: (!less_shift.is_empty()).then(|| evaluate::mean(&less_shift)),
                    summary: (!errors.is_empty()).then(|| summarize(&errors)),
                    errors,
                    error_stamps,
                }
            })
            .collect();
        Report {
            session: job.session.clone(),
            range: job.range.to_string(),
            detector: detector.to_string(),
            keypoint_families: job.keypoints.iter().map(|f| f.label().to_string()).collect(),
            prior: prior.to_string(),
            ground_height_m,
            mavs: mav_rows,
            reference: reference_path.map(|p| p.display().to_string()),
            reference_mismatch_m: reference.and_then(|r| evaluate::reference_model_mismatch_m(model, r)),
            step1,
            step2_forward: f2,
            step2_smoothed: s2,
            step2_less_shift,
            fleet_shift_mean_m,
            step2_counts: (step2.measurements, step2.accepted, step2.gated),
            variants,
            skipped: skipped.iter().map(|s| s.to_string()).collect(),
            cache,
            images_without_pose,
            stages: Vec::new(),
            total_s: 0.0,
            merged_from: 1,
            fitting: format!(
                "blocks of {} s (overlap {} s), {}, Step 2 over {}",
                job.block_s,
                job.overlap_s,
                job.fit_hz
                    .map_or("every reference-camera image".to_string(), |h| format!("{h} frames/s")),
                job.step2_margin_s
                    .map_or("the whole session".to_string(), |m| format!("the range ± {m} s"))
            ),
        }
    }

    /// The accuracy table (markdown).
    pub fn accuracy_table(&self) -> String {
        let mut s = String::from(
            "| method | frames | evaluated | MPJPE m | PA-MPJPE m | root mean m | root median m | root vert m | root less fleet GPS error m |\n|---|---|---|---|---|---|---|---|---|\n",
        );
        for v in &self.variants {
            match &v.summary {
                Some(m) => {
                    let _ = writeln!(
                        s,
                        "| {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {} |",
                        v.name,
                        v.frames,
                        m.frames,
                        m.mpjpe_mean_m,
                        m.pa_mpjpe_mean_m,
                        m.root_error_mean_m,
                        m.root_error_median_m,
                        m.root_error_vertical_mean_m,
                        v.root_less_shift_m.map_or_else(|| "–".into(), |x| format!("{x:.3}"))
                    );
                }
                None => {
                    let _ = writeln!(s, "| {} | {} | 0 | – | – | – | – | – | – |", v.name, v.frames);
                }
            }
        }
        s
    }

    pub fn track_table(&self) -> String {
        let mut s = String::from(
            "| track | points | mean root error m | median m | horizontal mean m |\n|---|---|---|---|---|\n",
        );
        for (name, t) in [
            ("Step 1: online estimates (as recorded)", &self.step1),
            ("Step 2: offline forward filter", &self.step2_forward),
            ("Step 2: offline RTS-smoothed", &self.step2_smoothed),
            (
                "Step 2 smoothed, less the fleet's common GPS error",
                &self.step2_less_shift,
            ),
        ] {
            if let Some(t) = t {
                let _ = writeln!(
                    s,
                    "| {name} | {} | {:.3} | {:.3} | {:.3} |",
                    t.errors_m.len(),
                    t.mean_m(),
                    t.median_m(),
                    evaluate::mean(&t.horizontal_m)
                );
            }
        }
        s
    }

    pub fn frames_table(&self) -> String {
        let mut s = String::from(
            "| MAV | file | span s | images recorded | images/s | shutters (hil) | rendered (hil) | recorded / rendered | with person box | in fitted frames |\n|---|---|---|---|---|---|---|---|---|---|\n",
        );
        for m in &self.mavs {
            let pct = m
                .rendered
                .filter(|&r| r > 0)
                .map(|r| format!("{:.0} %", 100.0 * m.images as f64 / r as f64))
                .unwrap_or_else(|| "–".into());
            let opt = |v: Option<u64>| v.map(|v| v.to_string()).unwrap_or_else(|| "–".into());
            let _ = writeln!(
                s,
                "| {} | {} | {:.1} | {} | {:.1} | {} | {} | {} | {} | {} |",
                m.mav,
                m.file,
                m.span_s,
                m.images,
                m.images_per_s,
                opt(m.shutters),
                opt(m.rendered),
                pct,
                m.with_box,
                m.with_keypoints
            );
        }
        s
    }

    pub fn stages_table(&self) -> String {
        let mut s = String::from("| stage | items | seconds | items/s |\n|---|---|---|---|\n");
        for st in &self.stages {
            let _ = writeln!(
                s,
                "| {} | {} {} | {:.2} | {:.1} |",
                st.stage,
                st.items,
                st.unit,
                st.seconds,
                st.per_s()
            );
        }
        let _ = writeln!(s, "| total | | {:.2} | |", self.total_s);
        if self.merged_from > 1 {
            let _ = writeln!(
                s,
                "\nMerged from {} parts (`aircap-gs merge`): the index to fit stages are the parts' summed times (CPU time of the whole job), the rest the merge's own.",
                self.merged_from
            );
        }
        s
    }

    /// The key numbers as JSON (`summary.json`), for scripts and tests.
    pub fn summary_json(&self) -> serde_json::Value {
        let track = |t: &Option<TrackErrors>| {
            t.as_ref().map(
                |t| serde_json::json!({"points": t.errors_m.len(), "mean_m": t.mean_m(), "median_m": t.median_m()}),
            )
        };
        serde_json::json!({
            "mavs": self.mavs.iter().map(|m| serde_json::json!({
                "mav": m.mav, "images": m.images, "span_s": m.span_s, "images_per_s": m.images_per_s,
                "shutters": m.shutters, "rendered": m.rendered, "with_box": m.with_box,
                "in_fitted_frames": m.with_keypoints,
            })).collect::<Vec<_>>(),
            "step1_online": track(&self.step1),
            "step2_forward": track(&self.step2_forward),
            "step2_smoothed": track(&self.step2_smoothed),
            "step2_less_fleet_shift": track(&self.step2_less_shift),
            "fleet_shift_mean_m": self.fleet_shift_mean_m,
            "variants": self.variants.iter().map(|v| serde_json::json!({
                "name": v.name, "frames": v.frames,
                "evaluated": v.summary.as_ref().map(|m| m.frames),
                "mpjpe_m": v.summary.as_ref().map(|m| m.mpjpe_mean_m),
                "pa_mpjpe_m": v.summary.as_ref().map(|m| m.pa_mpjpe_mean_m),
                "root_mean_m": v.summary.as_ref().map(|m| m.root_error_mean_m),
                "root_vertical_m": v.summary.as_ref().map(|m| m.root_error_vertical_mean_m),
                "root_less_fleet_shift_m": v.root_less_shift_m,
            })).collect::<Vec<_>>(),
            "stages": self.stages.iter().map(|s| serde_json::json!({
                "stage": s.stage, "items": s.items, "unit": s.unit, "seconds": s.seconds, "per_s": s.per_s(),
            })).collect::<Vec<_>>(),
            "total_s": self.total_s,
            "merged_from": self.merged_from,
            "fitting": self.fitting,
            "skipped": self.skipped,
            "keypoint_cache": {"hits": self.cache.0, "computed": self.cache.1},
            "keypoint_families": self.keypoint_families,
            "ground_height_m": self.ground_height_m,
        })
    }

    /// The one-screen summary printed at the end of a run.
    pub fn summary_text(&self, out: &Path) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "aircap-gs fit: {} ({} MAVs), range {}",
            self.session.display(),
            self.mavs.len(),
            self.range
        );
        for m in &self.mavs {
            let r = m
                .rendered
                .map(|r| {
                    format!(
                        ", rendered {r} ({:.0} % recorded)",
                        100.0 * m.images as f64 / r.max(1) as f64
                    )
                })
                .unwrap_or_default();
            let _ = writeln!(
                s,
                "  mav{}: {} images in {:.1} s ({:.1}/s){r}, {} with a person box",
                m.mav, m.images, m.span_s, m.images_per_s, m.with_box
            );
        }
        if let (Some(a), Some(b)) = (&self.step1, &self.step2_smoothed) {
            let _ = writeln!(
                s,
                "  root error: Step 1 (online) {:.3} m, Step 2 (offline, smoothed) {:.3} m",
                a.mean_m(),
                b.mean_m()
            );
        }
        for v in &self.variants {
            if let Some(m) = &v.summary {
                let _ = writeln!(
                    s,
                    "  {:<16} {:>4} frames: MPJPE {:.3} m, PA-MPJPE {:.3} m, root {:.3} m",
                    v.name, m.frames, m.mpjpe_mean_m, m.pa_mpjpe_mean_m, m.root_error_mean_m
                );
            } else {
                let _ = writeln!(s, "  {:<16} {:>4} frames (no reference)", v.name, v.frames);
            }
        }
        if !self.skipped.is_empty() {
            let _ = writeln!(s, "  skipped: {} item(s), see the report", self.skipped.len());
        }
        let _ = writeln!(s, "  {:.1} s; report {}", self.total_s, out.join("report.md").display());
        let _ = writeln!(
            s,
            "  BVH {}, glTF {}, Foxglove {}, data {}",
            out.join("motion.bvh").display(),
            out.join("motion.glb").display(),
            out.join("result.mcap").display(),
            out.join("fit.npz").display()
        );
        s
    }
}

/// Writes `report.md` and its plots into `out`.
pub fn write_report(path: &Path, out: &Path, r: &Report, _model: &BodyModel) -> Result<(), OfflineError> {
    let mut s = String::new();
    let _ = writeln!(s, "# aircap-gs fit report\n");
    let _ = writeln!(s, "- session: `{}`, range `{}`", r.session.display(), r.range);
    let _ = writeln!(s, "- fitted in {}", r.fitting);
    let _ = writeln!(
        s,
        "- person detector: {}; 2D keypoints: {}",
        r.detector,
        r.keypoint_families.join(" + ")
    );
    let _ = writeln!(s, "- pose prior: {}", r.prior);
    let _ = writeln!(
        s,
        "- ground height (ENU up): {}",
        r.ground_height_m
            .map(|g| format!("{g:.3} m (--ground)"))
            .unwrap_or_else(|| "none (no ground term; see --ground)".into())
    );
    let _ = writeln!(
        s,
        "- reference: {}",
        r.reference.clone().unwrap_or_else(|| "none (no evaluation)".into())
    );
    if let Some(m) = r.reference_mismatch_m {
        let _ = writeln!(
            s,
            "- reference vs fitted body model at the reference pose: max joint distance {m:.4} m"
        );
    }
    let _ = writeln!(s, "- keypoint cache: {} hits, {} computed", r.cache.0, r.cache.1);
    let _ = writeln!(
        s,
        "- images without a self-pose (not used): {}\n",
        r.images_without_pose
    );
    let _ = writeln!(s, "## Frames per MAV\n\n{}", r.frames_table());
    let (m, a, g) = r.step2_counts;
    let _ = writeln!(
        s,
        "## Person track: Step 1 vs Step 2\n\n{m} box measurements, {a} accepted, {g} gated.\n\n{}",
        r.track_table()
    );
    if let Some(d) = r.fleet_shift_mean_m {
        let _ = writeln!(
            s,
            "The fleet's common GPS error (the mean of all MAVs' believed − true positions) averaged \
             {d:.3} m. No image can show it — moving every camera and the person together changes no \
             pixel — so the rows and the column \"less the fleet's common GPS error\" show what the \
             method itself leaves.\n"
        );
    }
    let _ = writeln!(
        s,
        "## Body fit (Step 3) against the reference (Step 4)\n\n{}",
        r.accuracy_table()
    );
    let with: Vec<(&str, &SequenceSummary)> = r
        .variants
        .iter()
        .filter_map(|v| v.summary.as_ref().map(|m| (v.name, m)))
        .collect();
    if !with.is_empty() {
        let _ = writeln!(
            s,
            "Per joint (e_jp: position error with global position and rotation zeroed; e_ja: joint angle error):\n\n```\n{}```\n",
            text_table(&with)
        );
        let methods: Vec<(&str, &[FrameErrors])> = r
            .variants
            .iter()
            .filter(|v| !v.errors.is_empty())
            .map(|v| (v.name, v.errors.as_slice()))
            .collect();
        let p1 = out.join("error-over-time.png");
        let p2 = out.join("root-error.png");
        match plot_error_over_time(&p1, &methods) {
            Ok(()) => {
                let _ = writeln!(s, "![MPJPE over time](error-over-time.png)\n");
            }
            Err(e) => {
                let _ = writeln!(s, "(plot not drawn: {e})\n");
            }
        }
        match plot_root_boxplots(&p2, &methods) {
            Ok(()) => {
                let _ = writeln!(s, "![Root error](root-error.png)\n");
            }
            Err(e) => {
                let _ = writeln!(s, "(plot not drawn: {e})\n");
            }
        }
    }
    let _ = writeln!(s, "## Throughput\n\n{}", r.stages_table());
    let _ = writeln!(s, "## Outputs\n");
    for f in [
        "fit.npz",
        "fit.json",
        "motion.bvh",
        "motion.glb",
        "result.mcap",
        "error-over-time.png",
        "root-error.png",
    ] {
        if let Ok(md) = std::fs::metadata(out.join(f)) {
            let _ = writeln!(s, "- `{f}`: {} bytes", md.len());
        }
    }
    let mut overlays: Vec<String> = std::fs::read_dir(out.join("overlays"))
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.ends_with(".png"))
                .collect()
        })
        .unwrap_or_default();
    overlays.sort();
    if let Some(first) = overlays.first() {
        let _ = writeln!(
            s,
            "- `overlays/`: {} images (fitted skeleton red, BlazePose keypoints cyan, MoveNet yellow)\n\n![overlay](overlays/{first})",
            overlays.len()
        );
    }
    let mut videos: Vec<(String, u64)> = std::fs::read_dir(out)
        .map(|d| {
            d.filter_map(|e| e.ok())
                .filter_map(|e| {
                    let n = e.file_name().to_string_lossy().into_owned();
                    let bytes = e.metadata().ok()?.len();
                    (n.starts_with("overlay_mav") && n.ends_with(".gif")).then_some((n, bytes))
                })
                .collect()
        })
        .unwrap_or_default();
    videos.sort();
    for (n, bytes) in &videos {
        let _ = writeln!(s, "- `{n}`: {bytes} bytes (overlay video, animated GIF)");
    }
    if let Some((first, _)) = videos.first() {
        let _ = writeln!(s, "\n![overlay video]({first})");
    }
    let _ = writeln!(s, "\n## Skipped input\n");
    if r.skipped.is_empty() {
        let _ = writeln!(s, "Nothing.");
    }
    for k in &r.skipped {
        let _ = writeln!(s, "- {k}");
    }
    std::fs::write(path, s).map_err(|e| OfflineError::output(path, e))
}
