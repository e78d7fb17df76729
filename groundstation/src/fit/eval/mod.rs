//! Evaluation against ground truth (paper Table 1, Figs. 4–5): metrics, tables, plots.

pub mod cameras;
pub mod metrics;
pub mod plots;
pub mod table;

pub use cameras::{RigErrors, rig_errors};
pub use metrics::{FrameErrors, SequenceSummary, frame_errors, summarize};
