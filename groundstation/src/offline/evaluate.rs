//! Paper Step 4: errors against the reference. Step 1 (the online estimates as recorded) and
//! Step 2 (the offline track) by root-position error; Step 3 by root error, MPJPE, PA-MPJPE and
//! the per-joint e_jp / e_ja of `fit::eval`.

use aircap_body::frames::enu_from_body_model;
use aircap_body::{BodyModel, Shape};
use aircap_protocol::{PersonEstimate, Timestamp, TrackStatus};

use crate::fit::FrameFit;
use crate::fit::eval::{FrameErrors, frame_errors};

use super::poses::state_at;
use super::reference::Reference;
use super::session::MavRecording;
use super::step2::RefinedImage;
use nalgebra::Vector3;

/// Reference samples farther than this from a frame leave it unevaluated.
pub const MAX_REFERENCE_GAP_S: f64 = 0.1;

/// Root errors of a track (metres) and how many points had a reference.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrackErrors {
    /// The time of each error (same length as `errors_m`; `evaluation.json` plots them).
    pub stamps: Vec<Timestamp>,
    pub errors_m: Vec<f64>,
    pub horizontal_m: Vec<f64>,
    pub unevaluated: usize,
}

impl TrackErrors {
    pub fn mean_m(&self) -> f64 {
        mean(&self.errors_m)
    }
    pub fn median_m(&self) -> f64 {
        let mut v = self.errors_m.clone();
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    }
}

pub fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// Adds the error of `p` at `t` against the reference root moved by `shift` (zero: the plain
/// error); a time without a reference or a shift is counted unevaluated.
fn push(out: &mut TrackErrors, reference: &Reference, t: Timestamp, p: Vector3<f64>, shift: Option<Vector3<f64>>) {
    match (reference.at(t, MAX_REFERENCE_GAP_S), shift) {
        (Some(truth), Some(shift)) => {
            let d = p - (truth.root_enu_m + shift);
            out.stamps.push(t);
            out.errors_m.push(d.norm());
            out.horizontal_m.push(d.xy().norm());
        }
        _ => out.unevaluated += 1,
    }
}

/// Step 1: every tracking estimate the MAVs recorded online.
pub fn online_errors(estimates: &[PersonEstimate], reference: &Reference) -> TrackErrors {
    let mut out = TrackErrors::default();
    for e in estimates.iter().filter(|e| e.status == TrackStatus::Tracking) {
        push(
            &mut out,
            reference,
            e.stamp,
            Vector3::from(e.position_enu_m),
            Some(Vector3::zeros()),
        );
    }
    out
}

/// Step 2 at every supported image time: the forward pass alone and the smoothed track, against
/// the reference moved by `shift` at each time.
fn step2_tracks(
    images: &[RefinedImage],
    reference: &Reference,
    shift: impl Fn(Timestamp) -> Option<Vector3<f64>>,
) -> (TrackErrors, TrackErrors) {
    let (mut f, mut s) = (TrackErrors::default(), TrackErrors::default());
    for im in images {
        if let (Some(a), Some(b)) = (&im.filtered, &im.smoothed)
            && a.supported
        {
            let d = shift(im.stamp);
            push(&mut f, reference, im.stamp, a.position_enu_m, d);
            push(&mut s, reference, im.stamp, b.position_enu_m, d);
        }
    }
    (f, s)
}

/// Step 2 at every image time: the forward pass alone and the smoothed track.
pub fn step2_errors(images: &[RefinedImage], reference: &Reference) -> (TrackErrors, TrackErrors) {
    step2_tracks(images, reference, |_| Some(Vector3::zeros()))
}

