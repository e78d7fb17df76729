//! Detector keypoint layouts and where each keypoint sits on an SMPL-24 body.
//!
//! A keypoint is either a model joint or a landmark rigidly attached to a joint's frame (nose,
//! eyes, ears, toes, heels, knuckles): `X = P_joint + G_joint · offset`, with the offset given in
//! the body-model frame at rest (T-pose, facing +z, x = the body's left). Left/right are the
//! person's own, as in every detector's convention.
//!
//! [`KeypointLayout::sources`] uses anthropometric offsets (one table for every body).
//! [`KeypointLayout::sources_for_model`] (= [`BodyModel::keypoint_sources`]) instead takes nose,
//! eyes, ears, big/small toes and heels from the model's mesh regressors when it has them: the
//! landmark of the β = 0 rest mesh, minus the rest position of the joint the table puts it on
//! (head, foot, ankle). At rest every global rotation is the identity, so that difference *is*
//! the joint-frame offset; the vertices averaged are skinned (almost) only to that joint, so the
//! rigid landmark follows the skinned mesh (`body/tests/landmark_regressors.rs` measures how
//! closely). Marks without a regressor next to one that has it (eye corners, mouth, MediaPipe's
//! toe tip) keep their table displacement from it, so one face is not mixed from two head models.

use nalgebra::{Matrix3xX, Vector3};

use crate::Shape;
use crate::joints::*;
use crate::model::{BodyModel, Skeleton};

/// Supported detector layouts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum KeypointLayout {
    /// COCO-17 (MoveNet, most top-down detectors).
    Coco17,
    /// OpenPose BODY_25.
    Body25,
    /// AlphaPose Halpe-26.
    Halpe26,
    /// MediaPipe BlazePose 33.
    MediaPipe33,
}

/// Where a keypoint sits on the body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum KeypointSource {
    Joint(usize),
    Landmark { joint: usize, offset_m: Vector3<f64> },
}

impl KeypointSource {
    /// The joint whose frame carries the keypoint.
    pub fn joint(&self) -> usize {
        match *self {
            KeypointSource::Joint(j) => j,
            KeypointSource::Landmark { joint, .. } => joint,
        }
    }

    /// Position on a posed skeleton (body-model frame).
    pub fn position(&self, sk: &Skeleton) -> Vector3<f64> {
        match *self {
            KeypointSource::Joint(j) => sk.joints_m[j],
            KeypointSource::Landmark { joint, offset_m } => sk.joints_m[joint] + sk.global_rotation[joint] * offset_m,
        }
    }
}

/// COCO-17 keypoint names in their standard order.
pub const COCO17: [&str; 17] = [
    "nose",
    "left_eye",
    "right_eye",
    "left_ear",
    "right_ear",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
];
const BODY25: [&str; 25] = [
    "Nose",
    "Neck",
    "RShoulder",
    "RElbow",
    "RWrist",
    "LShoulder",
    "LElbow",
    "LWrist",
    "MidHip",
    "RHip",
    "RKnee",
    "RAnkle",
    "LHip",
    "LKnee",
    "LAnkle",
    "REye",
    "LEye",
    "REar",
    "LEar",
    "LBigToe",
    "LSmallToe",
    "LHeel",
    "RBigToe",
    "RSmallToe",
    "RHeel",
];
const HALPE26: [&str; 26] = [
    "Nose",
    "LEye",
    "REye",
    "LEar",
    "REar",
    "LShoulder",
    "RShoulder",
    "LElbow",
    "RElbow",
    "LWrist",
    "RWrist",
    "LHip",
    "RHip",
    "LKnee",
    "RKnee",
    "LAnkle",
    "RAnkle",
    "Head",
    "Neck",
    "Hip",
    "LBigToe",
    "RBigToe",
    "LSmallToe",
    "RSmallToe",
    "LHeel",
    "RHeel",
];
const MEDIAPIPE33: [&str; 33] = [
    "nose",
    "left_eye_inner",
    "left_eye",
    "left_eye_outer",
    "right_eye_inner",
    "right_eye",
    "right_eye_outer",
    "left_ear",
    "right_ear",
    "mouth_left",
    "mouth_right",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_pinky",
    "right_pinky",
    "left_index",
    "right_index",
    "left_thumb",
    "right_thumb",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
    "left_heel",
    "right_heel",
    "left_foot_index",
    "right_foot_index",
];

/// Named landmarks (left side; the right one mirrors x).
#[derive(Clone, Copy)]
enum Mark {
    Nose,
    Eye,
    EyeInner,
    EyeOuter,
    Ear,
    Mouth,
    HeadTop,
    BigToe,
    SmallToe,
    Heel,
    ToeTip,
    Pinky,
    Index,
    Thumb,
}

