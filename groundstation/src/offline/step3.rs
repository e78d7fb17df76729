//! Paper Step 3: the fitting core over the session. Every camera's images with their 2D
//! keypoints (all detectors) become [`CameraStream`]s with the Step 2 (offset-corrected) or
//! the believed extrinsics; `fit::sync` assembles one frame per reference-camera image; the
//! variants (camera refinement on/off, per-frame or sequence mode) × the time blocks run in
//! parallel (rayon), each deterministic on its own.

use std::collections::BTreeMap;

use aircap_body::{BodyModel, Shape};
use aircap_protocol::Timestamp;
use aircap_protocol::camera::Intrinsics;
use rayon::prelude::*;

use crate::fit::observation::{Detection, FrameObservation};
use crate::fit::prior::GaussianPosePrior;
use crate::fit::sequence::{SequenceConfig, fit_sequence};
use crate::fit::sync::{CameraImage, CameraStream, PoseTrack, assemble_frames};
use crate::fit::{FitConfig, FrameFit, FrameFitter, Solver};

use super::blocks::Block;
use super::range::TimeRange;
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

/// The paper's reference camera: the one with the most images (`counts[c]`, over the whole
/// session so that every range and shard picks the same one; ties to the lower index).
pub fn reference_camera(counts: &[usize]) -> Option<usize> {
    (0..counts.len()).max_by_key(|&c| (counts[c], usize::MAX - c))
}

/// Frames on `reference`'s images; the other cameras join within `max_offset_s`.
pub fn frames(streams: &[CameraStream], reference: usize, max_offset_s: f64) -> Vec<FrameObservation> {
    if !streams.iter().any(|s| s.camera == reference) {
        return Vec::new();
    }
    assemble_frames(streams, reference, max_offset_s)
}

/// One variant's kept frames and their fits, in time order.
pub type VariantFit = (Variant, Vec<FrameObservation>, Vec<FrameFit>);

/// Fits every variant block by block (see [`super::blocks`]): each block over its window,
/// keeping the frames of its core inside `keep`. Blocks × variants run in parallel (rayon);
/// each is deterministic on its own, so the result does not depend on the thread count nor on
/// which other blocks ran. Results in [`VARIANTS`] order.
pub fn fit_variants(
    model: &BodyModel,
    prior: &GaussianPosePrior,
    base: &FitConfig,
    num_cameras: usize,
    blocks: &[Block],
    keep: &TimeRange,
    frames_of: &(dyn Fn(Extrinsics) -> Vec<FrameObservation> + Sync),
) -> Vec<VariantFit> {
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
            let parts: Vec<(Vec<FrameObservation>, Vec<FrameFit>)> = blocks
                .par_iter()
                .map(|b| {
                    let window: Vec<FrameObservation> =
                        frames.iter().filter(|f| b.in_window(f.timestamp)).cloned().collect();
                    let fits = if v.sequence {
                        fit_sequence(&fitter, &window, &SequenceConfig::default())
                    } else {
                        fitter.fit_sequence(&window)
                    };
                    window
                        .into_iter()
                        .zip(fits)
                        .filter(|(f, _)| b.in_core(f.timestamp) && keep.contains(f.timestamp))
                        .unzip()
                })
                .collect();
            let (mut kept_frames, mut kept_fits) = (Vec::new(), Vec::new());
            for (f, x) in parts {
                kept_frames.extend(f);
                kept_fits.extend(x);
            }
            (*v, kept_frames, kept_fits)
        })
        .collect()
}

/// The body shape of a fitted motion: the mean β over its fitted frames (each block fits its
/// own β; every frame carries its block's). A function of the kept frames alone, so a merge of
/// parts gets the same shape as one process.
pub fn motion_shape(fits: &[FrameFit], num_shape: usize) -> Shape {
    let good: Vec<&FrameFit> = fits.iter().filter(|f| f.cost.is_finite()).collect();
    if good.is_empty() {
        return Shape::zeros(num_shape);
    }
    let mut beta = vec![0.0; num_shape];
    for f in &good {
        for (k, b) in beta.iter_mut().enumerate() {
            *b += f.state.shape.0.get(k).copied().unwrap_or(0.0);
        }
    }
    for b in &mut beta {
        *b /= good.len() as f64;
    }
    Shape(beta)
}
