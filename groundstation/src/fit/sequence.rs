//! Sequence mode (beyond the paper): one shape β for the whole recording and temporal smoothness
//! of pose and root (second differences) and of camera corrections (first differences: GPS error
//! is a slowly varying bias), solved by block Gauss–Seidel sweeps of the per-frame LM.
//!
//! Frame t's terms in `x_{t−1} − 2x_t + x_{t+1}` etc. are linear in `x_t`, so with its
//! neighbours held each becomes an anchor `w·c²·‖x_t − target‖²` of the per-frame problem.

use aircap_body::Shape;
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use super::frame_fit::{FrameFit, FrameFitter};
use super::keypoint_offsets::{DetectorOffsets, refine_keypoint_offsets};
use super::objective::{FrameProblem, TemporalAnchor};
use super::observation::FrameObservation;
use super::params::FrameState;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SequenceConfig {
    /// Forward+backward Gauss–Seidel sweeps after the per-frame initialisation.
    pub sweeps: usize,
    /// LM iterations per frame per sweep.
    pub iterations_per_sweep: usize,
    /// Sweep in three colours (t mod 3: frames of one colour share no term, so they are solved
    /// in parallel with rayon, deterministically) instead of frame by frame forward and back.
    pub parallel: bool,
}

impl Default for SequenceConfig {
    fn default() -> Self {
        SequenceConfig {
            sweeps: 3,
            iterations_per_sweep: 6,
            parallel: false,
        }
    }
}

/// `a + k·(b − a)` on whole states (pose, root and camera corrections; shape from `a`).
fn combine(a: &FrameState, b: &FrameState, k: f64) -> FrameState {
    let mut out = a.clone();
    out.pose.root_translation_m =
        a.pose.root_translation_m + k * (b.pose.root_translation_m - a.pose.root_translation_m);
    for (j, w) in out.pose.joint_axis_angle.iter_mut().enumerate() {
        *w = a.pose.joint_axis_angle[j] + k * (b.pose.joint_axis_angle[j] - a.pose.joint_axis_angle[j]);
    }
    for (c, cc) in out.cameras.iter_mut().enumerate() {
        cc.rotation_rad = a.cameras[c].rotation_rad + k * (b.cameras[c].rotation_rad - a.cameras[c].rotation_rad);
        cc.translation_m = a.cameras[c].translation_m + k * (b.cameras[c].translation_m - a.cameras[c].translation_m);
    }
    out
}

/// The anchors of frame `t` given the current estimates of all frames.
fn anchors_for(states: &[FrameState], t: usize) -> Vec<TemporalAnchor> {
    let n = states.len();
    let mut out = Vec::new();
    // Second differences for pose and root.
    if t >= 2 {
        // x_{t−2} − 2x_{t−1} + x_t = 0  ⇒  target 2x_{t−1} − x_{t−2}
        out.push(TemporalAnchor {
            state: combine(&states[t - 2], &states[t - 1], 2.0),
            pose: 1.0,
            root: 1.0,
            camera: 0.0,
        });
    }
    if t >= 1 && t + 1 < n {
        out.push(TemporalAnchor {
            state: combine(&states[t - 1], &states[t + 1], 0.5),
            pose: 4.0,
            root: 4.0,
            camera: 0.0,
        });
    }
    if t + 2 < n {
        out.push(TemporalAnchor {
            state: combine(&states[t + 2], &states[t + 1], 2.0),
            pose: 1.0,
            root: 1.0,
            camera: 0.0,
        });
    }
    // First differences for camera corrections.
    if t >= 1 {
        out.push(TemporalAnchor {
            state: states[t - 1].clone(),
            pose: 0.0,
            root: 0.0,
            camera: 1.0,
        });
    }
    if t + 1 < n {
        out.push(TemporalAnchor {
            state: states[t + 1].clone(),
            pose: 0.0,
            root: 0.0,
            camera: 1.0,
        });
    }
    out
}

/// One Gauss–Newton step on the shared β with every frame's pose held (normal equations summed
/// over frames, restricted to the shape columns).
fn refine_shared_shape(fitter: &FrameFitter, frames: &[FrameObservation], states: &mut [FrameState]) {
    let l = fitter.layout;
    let ns = l.num_shape;
    if ns == 0 {
        return;
    }
    let mut h = DMatrix::zeros(ns, ns);
    let mut g = DVector::zeros(ns);
    let mut cfg = fitter.config.clone();
    // Per-frame balance (`shape_prior_per_frame`): the prior counts once per frame, as in the
    // per-frame fit; the detector errors that β would absorb repeat in every frame, so they do not
    // average down with the sequence length. Legacy: once against all frames.
    let prior_weight = if cfg.shape_prior_per_frame {
        cfg.weight_shape * frames.len() as f64
    } else {
        cfg.weight_shape
    };
    cfg.weight_shape = 0.0;
    for (obs, s) in frames.iter().zip(states.iter()) {
        let problem = FrameProblem::new(fitter.model, obs, &cfg, fitter.prior, l);
        let ne = problem.evaluate(&l.pack(s), true);
        let o = l.shape();
        h += ne.h.view((o, o), (ns, ns));
        g += ne.g.rows(o, ns);
    }
    let beta = DVector::from_iterator(ns, (0..ns).map(|k| states[0].shape.0.get(k).copied().unwrap_or(0.0)));
    for k in 0..ns {
        h[(k, k)] += prior_weight + 1e-6;
        g[k] += prior_weight * beta[k];
    }
    if let Some(chol) = h.cholesky() {
        let step = chol.solve(&(-g));
        let new_beta = Shape((beta + step).iter().copied().collect());
        for s in states.iter_mut() {
            s.shape = new_beta.clone();
        }
    }
}

