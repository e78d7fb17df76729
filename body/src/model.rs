//! The body model: SMPL-style shaped template, joint regression and linear blend skinning.
//!
//! Conventions (all in the body-model frame, see [`crate::frames`]):
//! - [`BodyPose::joint_axis_angle`] holds one local rotation per joint (axis × angle, radians),
//!   `[0]` being the global orientation, each rotating its subtree about the joint's rest position.
//! - [`BodyPose::root_translation_m`] is **where the root (pelvis) joint ends up**. SMPL's `transl`
//!   is instead an offset added after skinning; `root = transl + J_0(β)` converts.

use nalgebra::{DMatrix, DVector, Matrix3, Matrix3xX, Vector3};

use crate::rotation::matrix_from_axis_angle;

/// Shape coefficients β. Missing trailing components count as 0, extra ones are ignored.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Shape(pub Vec<f64>);

impl Shape {
    pub fn zeros(n: usize) -> Self {
        Shape(vec![0.0; n])
    }

    fn get(&self, k: usize) -> f64 {
        self.0.get(k).copied().unwrap_or(0.0)
    }
}

/// A pose: root position and one local axis-angle rotation per joint.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BodyPose {
    /// Position of the root (pelvis) joint, body-model frame, metres.
    pub root_translation_m: Vector3<f64>,
    /// Local rotations, `[0]` = global orientation; missing trailing joints count as identity.
    pub joint_axis_angle: Vec<Vector3<f64>>,
}

impl BodyPose {
    /// The rest pose (all rotations identity) with the root at the origin.
    pub fn rest(num_joints: usize) -> Self {
        BodyPose {
            root_translation_m: Vector3::zeros(),
            joint_axis_angle: vec![Vector3::zeros(); num_joints],
        }
    }

    /// Joint `j`'s local axis-angle rotation (zero for a joint the pose does not list).
    pub fn rotation(&self, j: usize) -> Vector3<f64> {
        self.joint_axis_angle.get(j).copied().unwrap_or_else(Vector3::zeros)
    }
}

/// What covers a mesh vertex (for rendering a person's appearance).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BodyPart {
    Skin,
    Hair,
    Shirt,
    Trousers,
    Shoes,
}

impl BodyPart {
    /// The numeric label used in `.npz` files (`vertex_part` key).
    pub fn from_label(label: i64) -> Option<Self> {
        Some(match label {
            0 => BodyPart::Skin,
            1 => BodyPart::Hair,
            2 => BodyPart::Shirt,
            3 => BodyPart::Trousers,
            4 => BodyPart::Shoes,
            _ => return None,
        })
    }

    pub fn label(self) -> i64 {
        match self {
            BodyPart::Skin => 0,
            BodyPart::Hair => 1,
            BodyPart::Shirt => 2,
            BodyPart::Trousers => 3,
            BodyPart::Shoes => 4,
        }
    }

    /// A default covering for the body segment driven by an SMPL-24 joint.
    pub fn for_smpl24_joint(j: usize) -> Self {
        use crate::joints::*;
        match j {
            L_ANKLE | R_ANKLE | L_FOOT | R_FOOT => BodyPart::Shoes,
            PELVIS | L_HIP | R_HIP | L_KNEE | R_KNEE => BodyPart::Trousers,
            SPINE1 | SPINE2 | SPINE3 | L_COLLAR | R_COLLAR | L_SHOULDER | R_SHOULDER => BodyPart::Shirt,
            _ => BodyPart::Skin,
        }
    }
}

/// A posed body, body-model frame.
#[derive(Debug, Clone, PartialEq)]
pub struct PosedBody {
    pub joints_m: Vec<Vector3<f64>>,
    pub vertices_m: Vec<Vector3<f64>>,
}

/// Global joint transforms of a posed skeleton.
#[derive(Debug, Clone)]
pub struct Skeleton {
    /// Rotation of each joint's frame relative to the body-model frame (`G_j`).
    pub global_rotation: Vec<Matrix3<f64>>,
    /// Posed joint positions (`P_j`).
    pub joints_m: Vec<Vector3<f64>>,
    /// Rest joint positions for the shape used (`J_j(β)`).
    pub rest_joints_m: Vec<Vector3<f64>>,
}

