//! Paper Step 3: the fitting core over the session. Every camera's images with their 2D
//! keypoints (all detectors) become [`CameraStream`]s with the Step 2 (offset-corrected) or
//! the believed extrinsics; `fit::sync` assembles one frame per reference-camera image; the
//! variants (camera refinement on/off, per-frame or sequence mode) run in parallel (rayon),
//! each deterministic on its own.

use std::collections::BTreeMap;

use aircap_body::BodyModel;
use aircap_protocol::Timestamp;
use aircap_protocol::camera::Intrinsics;
use rayon::prelude::*;

use crate::fit::observation::{Detection, FrameObservation};
use crate::fit::prior::GaussianPosePrior;
use crate::fit::sequence::{SequenceConfig, fit_sequence};
use crate::fit::sync::{CameraImage, CameraStream, PoseTrack, assemble_frames};
use crate::fit::{FitConfig, FrameFit, FrameFitter, Solver};

use super::step2::RefinedImage;

/// Which extrinsics the frames carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Extrinsics {
    /// As the MAV believed (self-pose ∘ mount).
    Believed,
    /// With Step 2's smoothed self-localisation offsets removed.
    Step2Corrected,
}

/// One fitted variant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Variant {
    pub name: &'static str,
    pub extrinsics: Extrinsics,
    pub refine_cameras: bool,
    pub sequence: bool,
}

/// The variants the job fits: the first is the job's result, the others are its ablations.
pub const VARIANTS: [Variant; 4] = [
    Variant {
        name: "step3 sequence",
        extrinsics: Extrinsics::Step2Corrected,
        refine_cameras: true,
        sequence: true,
    },
    Variant {
        name: "step3 per-frame",
        extrinsics: Extrinsics::Step2Corrected,
        refine_cameras: true,
        sequence: false,
    },
    Variant {
        name: "no refinement",
        extrinsics: Extrinsics::Step2Corrected,
        refine_cameras: false,
        sequence: false,
    },
    Variant {
        name: "believed cams",
        extrinsics: Extrinsics::Believed,
        refine_cameras: true,
        sequence: false,
    },
];

/// The keypoint detections of one image (one per detector that found the person).
pub type ImageKeypoints = BTreeMap<(usize, Timestamp), Vec<Detection>>;

/// Camera streams for the fit: images with keypoints and a pose.
pub fn camera_streams(
    intrinsics: &[Intrinsics],
    images: &[RefinedImage],
    keypoints: &ImageKeypoints,
    extrinsics: Extrinsics,
) -> Vec<CameraStream> {
    (0..intrinsics.len())
        .map(|c| {
            let mine: Vec<&RefinedImage> = images
                .iter()
                .filter(|i| i.mav_index == c && keypoints.contains_key(&(c, i.stamp)))
                .collect();
            let poses = PoseTrack::new(
                mine.iter()
                    .map(|i| {
                        let p = match extrinsics {
                            Extrinsics::Believed => i.believed_pose,
                            Extrinsics::Step2Corrected => i.corrected_pose,
                        };
                        (i.stamp, p)
                    })
                    .collect(),
            );
            let mut imgs: Vec<CameraImage> = mine
                .iter()
                .map(|i| CameraImage {
                    timestamp: i.stamp,
                    detections: keypoints[&(c, i.stamp)].clone(),
                })
                .collect();
            imgs.sort_by_key(|i| i.timestamp);
            CameraStream {
                camera: c,
                intrinsics: intrinsics[c],
                poses,
                images: imgs,
            }
        })
        .collect()
}

/// Frames on the camera with the most images (the paper's reference camera); the others join
/// within `max_offset_s`.
pub fn frames(streams: &[CameraStream], max_offset_s: f64) -> Vec<FrameObservation> {
    let Some(reference) = streams.iter().max_by_key(|s| (s.images.len(), usize::MAX - s.camera)) else {
        return Vec::new();
    };
    assemble_frames(streams, reference.camera, max_offset_s)
}

/// Fits every variant (in parallel); results in [`VARIANTS`] order.
pub fn fit_variants(
    model: &BodyModel,
    prior: &GaussianPosePrior,
    base: &FitConfig,
    num_cameras: usize,
    frames_of: &(dyn Fn(Extrinsics) -> Vec<FrameObservation> + Sync),
) -> Vec<(Variant, Vec<FrameObservation>, Vec<FrameFit>)> {
    VARIANTS
        .as_slice()
        .par_iter()
        .map(|v| {
            let frames = frames_of(v.extrinsics);
            let cfg = FitConfig {
                refine_cameras: v.refine_cameras,
                ..base.clone()
            };
            let fitter = FrameFitter::new(model, prior, cfg, num_cameras, Solver::LevenbergMarquardt);
            let fits = if v.sequence {
                fit_sequence(&fitter, &frames, &SequenceConfig::default())
            } else {
                fitter.fit_sequence(&frames)
            };
            (*v, frames, fits)
        })
        .collect()
}