/// A keypoint before it is placed on a particular body.
#[derive(Clone, Copy)]
enum Spec {
    Joint(usize),
    Mark(Mark, bool),
}

fn mark(m: Mark, left: bool) -> Spec {
    Spec::Mark(m, left)
}

/// The mesh regressor a mark is taken from (its name without the `left_`/`right_` side) and the
/// table mark that regressor stands for. Eye corners, mouth and toe tip have no regressor of their
/// own and ride on a neighbour's, with their table displacement from it.
fn mesh_anchor(m: Mark) -> Option<(&'static str, Mark)> {
    Some(match m {
        Mark::Nose | Mark::Mouth => ("nose", Mark::Nose),
        Mark::Eye | Mark::EyeInner | Mark::EyeOuter => ("eye", Mark::Eye),
        Mark::Ear => ("ear", Mark::Ear),
        Mark::BigToe | Mark::ToeTip => ("big_toe", Mark::BigToe),
        Mark::SmallToe => ("small_toe", Mark::SmallToe),
        Mark::Heel => ("heel", Mark::Heel),
        Mark::HeadTop | Mark::Pinky | Mark::Index | Mark::Thumb => return None,
    })
}

/// A mark from the model's mesh regressors, or `None` when the model has no regressor for it.
/// `shape = None` takes the β = 0 rest mesh (precomputed); `Some(β)` the rest mesh of that shape.
fn mesh_mark(model: &BodyModel, m: Mark, left: bool, shape: Option<&Shape>) -> Option<KeypointSource> {
    let (base, anchor) = mesh_anchor(m)?;
    let name = match base {
        "nose" => base.to_string(),
        _ if left => format!("left_{base}"),
        _ => format!("right_{base}"),
    };
    let reg = model.landmark_regressor(&name)?;
    let (KeypointSource::Landmark { joint, offset_m }, KeypointSource::Landmark { offset_m: anchor_m, .. }) =
        (table_mark(m, left), table_mark(anchor, left))
    else {
        return None;
    };
    // Rest mesh and joints: all global rotations are identity there, so the world difference is
    // the offset in the joint's frame. Both are linear in β, so is the offset.
    let (rest_joint_m, landmark_m) = match shape {
        None => (*model.joint_template.get(joint)?, reg.rest_position_m()),
        Some(b) => (model.rest_joint_at(joint, b)?, model.shaped_landmark_m(reg, b)),
    };
    Some(KeypointSource::Landmark {
        joint,
        offset_m: landmark_m - rest_joint_m + (offset_m - anchor_m),
    })
}

/// `∂offset/∂β` (3×S) of a mesh mark's offset: the regressor's shape directions minus the
/// carrier joint's (the table displacement of a ridden mark is constant).
fn mesh_mark_shape_basis(model: &BodyModel, m: Mark, left: bool) -> Option<Matrix3xX<f64>> {
    let (base, _) = mesh_anchor(m)?;
    let name = match base {
        "nose" => base.to_string(),
        _ if left => format!("left_{base}"),
        _ => format!("right_{base}"),
    };
    let reg = model.landmark_regressor(&name)?;
    let KeypointSource::Landmark { joint, .. } = table_mark(m, left) else {
        return None;
    };
    Some(model.landmark_shape_basis(reg) - model.rest_joint_basis_3(joint)?)
}

impl Spec {
    fn table(self) -> KeypointSource {
        match self {
            Spec::Joint(i) => KeypointSource::Joint(i),
            Spec::Mark(m, left) => table_mark(m, left),
        }
    }

    fn on_model(self, model: &BodyModel, shape: Option<&Shape>) -> KeypointSource {
        match self {
            Spec::Mark(m, left) => mesh_mark(model, m, left, shape).unwrap_or_else(|| table_mark(m, left)),
            Spec::Joint(_) => self.table(),
        }
    }
}