/// An articulated body model with a skinned mesh.
#[derive(Debug, Clone)]
pub struct BodyModel {
    pub(crate) name: String,
    pub(crate) joint_names: Vec<String>,
    pub(crate) parents: Vec<Option<usize>>,
    pub(crate) v_template: Vec<Vector3<f64>>,
    /// Per vertex a 3×S block of shape directions.
    pub(crate) shapedirs: Vec<DMatrix<f64>>,
    /// Per vertex a 3×(9·(J−1)) block of pose-corrective directions, if the model has them.
    pub(crate) posedirs: Option<Vec<DMatrix<f64>>>,
    pub(crate) faces: Vec<[u32; 3]>,
    /// Sparse skinning weights per vertex: (joint, weight), weights summing to 1.
    pub(crate) weights: Vec<Vec<(usize, f64)>>,
    /// Rest joints at β = 0 and their 3×S shape directions (joint regressor applied once).
    pub(crate) joint_template: Vec<Vector3<f64>>,
    pub(crate) joint_shapedirs: Vec<DMatrix<f64>>,
    pub(crate) vertex_parts: Vec<BodyPart>,
    pub(crate) num_shape: usize,
    /// Named landmarks regressed from mesh vertices (the file's `coco_regressor` /
    /// `coco_foot_regressor`); empty when the model has none.
    pub(crate) landmark_regressors: Vec<LandmarkRegressor>,
}

/// A landmark (nose, eye, big toe…) as a fixed weighted average of mesh vertices, like
/// `J_regressor` rows for joints: it follows the mesh under any pose and shape.
#[derive(Debug, Clone, PartialEq)]
pub struct LandmarkRegressor {
    /// Detector-style name as stored in the file (`"nose"`, `"left_eye"`, `"left_big_toe"`…).
    pub name: String,
    /// The non-zero (vertex, weight) entries; the weights sum to 1 (checked by the loader), so
    /// the landmark moves with the vertices it averages.
    pub weights: Vec<(usize, f64)>,
    /// The landmark on the model's β = 0 rest mesh, computed once at load: keypoint sources are
    /// rebuilt on every objective evaluation, and some rows average thousands of vertices.
    pub(crate) rest_m: Vector3<f64>,
}

impl LandmarkRegressor {
    /// The landmark on the model's β = 0 rest mesh (body-model frame).
    pub fn rest_position_m(&self) -> Vector3<f64> {
        self.rest_m
    }

    /// The landmark on a vertex set (rest, shaped or posed); out-of-range vertices count as absent.
    pub fn apply(&self, vertices_m: &[Vector3<f64>]) -> Vector3<f64> {
        self.weights.iter().fold(Vector3::zeros(), |acc, &(v, w)| {
            acc + vertices_m.get(v).map_or_else(Vector3::zeros, |p| w * p)
        })
    }
}

impl BodyModel {
    /// A human-readable name of the model's source ("embedded-default", a file name…).
    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn num_joints(&self) -> usize {
        self.joint_names.len()
    }

    pub fn joint_names(&self) -> &[String] {
        &self.joint_names
    }

    pub fn parents(&self) -> &[Option<usize>] {
        &self.parents
    }

    /// Number of shape coefficients β the model has.
    pub fn num_shape(&self) -> usize {
        self.num_shape
    }

    pub fn faces(&self) -> &[[u32; 3]] {
        &self.faces
    }

    pub fn num_vertices(&self) -> usize {
        self.v_template.len()
    }

    /// The rest mesh at β = 0 (`shaped_vertices` of zero shape, without the shape products).
    pub fn template_vertices(&self) -> &[Vector3<f64>] {
        &self.v_template
    }

    /// The covering of a vertex; an out-of-range index gives [`BodyPart::Skin`].
    pub fn vertex_part(&self, v: usize) -> BodyPart {
        self.vertex_parts.get(v).copied().unwrap_or(BodyPart::Skin)
    }

    /// Vertex `v`'s skinning weights, (joint, weight) summing to 1; empty past the last vertex.
    pub fn skinning_weights(&self, v: usize) -> &[(usize, f64)] {
        self.weights.get(v).map(Vec::as_slice).unwrap_or(&[])
    }

    pub fn has_pose_blend_shapes(&self) -> bool {
        self.posedirs.is_some()
    }

    /// Landmarks the model regresses from its mesh (empty for the embedded default and for
    /// SMPL files without `coco_regressor` / `coco_foot_regressor`).
    pub fn landmark_regressors(&self) -> &[LandmarkRegressor] {
        &self.landmark_regressors
    }

