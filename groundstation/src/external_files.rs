//! The file-system shell of the fit's external inputs (`fit::external` is the pure part:
//! parsing and formatting): read a calibration file and a keypoint directory, write both.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use aircap_body::keypoints::KeypointLayout;

use crate::fit::external::*;
use crate::fit::observation::{Detection, FrameObservation};

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ExternalError + '_ {
    move |source| ExternalError::Io {
        path: path.to_path_buf(),
        source,
    }
}

pub fn read_calibration(path: &Path) -> Result<Vec<CameraSetup>, ExternalError> {
    let text = std::fs::read_to_string(path).map_err(io(path))?;
    parse_calibration(&text, &path.display().to_string())
}

fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>, ExternalError> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io(dir))?
        .map(|e| e.map(|e| e.path()).map_err(io(dir)))
        .collect::<Result<_, _>>()?;
    v.sort();
    Ok(v)
}

/// Reads `dir/<camera>/<layout>/<frame>.json` for every calibrated camera (a camera without a
/// directory contributes no views).
pub fn read_keypoints_dir(
    dir: &Path,
    cameras: &[CameraSetup],
    fps: f64,
) -> Result<Vec<FrameObservation>, ExternalError> {
    let mut by_frame: BTreeMap<u64, BTreeMap<usize, Vec<Detection>>> = BTreeMap::new();
    for (c, cam) in cameras.iter().enumerate() {
        let cam_dir = dir.join(&cam.name);
        if !cam_dir.is_dir() {
            continue;
        }
        for layout_dir in sorted_entries(&cam_dir)?.into_iter().filter(|p| p.is_dir()) {
            let layout = layout_dir
                .file_name()
                .and_then(|n| n.to_str())
                .and_then(KeypointLayout::from_id)
                .ok_or_else(|| ExternalError::UnknownLayout(layout_dir.clone()))?;
            for file in sorted_entries(&layout_dir)? {
                if file.extension().and_then(|e| e.to_str()) != Some("json") {
                    continue;
                }
                let f = frame_index(&file).ok_or_else(|| ExternalError::NoFrameIndex(file.clone()))?;
                let text = std::fs::read_to_string(&file).map_err(io(&file))?;
                let det = parse_openpose(&text, layout, &file.display().to_string())?;
                let slot = by_frame.entry(f).or_default().entry(c).or_default();
                slot.extend(det);
            }
        }
    }
    if by_frame.is_empty() {
        return Err(ExternalError::NoFrames(dir.to_path_buf()));
    }
    Ok(assemble_frames(cameras, &by_frame, fps))
}

/// Writes the calibration of `cameras` to `calibration` and the frames' detections under
/// `keypoints_dir` in the layout `read_keypoints_dir` reads (frame `k` of the slice as `k`).
pub fn write_inputs(
    calibration: &Path,
    keypoints_dir: &Path,
    cameras: &[CameraSetup],
    frames: &[FrameObservation],
) -> Result<(), ExternalError> {
    std::fs::write(calibration, format_calibration(cameras)).map_err(io(calibration))?;
    for (f, obs) in frames.iter().enumerate() {
        for view in &obs.views {
            let Some(cam) = cameras.get(view.camera) else { continue };
            for det in &view.detections {
                let d = keypoints_dir.join(&cam.name).join(det.layout.id());
                std::fs::create_dir_all(&d).map_err(io(&d))?;
                let file = d.join(format!("{}_{f:012}_keypoints.json", cam.name));
                std::fs::write(&file, format_openpose(Some(det))).map_err(io(&file))?;
            }
        }
    }
    Ok(())
}
