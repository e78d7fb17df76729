//! Keypoint positions in the world and their analytic Jacobians w.r.t. root, pose and shape.
//!
//! With `G_j` the global rotation of joint j's frame, `P_j` its posed position and
//! `A_j = G_parent(j) · J_l(ω_j)` (J_l the SO(3) left Jacobian), a point X riding on joint a's
//! frame moves with every joint j on the chain root…a as `∂X/∂ω_j = −[X − P_j]× A_j`. Rest joints
//! are linear in β, so `∂P_c/∂β = ∂P_parent/∂β + G_parent (B_c − B_parent)` with `B = ∂J/∂β`.

use aircap_body::frames::enu_from_body_model;
use aircap_body::keypoints::KeypointSource;
use aircap_body::rotation::so3_left_jacobian;
use aircap_body::{BodyModel, BodyPose, Shape};
use nalgebra::{Matrix3, Matrix3xX, Vector3};

/// A keypoint in the world (ENU) with its derivatives.
#[derive(Debug, Clone)]
pub struct PointJacobian<'k> {
    pub position_enu_m: Vector3<f64>,
    /// ∂X/∂root (3×3).
    pub d_root: Matrix3<f64>,
    /// (joint, ∂X/∂ω_joint) for every joint that moves the point, from the carrier to the root.
    pub d_pose: Vec<(usize, Matrix3<f64>)>,
    /// ∂X/∂β (3×S), the carrier joint's (borrowed from the [`Kinematics`]).
    pub d_shape: &'k Matrix3xX<f64>,
}

/// Per-frame kinematic quantities reused by every keypoint.
pub struct Kinematics {
    global_rotation: Vec<Matrix3<f64>>,
    joints_m: Vec<Vector3<f64>>,
    /// A_j per joint (body frame).
    a: Vec<Matrix3<f64>>,
    /// ∂P_j/∂β per joint (world frame: `world_from_body · ∂P_j/∂β_body`).
    d_joint_shape_world: Vec<Matrix3xX<f64>>,
    parents: Vec<Option<usize>>,
    world_from_body: Matrix3<f64>,
}

impl Kinematics {
    pub fn new(model: &BodyModel, pose: &BodyPose, shape: &Shape) -> Self {
        let sk = model.skeleton(pose, shape);
        let parents = model.parents().to_vec();
        let ns = model.num_shape();
        let mut a = Vec::with_capacity(parents.len());
        let mut d_joint_shape: Vec<Matrix3xX<f64>> = Vec::with_capacity(parents.len());
        for (j, parent) in parents.iter().enumerate() {
            let w = pose.joint_axis_angle.get(j).copied().unwrap_or_else(Vector3::zeros);
            let jl = so3_left_jacobian(&w);
            match *parent {
                None => {
                    a.push(jl);
                    d_joint_shape.push(Matrix3xX::zeros(ns));
                }
                Some(p) => {
                    a.push(sk.global_rotation[p] * jl);
                    let db: Matrix3xX<f64> = (model.rest_joint_shape_basis(j) - model.rest_joint_shape_basis(p))
                        .fixed_rows::<3>(0)
                        .into_owned();
                    let d = &d_joint_shape[p] + sk.global_rotation[p] * db;
                    d_joint_shape.push(d);
                }
            }
        }
        let world_from_body = enu_from_body_model().to_rotation_matrix().into_inner();
        let d_joint_shape_world = d_joint_shape.iter().map(|d| world_from_body * d).collect();
        Kinematics {
            global_rotation: sk.global_rotation,
            joints_m: sk.joints_m,
            a,
            d_joint_shape_world,
            parents,
            world_from_body,
        }
    }

    /// Posed joints, body-model frame.
    pub fn joints_body_m(&self) -> &[Vector3<f64>] {
        &self.joints_m
    }

    /// ∂X/∂offset (world from the carrier joint's frame, 3×3) of a landmark carried by `joint`:
    /// `world_from_body · G_joint`.
    pub fn offset_jacobian(&self, joint: usize) -> Matrix3<f64> {
        self.world_from_body * self.global_rotation[joint]
    }

    /// A keypoint's world position only.
    pub fn position(&self, src: &KeypointSource) -> Vector3<f64> {
        self.world_from_body * self.body_position(src)
    }

    fn body_position(&self, src: &KeypointSource) -> Vector3<f64> {
        match *src {
            KeypointSource::Joint(j) => self.joints_m[j],
            KeypointSource::Landmark { joint, offset_m } => {
                self.joints_m[joint] + self.global_rotation[joint] * offset_m
            }
        }
    }

    /// A keypoint's world position and Jacobians.
    pub fn point_jacobian(&self, src: &KeypointSource) -> PointJacobian<'_> {
        self.point_jacobian_into(src, Vec::new())
    }

    /// [`Self::point_jacobian`] filling `d_pose` (cleared first): hand the previous keypoint's
    /// vector back to avoid an allocation per keypoint.
    pub fn point_jacobian_into(
        &self,
        src: &KeypointSource,
        mut d_pose: Vec<(usize, Matrix3<f64>)>,
    ) -> PointJacobian<'_> {
        d_pose.clear();
        let x = self.body_position(src);
        let e = &self.world_from_body;
        // The first joint whose rotation moves the point.
        let (first, carrier) = match *src {
            KeypointSource::Joint(j) => (self.parents[j], j),
            KeypointSource::Landmark { joint, .. } => (Some(joint), joint),
        };
        let mut cur = first;
        while let Some(j) = cur {
            let d = -(x - self.joints_m[j]).cross_matrix() * self.a[j];
            d_pose.push((j, e * d));
            cur = self.parents[j];
        }
        PointJacobian {
            position_enu_m: e * x,
            d_root: *e,
            d_pose,
            d_shape: &self.d_joint_shape_world[carrier],
        }
    }
}