/// Frame `t` given its neighbours: a re-fit, or (nothing seen, inside the sequence) the
/// neighbours' interpolation.
fn update(
    sub: &FrameFitter,
    frames: &[FrameObservation],
    states: &[FrameState],
    t: usize,
) -> (FrameState, Option<FrameFit>) {
    let no_data = frames[t].informative_views(sub.config.min_keypoints_per_view, sub.config.min_confidence) == 0;
    if no_data && t >= 1 && t + 1 < frames.len() {
        // Nothing seen: interpolate the neighbours instead of holding a stale pose.
        return (combine(&states[t - 1], &states[t + 1], 0.5), None);
    }
    let fit = sub.fit(&frames[t], Some(&states[t]), anchors_for(states, t));
    (fit.state.clone(), Some(fit))
}

fn apply(states: &mut [FrameState], fits: &mut [FrameFit], t: usize, s: FrameState, f: Option<FrameFit>) {
    match f {
        Some(f) => fits[t] = f,
        None => fits[t].state = s.clone(),
    }
    states[t] = s;
}

/// Fits a whole sequence: per-frame initialisation, then shared β and temporal sweeps.
pub fn fit_sequence(fitter: &FrameFitter, frames: &[FrameObservation], seq: &SequenceConfig) -> Vec<FrameFit> {
    fit_sequence_with_offsets(fitter, frames, seq).fits
}

/// A sequence's fit and the detectors' keypoint offsets it used (estimated when
/// `FitConfig::estimate_keypoint_offsets`, else the config's).
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceFit {
    pub fits: Vec<FrameFit>,
    pub keypoint_offsets: Vec<DetectorOffsets>,
}

/// One Gauss–Newton step on the detectors' shared keypoint offsets with every frame held.
fn refine_offsets(sub: &FrameFitter, frames: &[FrameObservation], states: &[FrameState]) -> Vec<DetectorOffsets> {
    let problems: Vec<FrameProblem> = frames
        .iter()
        .map(|obs| FrameProblem::new(sub.model, obs, &sub.config, sub.prior, sub.layout))
        .collect();
    refine_keypoint_offsets(&problems, states)
}

/// [`fit_sequence`] returning the keypoint offsets too.
pub fn fit_sequence_with_offsets(
    fitter: &FrameFitter,
    frames: &[FrameObservation],
    seq: &SequenceConfig,
) -> SequenceFit {
    let mut fits = fitter.fit_sequence(frames);
    if fits.is_empty() {
        return SequenceFit {
            fits,
            keypoint_offsets: fitter.config.keypoint_offsets.clone(),
        };
    }
    let mut states: Vec<FrameState> = fits.iter().map(|f| f.state.clone()).collect();
    // A frame the per-frame pass could not fit (nothing to triangulate from, no history) holds
    // the rest pose at the origin: start it from its fitted neighbours instead, or a sweep
    // fits it from metres away (seen: a 12 m root error on a one-view frame).
    let fitted: Vec<usize> = (0..fits.len()).filter(|&t| fits[t].cost.is_finite()).collect();
    if !fitted.is_empty() {
        for t in 0..fits.len() {
            if fits[t].cost.is_finite() {
                continue;
            }
            let k = fitted.partition_point(|&u| u < t);
            states[t] = match (k.checked_sub(1).map(|i| fitted[i]), fitted.get(k).copied()) {
                (Some(a), Some(b)) => combine(&states[a], &states[b], (t - a) as f64 / (b - a) as f64),
                (Some(a), None) => states[a].clone(),
                (None, Some(b)) => states[b].clone(),
                (None, None) => continue,
            };
        }
    }
    // Shared β: start from the confidence-weighted mean of the per-frame estimates.
    let ns = fitter.layout.num_shape;
    let good: Vec<&FrameFit> = fits
        .iter()
        .filter(|f| !f.low_confidence && f.cost.is_finite())
        .collect();
    if !good.is_empty() {
        let mean: Vec<f64> = (0..ns)
            .map(|k| good.iter().map(|f| f.state.shape.0[k]).sum::<f64>() / good.len() as f64)
            .collect();
        for s in &mut states {
            s.shape = Shape(mean.clone());
        }
    }
    let mut cfg = fitter.config.clone();
    cfg.estimate_shape = false;
    cfg.lm_iterations = seq.iterations_per_sweep;
    let mut sub = FrameFitter {
        model: fitter.model,
        config: cfg,
        prior: fitter.prior,
        layout: fitter.layout,
        solver: fitter.solver,
        vposer: fitter.vposer,
    };
    let shape_free = fitter.config.estimate_shape && fitter.config.known_shape.is_none();
    for _ in 0..seq.sweeps {
        if shape_free {
            refine_shared_shape(&sub, frames, &mut states);
        }
        if fitter.config.estimate_keypoint_offsets {
            sub.config.keypoint_offsets = refine_offsets(&sub, frames, &states);
        }
        if seq.parallel {
            for colour in [0usize, 1, 2, 2, 1, 0] {
                let ts: Vec<usize> = (colour..frames.len()).step_by(3).collect();
                let updates: Vec<(usize, FrameState, Option<FrameFit>)> = ts
                    .par_iter()
                    .map(|&t| {
                        let (s, f) = update(&sub, frames, &states, t);
                        (t, s, f)
                    })
                    .collect();
                for (t, s, f) in updates {
                    apply(&mut states, &mut fits, t, s, f);
                }
            }
        } else {
            let order: Vec<usize> = (0..frames.len()).chain((0..frames.len()).rev()).collect();
            for t in order {
                let (s, f) = update(&sub, frames, &states, t);
                apply(&mut states, &mut fits, t, s, f);
            }
        }
    }
    SequenceFit {
        fits,
        keypoint_offsets: sub.config.keypoint_offsets,
    }
}