/// A mark at its anthropometric (table) offset.
fn table_mark(m: Mark, left: bool) -> KeypointSource {
    let (joint_l, joint_r, o) = match m {
        Mark::Nose => (HEAD, HEAD, [0.0, 0.06, 0.11]),
        Mark::Eye => (HEAD, HEAD, [0.033, 0.1, 0.09]),
        Mark::EyeInner => (HEAD, HEAD, [0.018, 0.1, 0.095]),
        Mark::EyeOuter => (HEAD, HEAD, [0.048, 0.1, 0.08]),
        Mark::Ear => (HEAD, HEAD, [0.075, 0.08, 0.0]),
        Mark::Mouth => (HEAD, HEAD, [0.025, 0.01, 0.1]),
        Mark::HeadTop => (HEAD, HEAD, [0.0, 0.2, 0.0]),
        Mark::BigToe => (L_FOOT, R_FOOT, [-0.02, -0.02, 0.06]),
        Mark::SmallToe => (L_FOOT, R_FOOT, [0.035, -0.02, 0.03]),
        Mark::Heel => (L_ANKLE, R_ANKLE, [0.0, -0.07, -0.06]),
        Mark::ToeTip => (L_FOOT, R_FOOT, [0.0, -0.02, 0.07]),
        Mark::Pinky => (L_HAND, R_HAND, [0.0, 0.0, -0.035]),
        Mark::Index => (L_HAND, R_HAND, [0.01, 0.0, 0.035]),
        Mark::Thumb => (L_WRIST, R_WRIST, [0.05, -0.01, 0.05]),
    };
    let joint = if left { joint_l } else { joint_r };
    let x = if left { o[0] } else { -o[0] };
    KeypointSource::Landmark {
        joint,
        offset_m: Vector3::new(x, o[1], o[2]),
    }
}

fn j(i: usize) -> Spec {
    Spec::Joint(i)
}

impl KeypointLayout {
    pub const ALL: [KeypointLayout; 4] = [
        KeypointLayout::Coco17,
        KeypointLayout::Body25,
        KeypointLayout::Halpe26,
        KeypointLayout::MediaPipe33,
    ];

