//! The offline fitting core (paper Step 3, improved): body pose and shape plus camera
//! corrections from multi-view 2D keypoints. Pure, deterministic library code: data in, data out.
//!
//! - [`objective`]: the per-frame objective (robust reprojection, camera prior on rotation and
//!   translation, pose/shape priors, temporal anchors, [`ground`] contact) with analytic derivatives ([`kinematics`]).
//! - [`lm`] (ours) and [`adam`] (the paper's schedule) minimise it; [`frame_fit`] drives a frame,
//!   [`sequence`] a whole recording (one β, temporal smoothness, optionally the detectors'
//!   [`keypoint_offsets`]).
//! - [`sync`] builds frames from unsynchronised cameras; [`eval`] scores against ground truth;
//!   [`synthetic`] makes seeded multi-view test data.
//!
//! See docs/fitting.md for the method, parameters and measured accuracy/speed.

pub mod adam;
pub mod camera_prior;
pub mod config;
pub mod eval;
pub mod external;
pub mod frame_fit;
pub mod ground;
pub mod height;
pub mod holdout;
pub mod init;
pub mod keypoint_offsets;
pub mod kinematics;
pub mod latent;
pub mod lm;
pub mod normal_equations;
pub mod objective;
pub mod observation;
pub mod ordered_cholesky;
pub mod params;
pub mod prior;
pub mod reprojection;
pub mod robust;
pub mod sequence;
pub mod sync;
pub mod synthetic;

pub use config::{CameraPriorModel, FitConfig};
pub use frame_fit::{FrameFit, FrameFitter, Solver};
pub use observation::{Detection, FrameObservation, Keypoint2d, PoseAccuracy, View};
pub use params::{CameraCorrection, FrameState, Layout};
