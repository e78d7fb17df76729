//! The job's 2D keypoint stage: every chosen keypoint family (two by default, as the paper
//! used two detectors) on each image's person crop, cached per frame and family. A shell: it
//! loads models, streams images and moves results between the cache and the fit's
//! observations; the networks are the `keypoints2d` detectors.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use aircap_body::keypoints::KeypointLayout;
use aircap_perception::RgbImage;
use aircap_protocol::{PixelRect, Timestamp};
use indicatif::ProgressBar;
use nalgebra::Vector2;

use crate::fit::observation::{Detection, Keypoint2d};
use crate::keypoints2d::{BlazePose, KeypointConfig, KeypointDetector, ModelFiles, MoveNet, MoveNetConfig};

use super::error::OfflineError;
use super::images::for_each_image;
use super::keypoint_cache::{CachedKeypoints, KeypointCache};
use super::mcap_stream::Skipped;
use super::range::TimeRange;
use super::session::MavRecording;
use super::step2::RefinedImage;
use super::step3::ImageKeypoints;

/// A family of 2D keypoint detectors the job can run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum KeypointFamily {
    /// MediaPipe BlazePose full: pose detector + landmark model, 33 keypoints.
    BlazePoseFull,
    /// MoveNet single-pose Thunder: one network on the crop, COCO-17.
    MoveNetThunder,
}

/// What the job runs unless told otherwise: both families.
pub const DEFAULT_FAMILIES: &[KeypointFamily] = &[KeypointFamily::BlazePoseFull, KeypointFamily::MoveNetThunder];

impl KeypointFamily {
    /// The name in file names, the CLI and the report.
    pub fn id(self) -> &'static str {
        match self {
            KeypointFamily::BlazePoseFull => "blazepose_full",
            KeypointFamily::MoveNetThunder => "movenet_thunder",
        }
    }

    pub fn layout(self) -> KeypointLayout {
        match self {
            KeypointFamily::BlazePoseFull => KeypointLayout::MediaPipe33,
            KeypointFamily::MoveNetThunder => KeypointLayout::Coco17,
        }
    }

    /// For the report.
    pub fn label(self) -> &'static str {
        match self {
            KeypointFamily::BlazePoseFull => "BlazePose full (MediaPipe-33)",
            KeypointFamily::MoveNetThunder => "MoveNet Thunder (COCO-17)",
        }
    }

    /// The least person score at which a crop's keypoints are used. BlazePose's is the
    /// landmark model's presence (a probability); MoveNet's is the mean keypoint score, lower
    /// for the same person, so its bar is lower.
    fn min_presence(self) -> f64 {
        match self {
            KeypointFamily::BlazePoseFull => 0.5,
            KeypointFamily::MoveNetThunder => 0.2,
        }
    }

    fn load(self, files: &ModelFiles) -> Result<Box<dyn KeypointDetector>, OfflineError> {
        let models = |e: crate::keypoints2d::KeypointError| OfflineError::Models(format!("{}: {e}", self.id()));
        Ok(match self {
            KeypointFamily::BlazePoseFull => Box::new(
                BlazePose::load(
                    files,
                    KeypointConfig {
                        intra_threads: 2,
                        ..KeypointConfig::default()
                    },
                )
                .map_err(models)?,
            ),
            KeypointFamily::MoveNetThunder => Box::new(
                MoveNet::load(
                    &files.movenet,
                    &files.ort_library,
                    MoveNetConfig {
                        intra_threads: 2,
                        ..MoveNetConfig::default()
                    },
                )
                .map_err(models)?,
            ),
        })
    }
}

impl std::str::FromStr for KeypointFamily {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "blazepose_full" | "blazepose" => Ok(KeypointFamily::BlazePoseFull),
            "movenet_thunder" | "movenet" => Ok(KeypointFamily::MoveNetThunder),
            _ => Err(format!(
                "keypoint family {s:?}: expected blazepose_full or movenet_thunder"
            )),
        }
    }
}

/// The stage's result.
#[derive(Debug, Default)]
pub struct KeypointStage {
    /// Per (MAV index, image time): one detection per family that found the person.
    pub keypoints: ImageKeypoints,
    /// Crops served from the cache / computed by a network, over all families.
    pub hits: usize,
    pub computed: usize,
    /// Per family: crops whose keypoints were used.
    pub used: BTreeMap<KeypointFamily, usize>,
    pub skipped: Vec<Skipped>,
}