    /// The regressor of a named landmark (`"nose"`, `"left_heel"`…), if the model has one.
    pub fn landmark_regressor(&self, name: &str) -> Option<&LandmarkRegressor> {
        self.landmark_regressors.iter().find(|r| r.name == name)
    }

    /// Where each keypoint of `layout` sits on this body, in layout order: like
    /// [`KeypointLayout::sources`], but nose, eyes, ears, toes and heels come from the model's
    /// mesh regressors when it has them (rigid offsets from the rest mesh, see
    /// [`crate::keypoints`]). Same type, so fitting Jacobians are unchanged in form.
    ///
    /// [`KeypointLayout::sources`]: crate::keypoints::KeypointLayout::sources
    pub fn keypoint_sources(&self, layout: crate::keypoints::KeypointLayout) -> Vec<crate::keypoints::KeypointSource> {
        layout.sources_for_model(self)
    }

    /// [`Self::keypoint_sources`] for a body of shape `shape`: mesh-regressed landmark offsets
    /// taken on that shape's rest mesh, so they follow β (see
    /// [`KeypointLayout::sources_for_model_at`]).
    ///
    /// [`KeypointLayout::sources_for_model_at`]: crate::keypoints::KeypointLayout::sources_for_model_at
    pub fn keypoint_sources_at(
        &self,
        layout: crate::keypoints::KeypointLayout,
        shape: &Shape,
    ) -> Vec<crate::keypoints::KeypointSource> {
        layout.sources_for_model_at(self, shape)
    }

    /// Per keypoint of `layout`, `∂offset/∂β` (3×S) of a mesh-regressed landmark's offset
    /// (`o(β) = o₀ + D·β`, see [`KeypointLayout::shape_basis_for_model`]); `None` for joints and
    /// table landmarks, all `None` on models without regressors.
    ///
    /// [`KeypointLayout::shape_basis_for_model`]: crate::keypoints::KeypointLayout::shape_basis_for_model
    pub fn keypoint_shape_basis(&self, layout: crate::keypoints::KeypointLayout) -> Vec<Option<Matrix3xX<f64>>> {
        layout.shape_basis_for_model(self)
    }

    /// The rest position of joint `j` for a shape; `None` when out of range.
    pub(crate) fn rest_joint_at(&self, j: usize, shape: &Shape) -> Option<Vector3<f64>> {
        let b = self.shape_vector(shape);
        Some(self.joint_template.get(j)? + self.joint_shapedirs.get(j)? * &b)
    }

    /// A landmark on the rest mesh of `shape`, from its vertices alone (no full mesh shaped).
    pub(crate) fn shaped_landmark_m(&self, reg: &LandmarkRegressor, shape: &Shape) -> Vector3<f64> {
        let b = self.shape_vector(shape);
        reg.weights.iter().fold(Vector3::zeros(), |acc, &(v, w)| {
            match (self.v_template.get(v), self.shapedirs.get(v)) {
                (Some(t), Some(d)) => acc + w * (t + d * &b),
                _ => acc,
            }
        })
    }

    /// ∂(landmark on the rest mesh)/∂β (3×S): the regressor applied to the shape directions.
    pub(crate) fn landmark_shape_basis(&self, reg: &LandmarkRegressor) -> Matrix3xX<f64> {
        let mut d = Matrix3xX::zeros(self.num_shape);
        for &(v, w) in &reg.weights {
            if let Some(sd) = self.shapedirs.get(v) {
                d += w * sd.fixed_rows::<3>(0);
            }
        }
        d
    }

    /// ∂J_j/∂β of rest joint `j` as a 3×S matrix; `None` when out of range.
    pub(crate) fn rest_joint_basis_3(&self, j: usize) -> Option<Matrix3xX<f64>> {
        Some(self.joint_shapedirs.get(j)?.fixed_rows::<3>(0).into_owned())
    }

    /// Whether the joints are the SMPL-24 set in SMPL order.
    pub fn is_smpl24(&self) -> bool {
        crate::joints::is_smpl24(&self.joint_names, &self.parents)
    }

    fn shape_vector(&self, shape: &Shape) -> DVector<f64> {
        DVector::from_fn(self.num_shape, |k, _| shape.get(k))
    }

