//! Comparing detected keypoints (MediaPipe-33, COCO-17, …) with hil ground truth (included
//! with `#[path]`).

#![allow(dead_code)]

use aircap_body::keypoints::{KeypointLayout, KeypointSource};
use aircap_groundstation::keypoints2d::PersonKeypoints;

/// (MediaPipe-33 index, SMPL-24 joint) for the keypoints that *are* SMPL joints in
/// `aircap_body`'s layout: shoulders, elbows, wrists, hips, knees, ankles.
pub fn joint_pairs() -> Vec<(usize, usize)> {
    joint_pairs_for(KeypointLayout::MediaPipe33)
}

/// (layout index, SMPL-24 joint) for the keypoints of `layout` that are SMPL joints.
pub fn joint_pairs_for(layout: KeypointLayout) -> Vec<(usize, usize)> {
    layout
        .sources()
        .iter()
        .enumerate()
        .filter_map(|(i, s)| match s {
            KeypointSource::Joint(j) => Some((i, *j)),
            KeypointSource::Landmark { .. } => None,
        })
        .collect()
}

/// Pixel error of each joint keypoint against the projected truth joints (None = joint behind
/// the camera).
pub fn joint_errors_px(person: &PersonKeypoints, truth_joints_px: &[Option<[f64; 2]>]) -> Vec<f64> {
    joint_errors_px_for(KeypointLayout::MediaPipe33, person, truth_joints_px)
}

/// [`joint_errors_px`] for keypoints in `layout`.
pub fn joint_errors_px_for(
    layout: KeypointLayout,
    person: &PersonKeypoints,
    truth_joints_px: &[Option<[f64; 2]>],
) -> Vec<f64> {
    joint_pairs_for(layout)
        .into_iter()
        .filter_map(|(m, j)| {
            let t = truth_joints_px.get(j).copied().flatten()?;
            let k = person.keypoints.get(m)?;
            Some((k.x_px - t[0]).hypot(k.y_px - t[1]))
        })
        .collect()
}

pub fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}
