//! File I/O for the after-the-flight tab: which sessions a recordings folder holds, a fitted
//! run's files (`fit.json`, `evaluation.json`) into a [`FitResult`], and one recorded camera
//! image at an exact time (for the skeleton overlay). Errors name the file.

use std::path::{Path, PathBuf};

use aircap_protocol::camera::Intrinsics;
use serde::Deserialize;

use super::model::fit_result::FitResult;
use crate::offline::evaluation_out::Evaluation;
use crate::offline::images::{DecodedImage, for_each_image};
use crate::offline::outputs::FrameOut;
use crate::offline::range::TimeRange;
use crate::offline::session::{index_recording, mav_from_file_name, session_files};

/// A recorded session: a folder with MAV recordings, and its fitted runs (sub-folders holding
/// a `fit.json`, e.g. `fit/` written by the GUI's *Fit*).
#[derive(Debug, Clone, PartialEq)]
pub struct SessionEntry {
    pub path: PathBuf,
    pub name: String,
    pub recordings: usize,
    pub runs: Vec<PathBuf>,
}

/// Sessions under `dir` (folders with `*.mcap` recordings), sorted by name.
pub fn list_sessions(dir: &Path) -> Result<Vec<SessionEntry>, String> {
    let rd = std::fs::read_dir(dir).map_err(|e| format!("reading {}: {e}", dir.display()))?;
    let mut out = Vec::new();
    for e in rd.filter_map(|e| e.ok()) {
        let path = e.path();
        if !path.is_dir() {
            continue;
        }
        let Ok((mavs, _)) = session_files(&path) else { continue };
        let mut runs: Vec<PathBuf> = std::fs::read_dir(&path)
            .map(|rd| {
                rd.filter_map(|e| e.ok())
                    .map(|e| e.path())
                    .filter(|p| p.join("fit.json").is_file())
                    .collect()
            })
            .unwrap_or_default();
        runs.sort();
        out.push(SessionEntry {
            name: path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            path,
            recordings: mavs.len(),
            runs,
        });
    }
    out.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(out)
}

/// The parts of `fit.json` the GUI uses (the BVH frames are skipped).
#[derive(Deserialize)]
struct FitFile {
    #[serde(default)]
    joint_names: Vec<String>,
    #[serde(default)]
    joint_parents: Option<Vec<Option<usize>>>,
    #[serde(default)]
    mavs: Vec<u16>,
    #[serde(default)]
    intrinsics: Option<Vec<Intrinsics>>,
    frames: Vec<FrameOut>,
}

/// Reads a run folder. Runs written before `fit.json` carried the skeleton's parents and the
/// intrinsics get the embedded body model's parents (same joint count) and the intrinsics
/// from the session's recordings (the run folder's parent).
pub fn load_run(run: &Path) -> Result<FitResult, String> {
    let fit_path = run.join("fit.json");
    let text = std::fs::read(&fit_path).map_err(|e| format!("reading {}: {e}", fit_path.display()))?;
    let f: FitFile = serde_json::from_slice(&text).map_err(|e| format!("{}: {e}", fit_path.display()))?;
    let parents = match f.joint_parents {
        Some(p) => p,
        None => {
            let m = aircap_body::BodyModel::embedded_default();
            let n = f.frames.first().map_or(0, |fr| fr.joints_enu_m.len());
            if m.num_joints() == n {
                m.parents().to_vec()
            } else {
                Vec::new()
            }
        }
    };
    let intrinsics = match f.intrinsics {
        Some(i) => i.into_iter().map(Some).collect(),
        None => recorded_intrinsics(run.parent().unwrap_or(run), &f.mavs),
    };
    let eval_path = run.join("evaluation.json");
    let evaluation = if eval_path.is_file() {
        let bytes = std::fs::read(&eval_path).map_err(|e| format!("reading {}: {e}", eval_path.display()))?;
        Some(serde_json::from_slice::<Evaluation>(&bytes).map_err(|e| format!("{}: {e}", eval_path.display()))?)
    } else {
        None
    };
    Ok(FitResult {
        run: run.display().to_string(),
        joint_names: f.joint_names,
        parents,
        mavs: f.mavs,
        intrinsics,
        frames: f.frames,
        evaluation,
    })
}

fn recording_of(session: &Path, mav: u16) -> Option<PathBuf> {
    let (files, _) = session_files(session).ok()?;
    files
        .into_iter()
        .find(|p| mav_from_file_name(p).is_some_and(|m| m.0 == mav))
}

fn recorded_intrinsics(session: &Path, mavs: &[u16]) -> Vec<Option<Intrinsics>> {
    mavs.iter()
        .map(|m| {
            let file = recording_of(session, *m)?;
            index_recording(&file, &TimeRange::ALL).ok()?.0.intrinsics
        })
        .collect()
}

/// The image `mav` recorded at exactly `stamp_ns` in `session`.
pub fn load_image(session: &Path, mav: u16, stamp_ns: i64) -> Result<DecodedImage, String> {
    let file =
        recording_of(session, mav).ok_or_else(|| format!("no recording of mav{mav} in {}", session.display()))?;
    let mut found = None;
    for_each_image(
        &file,
        &TimeRange::ALL,
        |t| t.as_nanos() == stamp_ns,
        |img| found = Some(img),
    )
    .map_err(|e| e.to_string())?;
    found.ok_or_else(|| format!("{}: no image at {stamp_ns} ns", file.display()))
}
