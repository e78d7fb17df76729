//! The unknowns of one frame and their layout in the solver's parameter vector.
//!
//! `x = [root (3) | joint axis-angles (3·J) | shape β (S) | per camera: δθ (3), δc (3)]`.
//! The body lives in the body-model frame; the world point is `enu_from_body_model · P`. A camera
//! correction acts on the logged pose: `enu_from_optical = exp(δθ)·logged`, `position = logged + δc`
//! (δθ a world-frame axis-angle, δc metres ENU).

use aircap_body::{BodyPose, Shape};
use aircap_protocol::frames::{CameraPose, Rot};
use nalgebra::{DVector, Vector3};

/// Correction of one camera's logged extrinsics.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct CameraCorrection {
    pub rotation_rad: Vector3<f64>,
    pub translation_m: Vector3<f64>,
}

impl CameraCorrection {
    pub fn apply(&self, logged: &CameraPose) -> CameraPose {
        CameraPose {
            position_enu_m: logged.position_enu_m + self.translation_m,
            enu_from_optical: Rot::from_scaled_axis(self.rotation_rad) * logged.enu_from_optical,
        }
    }
}

/// Body and camera unknowns of one frame.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FrameState {
    pub pose: BodyPose,
    pub shape: Shape,
    pub cameras: Vec<CameraCorrection>,
    /// The VPoser latent code when that parameterisation is active (empty otherwise); joints
    /// 1…21 of `pose` are then its decoding.
    pub latent: Vec<f64>,
}

/// Where each block of unknowns sits in the parameter vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    pub num_joints: usize,
    pub num_shape: usize,
    pub num_cameras: usize,
}

impl Layout {
    pub const ROOT: usize = 0;

    pub fn pose(&self, joint: usize) -> usize {
        3 + 3 * joint
    }

    pub fn shape(&self) -> usize {
        3 + 3 * self.num_joints
    }

    pub fn camera(&self, c: usize) -> usize {
        self.shape() + self.num_shape + 6 * c
    }

    pub fn len(&self) -> usize {
        self.camera(self.num_cameras)
    }

    pub fn is_empty(&self) -> bool {
        false
    }

    pub fn pack(&self, s: &FrameState) -> DVector<f64> {
        let mut x = DVector::zeros(self.len());
        x.fixed_rows_mut::<3>(Self::ROOT).copy_from(&s.pose.root_translation_m);
        for j in 0..self.num_joints {
            let w = s.pose.joint_axis_angle.get(j).copied().unwrap_or_else(Vector3::zeros);
            x.fixed_rows_mut::<3>(self.pose(j)).copy_from(&w);
        }
        for k in 0..self.num_shape {
            x[self.shape() + k] = s.shape.0.get(k).copied().unwrap_or(0.0);
        }
        for c in 0..self.num_cameras {
            let cc = s.cameras.get(c).copied().unwrap_or_default();
            x.fixed_rows_mut::<3>(self.camera(c)).copy_from(&cc.rotation_rad);
            x.fixed_rows_mut::<3>(self.camera(c) + 3).copy_from(&cc.translation_m);
        }
        x
    }

    pub fn unpack(&self, x: &DVector<f64>) -> FrameState {
        let v3 = |i: usize| Vector3::new(x[i], x[i + 1], x[i + 2]);
        FrameState {
            pose: BodyPose {
                root_translation_m: v3(Self::ROOT),
                joint_axis_angle: (0..self.num_joints).map(|j| v3(self.pose(j))).collect(),
            },
            shape: Shape((0..self.num_shape).map(|k| x[self.shape() + k]).collect()),
            cameras: (0..self.num_cameras)
                .map(|c| CameraCorrection {
                    rotation_rad: v3(self.camera(c)),
                    translation_m: v3(self.camera(c) + 3),
                })
                .collect(),
            latent: Vec::new(),
        }
    }
}
