//! The job's Step 2a: the person detector on every image of Step 2's window, through the
//! per-block detection cache (`detection_cache.rs`). A shell: models, images and cache files
//! in; each image's believed camera pose and boxes out.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use aircap_perception::{CropRect, DetectorConfig, OnnxDetector, RgbImage};
use aircap_protocol::{BoxDetection, CameraCalibration, Timestamp};
use indicatif::ProgressBar;

use crate::keypoints2d::ModelFiles;

use super::blocks::BlockGrid;
use super::detection_cache::{self, BlockDetections};
use super::error::OfflineError;
use super::images::for_each_image;
use super::mcap_stream::Skipped;
use super::poses::camera_pose_at;
use super::range::TimeRange;
use super::session::MavRecording;
use super::step2::DetectedImage;

#[derive(Debug, Default)]
pub struct DetectStage {
    pub detected: Vec<DetectedImage>,
    pub detector: String,
    /// Images inside `count_range` without a self-pose at their time.
    pub no_pose: usize,
    /// Images whose boxes came from the cache / from the network.
    pub cached: usize,
    pub computed: usize,
    pub skipped: Vec<Skipped>,
}

/// Runs the detector on the images of `mavs` inside `window` (their index holds exactly
/// those), reusing and filling the block cache in `cache_dir`. With `boxes_only`, only the
/// cache is filled (a cluster's detection pass): no poses, no `detected`.
#[allow(clippy::too_many_arguments)]
pub fn run(
    mavs: &[MavRecording],
    calibrations: &[CameraCalibration],
    window: &TimeRange,
    count_range: &TimeRange,
    grid: &BlockGrid,
    cache_dir: &Path,
    files: &ModelFiles,
    boxes_only: bool,
    pb: &ProgressBar,
) -> Result<DetectStage, OfflineError> {
    let mut detector = OnnxDetector::load(
        &files.ssd,
        &files.ort_library,
        DetectorConfig {
            intra_threads: 2,
            ..DetectorConfig::default()
        },
    )
    .map_err(|e| OfflineError::Models(e.to_string()))?;
    let mut out = DetectStage {
        detector: detector.description().name.clone(),
        ..DetectStage::default()
    };
    for (mi, m) in mavs.iter().enumerate() {
        let mut blocks: BTreeMap<i64, Vec<Timestamp>> = BTreeMap::new();
        for t in m.image_stamps.iter().filter(|t| window.contains(**t)) {
            blocks.entry(grid.index_of(*t)).or_default().push(*t);
        }
        let mut boxes: BTreeMap<Timestamp, Vec<BoxDetection>> = BTreeMap::new();
        let mut todo: BTreeSet<Timestamp> = BTreeSet::new();
        for (b, stamps) in &blocks {
            match detection_cache::load(cache_dir, m.mav, *b, &out.detector, stamps) {
                Some(cached) => {
                    out.cached += stamps.len();
                    pb.inc(stamps.len() as u64);
                    boxes.extend(stamps.iter().copied().zip(cached));
                }
                None => todo.extend(stamps.iter().copied()),
            }
        }
        if !todo.is_empty() {
            let s = for_each_image(
                &m.file,
                window,
                |t| todo.contains(&t),
                |img| {
                    pb.inc(1);
                    let found = RgbImage::new(img.width_px, img.height_px, &img.rgb)
                        .ok()
                        .and_then(|rgb| {
                            detector
                                .detect_rgb(&rgb, CropRect::full(img.width_px, img.height_px))
                                .ok()
                        })
                        .unwrap_or_default();
                    boxes.insert(img.stamp, detection_cache::at_f32(&found));
                },
            )?;
            out.skipped.extend(s);
            out.computed += todo.iter().filter(|t| boxes.contains_key(t)).count();
            // Save the blocks computed whole (an undecodable image leaves its block uncached).
            for (b, stamps) in &blocks {
                if stamps.iter().all(|t| todo.contains(t) && boxes.contains_key(t)) {
                    let file = BlockDetections {
                        detector: out.detector.clone(),
                        images: stamps.iter().map(|t| (t.as_nanos(), boxes[t].clone())).collect(),
                    };
                    detection_cache::save(cache_dir, m.mav, *b, &file)?;
                }
            }
        }
        if boxes_only {
            continue;
        }
        let mount = calibrations[mi].mount;
        for (stamp, b) in boxes {
            let Some((pose, cov)) = camera_pose_at(&m.states, &mount, stamp) else {
                if count_range.contains(stamp) {
                    out.no_pose += 1;
                }
                continue;
            };
            out.detected.push(DetectedImage {
                mav_index: mi,
                stamp,
                believed_pose: pose,
                antenna_cov_m2: cov,
                boxes: b,
            });
        }
    }
    Ok(out)
}
