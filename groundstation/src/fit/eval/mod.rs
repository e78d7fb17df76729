//! Evaluation against ground truth (paper Table 1, Figs. 4–5): metrics, tables, plots.

pub mod metrics;
pub mod plots;
pub mod table;

pub use metrics::{FrameErrors, SequenceSummary, frame_errors, summarize};
