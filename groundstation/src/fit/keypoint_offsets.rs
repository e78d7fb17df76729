//! Per-detector keypoint offsets (issue 12): each detector defines its keypoints slightly
//! differently from the body model's joints and landmarks (a detector's "hip" is not the model's
//! hip joint). Modelled as a small 3D offset per detector and keypoint, in the frame of the joint
//! that carries the keypoint ([`KeypointSource::joint`]), shared by every frame of a sequence.
//!
//! * The per-frame objective applies them (`FitConfig::keypoint_offsets`) and holds them: they
//!   are not unknowns of a frame, so a frame's fit cannot trade them against its cameras.
//! * Sequence mode estimates them ([`refine_keypoint_offsets`]) with one Gauss–Newton step on
//!   the offsets with every frame's pose and cameras held, like the shared β, under a zero-mean
//!   Gaussian prior `u·N·‖o/σ_o‖²` (`u` the reprojection term's weight near zero, as for the
//!   camera prior; counted once per frame, see the function). Each keypoint's offset enters only
//!   its own residuals, so the step is one 3×3 solve per keypoint.
//!
//! Gauge: a common offset of every keypoint is (to first order) a shift of the body against its
//! keypoints, i.e. a root shift; a radial one a size change (β). Neither moves a camera: the rig
//! scale gauge and the camera prior act in the per-frame fits, where the offsets are held, and
//! the offsets' prior keeps their common part as small as the data allows.

use aircap_body::keypoints::{KeypointLayout, KeypointSource};
use nalgebra::{Matrix2x3, Matrix3, Vector3};

use super::objective::FrameProblem;
use super::params::FrameState;
use super::robust::geman_mcclure_weight;

/// One detector's offsets: per keypoint of its layout, metres, in the carrier joint's frame
/// (body-model axes at rest: x = the body's left, y = up, z = facing).
#[derive(Debug, Clone, PartialEq)]
pub struct DetectorOffsets {
    pub layout: KeypointLayout,
    pub offsets_m: Vec<Vector3<f64>>,
}

impl DetectorOffsets {
    pub fn zeros(layout: KeypointLayout) -> Self {
        DetectorOffsets {
            layout,
            offsets_m: vec![Vector3::zeros(); layout.len()],
        }
    }
}

/// `src` moved by `offset_m` in its carrier joint's frame. A joint keypoint becomes a landmark
/// on that joint (same point at zero offset, but with the joint's own rotation in its chain).
pub fn offset_source(src: KeypointSource, offset_m: Vector3<f64>) -> KeypointSource {
    match src {
        KeypointSource::Joint(joint) => KeypointSource::Landmark { joint, offset_m },
        KeypointSource::Landmark { joint, offset_m: o } => KeypointSource::Landmark {
            joint,
            offset_m: o + offset_m,
        },
    }
}

/// The sources of `layout` with the offsets of `offsets` for that layout (unchanged when it has
/// none: the default path is exactly the model's).
pub fn apply_offsets(
    layout: KeypointLayout,
    sources: Vec<KeypointSource>,
    offsets: &[DetectorOffsets],
) -> Vec<KeypointSource> {
    match offsets.iter().find(|d| d.layout == layout) {
        None => sources,
        Some(d) => sources
            .into_iter()
            .enumerate()
            .map(|(k, s)| offset_source(s, d.offsets_m.get(k).copied().unwrap_or_else(Vector3::zeros)))
            .collect(),
    }
}

/// Normal equations of one keypoint's offset, summed over frames and views.
#[derive(Clone, Copy)]
struct Block {
    h: Matrix3<f64>,
    g: Vector3<f64>,
}

