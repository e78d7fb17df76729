//! `aircap-groundstation`: the operator side and the offline jobs.
//!
//! [`fit`] is the pure fitting core (body fit, pose prior, camera refinement, evaluation);
//! [`operator`] sends operator commands and follows their acknowledgements;
//! [`gui`] is the operator's egui window (binary `aircap-gui`).

pub mod external_files;
pub mod fit;
pub mod gui;
pub mod health_eval;
pub mod keypoints2d;
pub mod offline;
pub mod operator;
pub mod tracking_eval;
