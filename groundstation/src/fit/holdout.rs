//! Refinement is accepted only where it helps on data it did not fit (issue 12): keypoints are
//! split by index (every `k`-th keypoint of every layout, in every view and frame, is held out),
//! the training part is fitted with and without camera refinement, and refinement is kept only
//! if it lowers the median held-out reprojection error. The accepted mode is then fitted on all
//! keypoints. Cost: three fits.
//!
//! Limits: the check sees what images see. A shared shift, rotation or scale of rig and body is
//! invisible to it (the camera prior and the scale gauge hold those), and a bias shared by the
//! held-out and the training keypoints (the same detector's habit on neighbouring points) passes it.

use super::config::FitConfig;
use super::frame_fit::{FrameFit, FrameFitter};
use super::observation::FrameObservation;
use super::reprojection::{median, pixel_errors};
use super::sequence::{SequenceConfig, fit_sequence};

/// What the check measured and decided.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoldoutDecision {
    /// Median held-out pixel error with refinement and with the logged cameras.
    pub refined_px: f64,
    pub logged_px: f64,
    pub refinement_accepted: bool,
}

/// `(training, held-out)`: keypoint `i` of a detection is held out when `i % k == k − 1`.
pub fn split_keypoints(frames: &[FrameObservation], k: usize) -> (Vec<FrameObservation>, Vec<FrameObservation>) {
    let k = k.max(2);
    let keep = |held: bool| {
        frames
            .iter()
            .map(|f| {
                let mut f = f.clone();
                for v in &mut f.views {
                    for d in &mut v.detections {
                        for (i, kp) in d.keypoints.iter_mut().enumerate() {
                            if (i % k == k - 1) != held {
                                *kp = None;
                            }
                        }
                    }
                }
                f
            })
            .collect::<Vec<_>>()
    };
    (keep(false), keep(true))
}

fn run(fitter: &FrameFitter, frames: &[FrameObservation], seq: Option<&SequenceConfig>) -> Vec<FrameFit> {
    match seq {
        Some(s) => fit_sequence(fitter, frames, s),
        None => fitter.fit_sequence(frames),
    }
}

fn held_out_px(fitter: &FrameFitter, fits: &[FrameFit], held: &[FrameObservation]) -> f64 {
    let errs = fits
        .iter()
        .zip(held)
        .filter(|(f, _)| f.cost.is_finite())
        .flat_map(|(f, o)| pixel_errors(fitter.model, &f.state, o, fitter.config.min_confidence))
        .collect();
    median(errs)
}

/// Fits `frames` (per-frame mode, or sequence mode with `seq`) with camera refinement only if it
/// passes the held-out check. `fitter.config.refine_cameras` false: no check, logged cameras.
pub fn fit_with_holdout_check(
    fitter: &FrameFitter,
    frames: &[FrameObservation],
    k: usize,
    seq: Option<&SequenceConfig>,
) -> (Vec<FrameFit>, HoldoutDecision) {
    let logged_cfg = FitConfig {
        refine_cameras: false,
        ..fitter.config.clone()
    };
    let logged = FrameFitter {
        config: logged_cfg,
        ..fitter.clone()
    };
    if !fitter.config.refine_cameras {
        let fits = run(&logged, frames, seq);
        let d = HoldoutDecision {
            refined_px: f64::NAN,
            logged_px: f64::NAN,
            refinement_accepted: false,
        };
        return (fits, d);
    }
    let (train, held) = split_keypoints(frames, k);
    let refined_px = held_out_px(fitter, &run(fitter, &train, seq), &held);
    let logged_px = held_out_px(&logged, &run(&logged, &train, seq), &held);
    let refinement_accepted = refined_px < logged_px;
    let chosen = if refinement_accepted { fitter } else { &logged };
    (
        run(chosen, frames, seq),
        HoldoutDecision {
            refined_px,
            logged_px,
            refinement_accepted,
        },
    )
}