    /// Rest joint positions for a shape (body-model frame, model's own placement).
    pub fn rest_joints(&self, shape: &Shape) -> Vec<Vector3<f64>> {
        let b = self.shape_vector(shape);
        self.joint_template
            .iter()
            .zip(&self.joint_shapedirs)
            .map(|(j, d)| j + d * &b)
            .collect()
    }

    /// ∂J_j/∂β (3×S) of the rest joint `j`; rest joints are linear in β.
    pub fn rest_joint_shape_basis(&self, j: usize) -> &DMatrix<f64> {
        &self.joint_shapedirs[j]
    }

    /// Rest-pose vertices for a shape, before any posing.
    pub fn shaped_vertices(&self, shape: &Shape) -> Vec<Vector3<f64>> {
        let b = self.shape_vector(shape);
        self.v_template
            .iter()
            .zip(&self.shapedirs)
            .map(|(v, d)| v + d * &b)
            .collect()
    }

    /// Height of the lowest rest vertex below the root joint (positive metres): the root height
    /// at which the rest-pose body stands on a floor at y = 0.
    pub fn standing_root_height_m(&self, shape: &Shape) -> f64 {
        let root = self.rest_joints(shape)[0];
        let min_y = self
            .shaped_vertices(shape)
            .iter()
            .map(|v| v.y)
            .fold(f64::INFINITY, f64::min);
        if min_y.is_finite() { root.y - min_y } else { 0.0 }
    }

    /// Forward kinematics: global rotations and posed joint positions.
    pub fn skeleton(&self, pose: &BodyPose, shape: &Shape) -> Skeleton {
        let rest = self.rest_joints(shape);
        let n = rest.len();
        let mut g = Vec::with_capacity(n);
        let mut p = Vec::with_capacity(n);
        for j in 0..n {
            let r = matrix_from_axis_angle(&pose.rotation(j));
            match self.parents[j] {
                None => {
                    g.push(r);
                    p.push(pose.root_translation_m);
                }
                Some(par) => {
                    let gp: Matrix3<f64> = g[par];
                    let pj = p[par] + gp * (rest[j] - rest[par]);
                    g.push(gp * r);
                    p.push(pj);
                }
            }
        }
        Skeleton {
            global_rotation: g,
            joints_m: p,
            rest_joints_m: rest,
        }
    }

    /// Posed joint positions only (no mesh): the fitting hot path.
    pub fn joints(&self, pose: &BodyPose, shape: &Shape) -> Vec<Vector3<f64>> {
        self.skeleton(pose, shape).joints_m
    }

    /// Posed joints and mesh: LBS, plus pose blend shapes when the model has them.
    pub fn pose(&self, pose: &BodyPose, shape: &Shape) -> PosedBody {
        let sk = self.skeleton(pose, shape);
        let mut verts = self.shaped_vertices(shape);
        if let Some(posedirs) = &self.posedirs {
            // SMPL's pose feature: (R_j − I) of every non-root joint, row-major.
            let n = self.num_joints();
            let mut feat = DVector::zeros(9 * (n - 1));
            for j in 1..n {
                let r = matrix_from_axis_angle(&pose.rotation(j)) - Matrix3::identity();
                for a in 0..3 {
                    for b in 0..3 {
                        feat[9 * (j - 1) + 3 * a + b] = r[(a, b)];
                    }
                }
            }
            for (v, d) in verts.iter_mut().zip(posedirs) {
                *v += d * &feat;
            }
        }
        let vertices_m = verts
            .iter()
            .zip(&self.weights)
            .map(|(v, ws)| {
                ws.iter().fold(Vector3::zeros(), |acc, &(j, w)| {
                    acc + w * (sk.global_rotation[j] * (v - sk.rest_joints_m[j]) + sk.joints_m[j])
                })
            })
            .collect();
        PosedBody {
            joints_m: sk.joints_m,
            vertices_m,
        }
    }
}

impl BodyModel {
    /// The procedural default body (no files, no licence); see the crate docs.
    pub fn embedded_default() -> BodyModel {
        crate::procedural::embedded_default()
    }

    /// Loads an SMPL-format `.npz` (SMPL itself, or the prepared anny file in the same layout).
    pub fn load_smpl_npz(path: &std::path::Path) -> Result<BodyModel, crate::BodyError> {
        crate::npz_model::load(path)
    }
}
