//! Pose priors: the licence-free default ([`gaussian`]) and the VPoser decoder ([`vposer`], active through `fit/latent.rs` when the user supplies weights).

pub mod gaussian;
pub mod vposer;

pub use gaussian::{GaussianPosePrior, JointLimit, PriorTraining};
