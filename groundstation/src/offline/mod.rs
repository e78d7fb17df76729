//! The offline job (`aircap-gs fit`): a session's recordings → fitted 3D motion (paper
//! Steps 2–4). See docs/offline.md.
//!
//! Input: [`session`] (one MCAP per MAV, read by [`mcap_stream`] one chunk at a time;
//! [`channels`] decodes them), [`reference`] (hil truth). Pure cores: [`fleet_smoother`]
//! (fleet CDT filter + RTS), [`step2`] (projection, ROIs, corrected extrinsics), [`step3`]
//! (fit variants over `fit::sync` frames, block by block: [`blocks`]), [`part`] (a run's
//! results, merged across shards), [`evaluate`], [`bvh`], [`range`], [`poses`].
//! Shells: [`images`] (the image pass), [`keypoint_cache`], [`outputs`], [`report`], [`job`].

pub mod blocks;
pub mod bvh;
pub mod channels;
pub mod detect_stage;
pub mod detection_cache;
pub mod error;
pub mod evaluate;
pub mod evaluation_out;
pub mod fleet_smoother;
pub mod frame_rate;
pub mod glb;
pub mod images;
pub mod job;
pub mod keypoint_cache;
pub mod keypoints_stage;
pub mod mcap_stream;
pub mod outputs;
pub mod overlay;
pub mod overlay_images;
pub mod overlay_video;
pub mod part;
pub mod poses;
pub mod progress_lines;
pub mod range;
pub mod reference;
pub mod report;
pub mod result_mcap;
pub mod session;
pub mod step2;
pub mod step3;

pub use blocks::Shard;
pub use error::OfflineError;
pub use job::{FitJob, Ground, JobSummary, RunOutcome, merge, run};
pub use keypoints_stage::{DEFAULT_FAMILIES, KeypointFamily};
pub use range::{RelativeRange, TimeRange};
