//! Paper Step 4: errors against the reference. Step 1 (the online estimates as recorded) and
//! Step 2 (the offline track) by root-position error; Step 3 by root error, MPJPE, PA-MPJPE and
//! the per-joint e_jp / e_ja of `fit::eval`.

use aircap_body::frames::enu_from_body_model;
use aircap_body::{BodyModel, Shape};
use aircap_protocol::{PersonEstimate, Timestamp, TrackStatus};

use crate::fit::FrameFit;
use crate::fit::eval::{FrameErrors, frame_errors};

use super::reference::Reference;
use super::step2::RefinedImage;

/// Reference samples farther than this from a frame leave it unevaluated.
pub const MAX_REFERENCE_GAP_S: f64 = 0.1;

/// Root errors of a track (metres) and how many points had a reference.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrackErrors {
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

fn push(out: &mut TrackErrors, reference: &Reference, t: Timestamp, p: nalgebra::Vector3<f64>) {
    match reference.at(t, MAX_REFERENCE_GAP_S) {
        Some(truth) => {
            let d = p - truth.root_enu_m;
            out.errors_m.push(d.norm());
            out.horizontal_m.push(d.xy().norm());
        }
        None => out.unevaluated += 1,
    }
}

/// Step 1: every tracking estimate the MAVs recorded online.
pub fn online_errors(estimates: &[PersonEstimate], reference: &Reference) -> TrackErrors {
    let mut out = TrackErrors::default();
    for e in estimates.iter().filter(|e| e.status == TrackStatus::Tracking) {
        push(&mut out, reference, e.stamp, nalgebra::Vector3::from(e.position_enu_m));
    }
    out
}

/// Step 2 at every image time: the forward pass alone and the smoothed track.
pub fn step2_errors(images: &[RefinedImage], reference: &Reference) -> (TrackErrors, TrackErrors) {
    let (mut f, mut s) = (TrackErrors::default(), TrackErrors::default());
    for im in images {
        if let (Some(a), Some(b)) = (&im.filtered, &im.smoothed)
            && a.supported
        {
            push(&mut f, reference, im.stamp, a.position_enu_m);
            push(&mut s, reference, im.stamp, b.position_enu_m);
        }
    }
    (f, s)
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
