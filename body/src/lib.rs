//! `aircap-body`: articulated human body models for fitting and simulation.
//!
//! - [`BodyModel`]: joints and a skinned mesh as functions of pose and shape (SMPL-style linear
//!   blend skinning). Two sources: [`BodyModel::embedded_default`] (procedural, needs no files and
//!   no licence) and [`BodyModel::load_smpl_npz`] (SMPL-format `.npz`, including the prepared
//!   `models/cache/body/anny_smpl_layout.npz`).
//! - [`joints`]: the SMPL-24 joint set; [`keypoints`]: detector keypoint layouts mapped to it.
//! - [`frames`]: the body-model frame and its one conversion to the world ENU frame.
//! - [`motion`]: motion clips (prepared `.npz` or procedural stand-ins).
//!
//! Pure library: no clocks; the only I/O is reading model/clip files in the loaders.

pub mod error;
pub mod frames;
pub mod joints;
pub mod keypoints;
pub mod model;
pub mod motion;
mod npz_model;
mod npz_read;
mod procedural;
pub mod rotation;

pub use error::BodyError;
pub use model::{BodyModel, BodyPart, BodyPose, LandmarkRegressor, PosedBody, Shape};
pub use motion::{MotionClip, Playback};
