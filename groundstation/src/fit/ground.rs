//! Ground contact: the lowest sole point of the body rests on the known ground height.
//!
//! Why: every camera error that the fleet shares (GPS altitude bias, common tilt) moves the
//! whole rig and the body together at almost no cost in the images, so the reprojection term
//! cannot see it. People stand on the ground, and the ground height near the capture is known
//! (the take-off point / terrain), which pins the vertical of that shared error.
//!
//! The residual is `e = z_lowest − z_ground` (ENU up, metres) over the heel and toe of both feet.
//! Below the ground (impossible) it is a plain quadratic `λ e²/σ²`; above it a Geman–McClure
//! `λ ρ(e; σ)` so a jump costs at most λ instead of dragging the body down. Both branches agree
//! in value and slope at `e = 0`.

use aircap_body::keypoints::KeypointSource;
use aircap_body::{BodyModel, Shape, joints};
use nalgebra::Vector3;

use super::kinematics::Kinematics;
use super::normal_equations::NormalEquations;
use super::params::Layout;
use super::robust::{geman_mcclure, geman_mcclure_weight};

/// How far in front of the foot joint the toe tip lies, and behind the ankle the heel (rest frame,
/// metres; z = facing).
const TOE_FORWARD_M: f64 = 0.07;
const HEEL_BACK_M: f64 = 0.05;

/// The sole points the body can stand on, as landmarks of the model's ankle and foot joints.
#[derive(Debug, Clone, PartialEq)]
pub struct SolePoints {
    pub points: Vec<KeypointSource>,
}

impl SolePoints {
    /// Heel and toe of both feet, at the sole height of the rest body (lowest mesh vertex at
    /// β = 0, or y = 0 without a mesh). Empty for models outside the SMPL-24 topology.
    pub fn for_model(model: &BodyModel) -> Self {
        if !model.is_smpl24() {
            return SolePoints { points: Vec::new() };
        }
        let shape = Shape::zeros(model.num_shape());
        let rest = model.rest_joints(&shape);
        // The template is the β = 0 mesh (called once per frame problem: no shape products).
        let sole_y_m = model
            .template_vertices()
            .iter()
            .map(|v| v.y)
            .fold(f64::INFINITY, f64::min);
        let sole_y_m = if sole_y_m.is_finite() { sole_y_m } else { 0.0 };
        let at = |joint: usize, forward_m: f64| KeypointSource::Landmark {
            joint,
            offset_m: Vector3::new(0.0, sole_y_m - rest[joint].y, forward_m),
        };
        SolePoints {
            points: vec![
                at(joints::L_ANKLE, -HEEL_BACK_M),
                at(joints::L_FOOT, TOE_FORWARD_M),
                at(joints::R_ANKLE, -HEEL_BACK_M),
                at(joints::R_FOOT, TOE_FORWARD_M),
            ],
        }
    }

    /// Height of the lowest sole point above the ground (ENU metres), `None` without points.
    pub fn lowest_height_m(&self, kin: &Kinematics, ground_height_enu_m: f64) -> Option<f64> {
        self.points
            .iter()
            .map(|p| kin.position(p).z - ground_height_enu_m)
            .min_by(|a, b| a.total_cmp(b))
    }
}

/// Weight λ and scale σ of the ground-contact term.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundWeights {
    pub weight: f64,
    pub sigma_m: f64,
}

/// Adds the ground-contact term for the lowest sole point.
pub fn add_ground_contact(
    soles: &SolePoints,
    kin: &Kinematics,
    ground_height_enu_m: f64,
    w: GroundWeights,
    layout: &Layout,
    ne: &mut NormalEquations,
) {
    let lowest = soles
        .points
        .iter()
        .map(|p| (kin.position(p).z, p))
        .min_by(|a, b| a.0.total_cmp(&b.0));
    let Some((z_m, src)) = lowest else { return };
    let e = z_m - ground_height_enu_m;
    let pj = kin.point_jacobian(src);
    // Row of ∂z/∂x (ENU up is the third component).
    let mut cols = Vec::new();
    let mut jac = Vec::new();
    for k in 0..3 {
        cols.push(Layout::ROOT + k);
        jac.push(pj.d_root[(2, k)]);
    }
    for (j, d) in &pj.d_pose {
        for k in 0..3 {
            cols.push(layout.pose(*j) + k);
            jac.push(d[(2, k)]);
        }
    }
    for k in 0..layout.num_shape.min(pj.d_shape.ncols()) {
        cols.push(layout.shape() + k);
        jac.push(pj.d_shape[(2, k)]);
    }
    let s2 = w.sigma_m * w.sigma_m;
    if e < 0.0 {
        ne.add_quadratic(&cols, &jac, e, w.weight / s2);
    } else {
        let e2 = e * e;
        ne.cost += w.weight * geman_mcclure(e2, w.sigma_m);
        ne.add_row(&cols, &jac, e, w.weight * geman_mcclure_weight(e2, w.sigma_m));
    }
}
