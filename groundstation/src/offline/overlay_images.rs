//! The run folder's `overlays/`: for evenly spaced fitted frames, each camera's image with
//! the fitted skeleton (projected through that camera's refined pose) and the keypoints the
//! fit used (`overlay.rs` draws). A shell: picks frames, streams the images once per MAV,
//! writes PNGs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use aircap_body::BodyModel;
use aircap_body::frames::enu_from_body_model;
use aircap_protocol::Timestamp;
use nalgebra::Vector3;

use crate::fit::{FrameFit, FrameObservation, View};

use super::error::OfflineError;
use super::images::{DecodedImage, for_each_image};
use super::mcap_stream::Skipped;
use super::overlay::{Canvas, draw_view, skeleton_segments};
use super::range::TimeRange;
use super::session::MavRecording;

/// Indices of up to `count` evenly spaced frames among those `fitted`.
pub fn pick_frames(fitted: &[bool], count: usize) -> Vec<usize> {
    let good: Vec<usize> = (0..fitted.len()).filter(|&i| fitted[i]).collect();
    if count == 0 || good.is_empty() {
        return Vec::new();
    }
    let n = count.min(good.len());
    let mut out: Vec<usize> = (0..n).map(|k| good[k * (good.len() - 1) / (n - 1).max(1)]).collect();
    out.dedup();
    out
}

/// Writes the overlays; returns the files written and what could not be read.
#[allow(clippy::too_many_arguments)]
pub fn write_overlays(
    dir: &Path,
    model: &BodyModel,
    mavs: &[MavRecording],
    session_start: Timestamp,
    frames: &[FrameObservation],
    fits: &[FrameFit],
    count: usize,
    range: &TimeRange,
) -> Result<(Vec<PathBuf>, Vec<Skipped>), OfflineError> {
    let fitted: Vec<bool> = fits.iter().map(|f| f.cost.is_finite()).collect();
    let picked = pick_frames(&fitted, count);
    if picked.is_empty() {
        return Ok((Vec::new(), Vec::new()));
    }
    std::fs::create_dir_all(dir).map_err(|e| OfflineError::output(dir, e))?;
    // Per camera: image time → (frame index, view index).
    let mut wanted: BTreeMap<usize, BTreeMap<Timestamp, (usize, usize)>> = BTreeMap::new();
    for &fi in &picked {
        for (vi, v) in frames[fi].views.iter().enumerate() {
            wanted.entry(v.camera).or_default().insert(v.timestamp, (fi, vi));
        }
    }
    let mut written = Vec::new();
    let mut skipped = Vec::new();
    for (camera, times) in &wanted {
        let Some(m) = mavs.get(*camera) else { continue };
        let mut failure: Option<OfflineError> = None;
        let s = for_each_image(
            &m.file,
            range,
            |t| times.contains_key(&t),
            |mut img| {
                if failure.is_some() {
                    return;
                }
                let Some(&(fi, vi)) = times.get(&img.stamp) else { return };
                draw_fit(&mut img, model, &frames[fi].views[vi], &fits[fi]);
                let (w, h) = (img.width_px, img.height_px);
                let path = dir.join(format!(
                    "mav{}_{:08.3}s.png",
                    m.mav.0,
                    frames[fi].timestamp.seconds_since(session_start)
                ));
                match image::RgbImage::from_raw(w, h, std::mem::take(&mut img.rgb)) {
                    Some(buf) => match buf.save(&path) {
                        Ok(()) => written.push(path),
                        Err(err) => failure = Some(OfflineError::output(&path, std::io::Error::other(err))),
                    },
                    None => {
                        failure = Some(OfflineError::output(
                            &path,
                            std::io::Error::other("image size mismatch"),
                        ))
                    }
                }
            },
        )?;
        if let Some(f) = failure {
            return Err(f);
        }
        skipped.extend(s);
    }
    written.sort();
    Ok((written, skipped))
}

/// Draws the fitted skeleton (through the view's refined camera) and the view's keypoints
/// over its image.
pub fn draw_fit(img: &mut DecodedImage, model: &BodyModel, view: &View, fit: &FrameFit) {
    let pose = fit
        .state
        .cameras
        .get(view.camera)
        .copied()
        .unwrap_or_default()
        .apply(&view.logged_pose);
    let e = enu_from_body_model();
    let joints: Vec<Vector3<f64>> = model
        .joints(&fit.state.pose, &fit.state.shape)
        .iter()
        .map(|j| e * j)
        .collect();
    let segments = skeleton_segments(model.parents(), &joints, &view.intrinsics, &pose);
    let mut canvas = Canvas {
        width_px: img.width_px,
        height_px: img.height_px,
        rgb: &mut img.rgb,
    };
    draw_view(&mut canvas, &segments, &view.detections, 0.3);
}

#[cfg(test)]
mod tests {
    use super::pick_frames;

    #[test]
    fn frames_are_evenly_spaced_among_the_fitted_ones() {
        let fitted: Vec<bool> = (0..10).map(|i| i % 3 != 0).collect();
        assert_eq!(pick_frames(&fitted, 3), vec![1, 4, 8]);
        assert_eq!(pick_frames(&fitted, 1), vec![1]);
        assert!(pick_frames(&fitted, 0).is_empty());
        assert_eq!(pick_frames(&fitted, 100).len(), 6);
        assert!(pick_frames(&[false, false], 4).is_empty());
    }
}