    pub fn names(&self) -> &'static [&'static str] {
        match self {
            KeypointLayout::Coco17 => &COCO17,
            KeypointLayout::Body25 => &BODY25,
            KeypointLayout::Halpe26 => &HALPE26,
            KeypointLayout::MediaPipe33 => &MEDIAPIPE33,
        }
    }

    pub fn len(&self) -> usize {
        self.names().len()
    }

    pub fn is_empty(&self) -> bool {
        false
    }

    /// A stable lower-case name ("coco17", "body25", "halpe26", "mediapipe33").
    pub fn id(&self) -> &'static str {
        match self {
            KeypointLayout::Coco17 => "coco17",
            KeypointLayout::Body25 => "body25",
            KeypointLayout::Halpe26 => "halpe26",
            KeypointLayout::MediaPipe33 => "mediapipe33",
        }
    }

    pub fn from_id(id: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|l| l.id().eq_ignore_ascii_case(id))
    }

    /// Where each keypoint sits on an SMPL-24 body, in layout order (anthropometric offsets).
    pub fn sources(&self) -> Vec<KeypointSource> {
        self.specs().into_iter().map(Spec::table).collect()
    }

    /// Where each keypoint sits on `model`, in layout order: [`Self::sources`] with the marks the
    /// model's mesh regressors cover taken from its mesh (see the module docs). Models without
    /// regressors, or outside the SMPL-24 topology the joint indices assume, get [`Self::sources`].
    pub fn sources_for_model(&self, model: &BodyModel) -> Vec<KeypointSource> {
        if model.landmark_regressors().is_empty() || !model.is_smpl24() {
            return self.sources();
        }
        self.specs().into_iter().map(|s| s.on_model(model, None)).collect()
    }

    /// [`Self::sources_for_model`] for a body of shape `shape`: the mesh-regressed offsets are
    /// taken on that shape's rest mesh (`o(β) = o₀ + (R·S − B_joint)·β`), so the landmarks follow
    /// the shaped mesh, not the β = 0 one (up to 2 cm apart at |β_k| ≤ 1.5 on the anny body).
    /// Table offsets do not depend on β. Same sources as `sources_for_model` at β = 0.
    pub fn sources_for_model_at(&self, model: &BodyModel, shape: &Shape) -> Vec<KeypointSource> {
        if model.landmark_regressors().is_empty() || !model.is_smpl24() {
            return self.sources();
        }
        self.specs()
            .into_iter()
            .map(|s| s.on_model(model, Some(shape)))
            .collect()
    }

    /// Per keypoint, how the offset of [`Self::sources_for_model_at`] moves with β: `D` (3×S)
    /// with `o(β) = o(0) + D·β` for a mesh-regressed landmark, `None` for a joint or a table
    /// landmark (and for every keypoint on a model without regressors). What a fit with a free β
    /// needs for the landmarks' β-Jacobian `G_joint·D`.
    pub fn shape_basis_for_model(&self, model: &BodyModel) -> Vec<Option<Matrix3xX<f64>>> {
        if model.landmark_regressors().is_empty() || !model.is_smpl24() {
            return vec![None; self.len()];
        }
        self.specs()
            .into_iter()
            .map(|s| match s {
                Spec::Mark(m, left) => mesh_mark_shape_basis(model, m, left),
                Spec::Joint(_) => None,
            })
            .collect()
    }

    fn specs(&self) -> Vec<Spec> {
        use Mark::*;
        let limbs_coco = [
            j(L_SHOULDER),
            j(R_SHOULDER),
            j(L_ELBOW),
            j(R_ELBOW),
            j(L_WRIST),
            j(R_WRIST),
            j(L_HIP),
            j(R_HIP),
            j(L_KNEE),
            j(R_KNEE),
            j(L_ANKLE),
            j(R_ANKLE),
        ];
        match self {
            KeypointLayout::Coco17 => {
                let mut v = vec![
                    mark(Nose, true),
                    mark(Eye, true),
                    mark(Eye, false),
                    mark(Ear, true),
                    mark(Ear, false),
                ];
                v.extend(limbs_coco);
                v
            }
            KeypointLayout::Halpe26 => {
                let mut v = vec![
                    mark(Nose, true),
                    mark(Eye, true),
                    mark(Eye, false),
                    mark(Ear, true),
                    mark(Ear, false),
                ];
                v.extend(limbs_coco);
                v.extend([
                    mark(HeadTop, true),
                    j(NECK),
                    j(PELVIS),
                    mark(BigToe, true),
                    mark(BigToe, false),
                    mark(SmallToe, true),
                    mark(SmallToe, false),
                    mark(Heel, true),
                    mark(Heel, false),
                ]);
                v
            }
            KeypointLayout::Body25 => vec![
                mark(Nose, true),
                j(NECK),
                j(R_SHOULDER),
                j(R_ELBOW),
                j(R_WRIST),
                j(L_SHOULDER),
                j(L_ELBOW),
                j(L_WRIST),
                j(PELVIS),
                j(R_HIP),
                j(R_KNEE),
                j(R_ANKLE),
                j(L_HIP),
                j(L_KNEE),
                j(L_ANKLE),
                mark(Eye, false),
                mark(Eye, true),
                mark(Ear, false),
                mark(Ear, true),
                mark(BigToe, true),
                mark(SmallToe, true),
                mark(Heel, true),
                mark(BigToe, false),
                mark(SmallToe, false),
                mark(Heel, false),
            ],
            KeypointLayout::MediaPipe33 => {
                let mut v = vec![
                    mark(Nose, true),
                    mark(EyeInner, true),
                    mark(Eye, true),
                    mark(EyeOuter, true),
                    mark(EyeInner, false),
                    mark(Eye, false),
                    mark(EyeOuter, false),
                    mark(Ear, true),
                    mark(Ear, false),
                    mark(Mouth, true),
                    mark(Mouth, false),
                ];
                v.extend(limbs_coco[..6].iter().copied());
                v.extend([
                    mark(Pinky, true),
                    mark(Pinky, false),
                    mark(Index, true),
                    mark(Index, false),
                    mark(Thumb, true),
                    mark(Thumb, false),
                ]);
                v.extend(limbs_coco[6..].iter().copied());
                v.extend([
                    mark(Heel, true),
                    mark(Heel, false),
                    mark(ToeTip, true),
                    mark(ToeTip, false),
                ]);
                v
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_layout_maps_every_keypoint_and_sides_match() {
        for layout in KeypointLayout::ALL {
            let names = layout.names();
            let src = layout.sources();
            assert_eq!(names.len(), src.len(), "{layout:?}");
            for (name, s) in names.iter().zip(&src) {
                let joint_name = SMPL24_NAMES[s.joint()];
                // Names like "LShoulder"/"left_shoulder" must land on L_ joints, "R…" on R_ joints.
                let side_l = name.starts_with("left")
                    || (name.starts_with('L') && name.as_bytes().get(1).is_some_and(|c| c.is_ascii_uppercase()));
                let side_r = name.starts_with("right")
                    || (name.starts_with('R') && name.as_bytes().get(1).is_some_and(|c| c.is_ascii_uppercase()));
                if side_l && !matches!(s, KeypointSource::Landmark { joint: HEAD, .. }) {
                    assert!(joint_name.starts_with("L_"), "{layout:?} {name} -> {joint_name}");
                }
                if side_r && !matches!(s, KeypointSource::Landmark { joint: HEAD, .. }) {
                    assert!(joint_name.starts_with("R_"), "{layout:?} {name} -> {joint_name}");
                }
                if let KeypointSource::Landmark { joint: HEAD, offset_m } = s {
                    if side_l {
                        assert!(offset_m.x > 0.0, "{layout:?} {name}");
                    }
                    if side_r {
                        assert!(offset_m.x < 0.0, "{layout:?} {name}");
                    }
                }
            }
        }
        assert_eq!(KeypointLayout::from_id("BODY25"), Some(KeypointLayout::Body25));
    }
}