/// One Gauss–Newton step on every detector's offsets with each frame's state held (the problems
/// are built with the current offsets in their config). Returns the new offsets, one entry per
/// layout in the frames (the current ones for a keypoint nobody saw).
///
/// The prior counts once per frame (weight `u·N/σ_o²`), like the shared β's: the offsets absorb
/// whatever systematic error the model lacks, and that error repeats in every frame, so it must
/// not be allowed to grow with the sequence length.
pub fn refine_keypoint_offsets(problems: &[FrameProblem], states: &[FrameState]) -> Vec<DetectorOffsets> {
    let Some(first) = problems.first() else {
        return Vec::new();
    };
    let cfg = first.config;
    let mut layouts: Vec<KeypointLayout> = problems
        .iter()
        .flat_map(|p| p.obs.views.iter().flat_map(|v| v.detections.iter().map(|d| d.layout)))
        .collect();
    layouts.sort_by_key(|l| l.id());
    layouts.dedup();
    let current: Vec<DetectorOffsets> = layouts
        .iter()
        .map(|&l| {
            cfg.keypoint_offsets
                .iter()
                .find(|d| d.layout == l)
                .cloned()
                .unwrap_or_else(|| DetectorOffsets::zeros(l))
        })
        .collect();
    let zero = Block {
        h: Matrix3::zeros(),
        g: Vector3::zeros(),
    };
    let mut blocks: Vec<Vec<Block>> = layouts.iter().map(|l| vec![zero; l.len()]).collect();
    for (problem, s) in problems.iter().zip(states) {
        problem.for_each_keypoint_residual(s, |layout, k, e, j_point, d_offset, lam| {
            let Some(i) = layouts.iter().position(|&l| l == layout) else {
                return;
            };
            let Some(b) = blocks[i].get_mut(k) else {
                return;
            };
            // ∂(pixel)/∂offset = ∂π/∂X · world_from_body · G_carrier.
            let j: Matrix2x3<f64> = j_point * d_offset;
            let sigma = cfg.sigma_2d_px;
            let w = [
                lam * geman_mcclure_weight(e.x * e.x, sigma),
                lam * geman_mcclure_weight(e.y * e.y, sigma),
            ];
            for (row, (&wr, er)) in w.iter().zip([e.x, e.y]).enumerate() {
                let jr = j.row(row).transpose();
                b.h += wr * jr * jr.transpose();
                b.g += wr * er * jr;
            }
        });
    }
    let unit = cfg.weight_2d * cfg.keypoint_noise_px.powi(2) / cfg.sigma_2d_px.powi(2);
    let prior = unit * problems.len() as f64 / cfg.sigma_keypoint_offset_m.powi(2);
    current
        .into_iter()
        .zip(blocks)
        .map(|(mut d, bs)| {
            for (o, b) in d.offsets_m.iter_mut().zip(bs) {
                let h = b.h + Matrix3::identity() * prior;
                let g = b.g + prior * *o;
                if let Some(chol) = h.cholesky() {
                    *o -= chol.solve(&g);
                }
            }
            d
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::kinematics::Kinematics;
    use aircap_body::{BodyModel, BodyPose, Shape};

    /// `Kinematics::offset_jacobian` is ∂X/∂offset of every source of every layout (joints
    /// become landmarks on their own joint), by central differences.
    #[test]
    fn offset_jacobian_matches_finite_differences() {
        let m = BodyModel::embedded_default();
        let mut pose = BodyPose::rest(24);
        for (j, w) in pose.joint_axis_angle.iter_mut().enumerate() {
            let f = j as f64;
            *w = Vector3::new(0.4 * (0.9 * f).sin(), 0.3 * (1.7 * f).cos(), -0.2 * (0.5 * f).sin());
        }
        let kin = Kinematics::new(&m, &pose, &Shape::zeros(m.num_shape()));
        let o = Vector3::new(0.02, -0.01, 0.03);
        let h = 1e-6;
        for layout in KeypointLayout::ALL {
            for src in m.keypoint_sources(layout) {
                let d = kin.offset_jacobian(src.joint());
                for a in 0..3 {
                    let mut e = Vector3::zeros();
                    e[a] = h;
                    let num = (kin.position(&offset_source(src, o + e)) - kin.position(&offset_source(src, o - e)))
                        / (2.0 * h);
                    assert!((num - d.column(a)).norm() < 1e-8, "{layout:?} {src:?} axis {a}");
                }
            }
        }
    }

    #[test]
    fn no_offsets_leave_the_sources_unchanged_and_zero_offsets_keep_the_points() {
        let m = BodyModel::embedded_default();
        let kin = Kinematics::new(&m, &BodyPose::rest(24), &Shape::zeros(m.num_shape()));
        for layout in KeypointLayout::ALL {
            let src = m.keypoint_sources(layout);
            assert_eq!(apply_offsets(layout, src.clone(), &[]), src);
            let zero = apply_offsets(layout, src.clone(), &[DetectorOffsets::zeros(layout)]);
            for (a, b) in src.iter().zip(&zero) {
                assert_eq!(kin.position(a), kin.position(b));
            }
        }
    }
}