/// Step 3: per fitted frame with a finite cost and a reference sample.
pub fn fit_errors(
    model: &BodyModel,
    times: &[Timestamp],
    fits: &[FrameFit],
    reference: &Reference,
) -> Vec<(Timestamp, FrameErrors)> {
    times
        .iter()
        .zip(fits)
        .filter(|(_, f)| f.cost.is_finite())
        .filter_map(|(t, f)| {
            let truth = reference.at(*t, MAX_REFERENCE_GAP_S)?;
            let shape = Shape(truth.shape.clone());
            (shape.0.len() == model.num_shape()).then(|| {
                (
                    *t,
                    frame_errors(model, &f.state, &truth.pose, &shape, f.keypoints, f.low_confidence),
                )
            })
        })
        .collect()
}

/// Largest distance between the reference's joints and the fitted model's joints posed at
/// the reference pose: ≈ 0 when the job fits with the body model the hil simulated.
pub fn reference_model_mismatch_m(model: &BodyModel, reference: &Reference) -> Option<f64> {
    let p = reference.person.get(reference.person.len() / 2)?;
    let truth = reference.at(p.stamp, MAX_REFERENCE_GAP_S)?;
    let shape = Shape(truth.shape.clone());
    if shape.0.len() != model.num_shape() {
        return None;
    }
    let e = enu_from_body_model();
    let joints = model.joints(&truth.pose, &shape);
    Some(
        joints
            .iter()
            .zip(&truth.joints_enu_m)
            .map(|(a, b)| (e * a - b).norm())
            .fold(0.0, f64::max),
    )
}

/// The fleet's common self-localisation error at `t`: the mean over MAVs of believed − true
/// position of their GPS reference points. No image can show it (moving every camera and the
/// person together changes no pixel), so the root errors are also reported with it removed:
/// what is left is what the method could reduce. `None` without vehicle truth near `t`.
pub fn fleet_shift_enu_m(reference: &Reference, mavs: &[MavRecording], t: Timestamp) -> Option<Vector3<f64>> {
    let mut sum = Vector3::zeros();
    let mut n = 0usize;
    for m in mavs {
        let (Some(believed), Some(truth)) = (state_at(&m.states, t), reference.vehicles.get(&m.mav)) else {
            continue;
        };
        let i = truth.partition_point(|v| v.stamp <= t);
        let near = [i.checked_sub(1), Some(i)]
            .into_iter()
            .flatten()
            .filter_map(|k| truth.get(k))
            .min_by(|a, b| {
                t.seconds_since(a.stamp)
                    .abs()
                    .total_cmp(&t.seconds_since(b.stamp).abs())
            });
        if let Some(v) = near.filter(|v| t.seconds_since(v.stamp).abs() <= MAX_REFERENCE_GAP_S) {
            sum += believed.position_enu_m - Vector3::from(v.position_enu_m);
            n += 1;
        }
    }
    (n > 0).then(|| sum / n as f64)
}

/// Step 2's smoothed track against the truth moved by the fleet's common error.
pub fn step2_errors_less_shift(images: &[RefinedImage], reference: &Reference, mavs: &[MavRecording]) -> TrackErrors {
    step2_tracks(images, reference, |t| fleet_shift_enu_m(reference, mavs, t)).1
}

/// Step 3's root (pelvis) errors against the truth moved by the fleet's common error.
pub fn fit_root_errors_less_shift(
    model: &BodyModel,
    times: &[Timestamp],
    fits: &[FrameFit],
    reference: &Reference,
    mavs: &[MavRecording],
) -> Vec<f64> {
    let e = enu_from_body_model();
    times
        .iter()
        .zip(fits)
        .filter(|(_, f)| f.cost.is_finite())
        .filter_map(|(t, f)| {
            let truth = reference.at(*t, MAX_REFERENCE_GAP_S)?;
            let shift = fleet_shift_enu_m(reference, mavs, *t)?;
            let shape = Shape(truth.shape.clone());
            if shape.0.len() != model.num_shape() {
                return None;
            }
            let fitted = e * model.joints(&f.state.pose, &f.state.shape)[0];
            let true_root = e * model.joints(&truth.pose, &shape)[0];
            Some((fitted - (true_root + shift)).norm())
        })
        .collect()
}