/// Runs `families` on every image of `mavs` with a person box (its keypoint crop).
pub fn run(
    families: &[KeypointFamily],
    mavs: &[MavRecording],
    images: &[RefinedImage],
    range: &TimeRange,
    cache_dir: &Path,
    files: &ModelFiles,
    pb: &ProgressBar,
) -> Result<KeypointStage, OfflineError> {
    let mut out = KeypointStage::default();
    let mut models: BTreeMap<KeypointFamily, Box<dyn KeypointDetector>> = BTreeMap::new();
    for (mi, m) in mavs.iter().enumerate() {
        let boxes: BTreeMap<Timestamp, PixelRect> = images
            .iter()
            .filter(|i| i.mav_index == mi)
            .filter_map(|i| i.person_box.filter(|b| b.area_px2() >= 16.0).map(|b| (i.stamp, b)))
            .collect();
        let mut caches: Vec<KeypointCache> = families
            .iter()
            .map(|f| KeypointCache::open(cache_dir, m.mav, f.id(), f.layout().id()))
            .collect();
        let mut results: Vec<BTreeMap<Timestamp, CachedKeypoints>> = vec![BTreeMap::new(); families.len()];
        let mut todo: Vec<BTreeSet<Timestamp>> = vec![BTreeSet::new(); families.len()];
        for (stamp, b) in &boxes {
            for (k, cache) in caches.iter_mut().enumerate() {
                match cache.get(*stamp, b) {
                    Some(hit) => {
                        results[k].insert(*stamp, hit);
                    }
                    None => {
                        todo[k].insert(*stamp);
                    }
                }
            }
            pb.inc(1);
        }
        let wanted: BTreeSet<Timestamp> = todo.iter().flatten().copied().collect();
        if !wanted.is_empty() {
            for (k, f) in families.iter().enumerate() {
                if !todo[k].is_empty() && !models.contains_key(f) {
                    models.insert(*f, f.load(files)?);
                }
            }
            let s = for_each_image(
                &m.file,
                range,
                |t| wanted.contains(&t),
                |img| {
                    let Some(b) = boxes.get(&img.stamp) else { return };
                    let rgb = RgbImage::new(img.width_px, img.height_px, &img.rgb);
                    for (k, f) in families.iter().enumerate() {
                        if !todo[k].contains(&img.stamp) {
                            continue;
                        }
                        let model = models.get_mut(f).expect("loaded above");
                        let person_box = [b.x_min_px, b.y_min_px, b.x_max_px, b.y_max_px];
                        // A model error on one crop (never expected) leaves that crop without
                        // keypoints; it is cached as "nobody" like a crop without a person.
                        let entry = match rgb.as_ref().map(|rgb| model.keypoints_in_box(rgb, b)) {
                            Ok(Ok(p)) => CachedKeypoints {
                                person_box,
                                keypoints: p.keypoints.iter().map(|k| [k.x_px, k.y_px, k.confidence]).collect(),
                                presence: p.presence,
                            },
                            _ => CachedKeypoints {
                                person_box,
                                keypoints: Vec::new(),
                                presence: 0.0,
                            },
                        };
                        let entry = entry.at_f32();
                        caches[k].put(img.stamp, b, entry.clone());
                        results[k].insert(img.stamp, entry);
                    }
                },
            )?;
            out.skipped.extend(s);
        }
        for (k, f) in families.iter().enumerate() {
            out.hits += caches[k].hits;
            out.computed += caches[k].misses;
            caches[k].save()?;
            let layout = f.layout();
            for (stamp, kp) in &results[k] {
                if kp.presence < f.min_presence() || kp.keypoints.len() != layout.len() {
                    continue;
                }
                *out.used.entry(*f).or_default() += 1;
                out.keypoints.entry((mi, *stamp)).or_default().push(Detection {
                    layout,
                    keypoints: kp
                        .keypoints
                        .iter()
                        .map(|p| {
                            Some(Keypoint2d {
                                pixel_px: Vector2::new(p[0], p[1]),
                                confidence: p[2],
                            })
                        })
                        .collect(),
                });
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn families_parse_by_id_and_bad_names_are_named() {
        for f in DEFAULT_FAMILIES {
            assert_eq!(f.id().parse::<KeypointFamily>(), Ok(*f));
        }
        assert_ne!(
            KeypointFamily::BlazePoseFull.layout(),
            KeypointFamily::MoveNetThunder.layout()
        );
        let e = "openpose".parse::<KeypointFamily>().unwrap_err();
        assert!(e.contains("openpose"), "{e}");
    }
}
