//! Typed errors of the offline job: each names the file, channel or time that was wrong.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum OfflineError {
    #[error("session folder {path}: {reason}")]
    Session { path: PathBuf, reason: String },
    #[error("{path}: cannot open: {reason}")]
    Open { path: PathBuf, reason: String },
    #[error("{path}: MAV {mav} recorded no usable camera calibration ({channel}); its images cannot be used")]
    MissingCalibration {
        path: PathBuf,
        mav: u16,
        channel: &'static str,
    },
    #[error("--range {range}: {reason}")]
    Range { range: String, reason: String },
    #[error("reference {path}: {reason}")]
    Reference { path: PathBuf, reason: String },
    #[error("models: {0}")]
    Models(String),
    #[error("writing {path}: {reason}")]
    Output { path: PathBuf, reason: String },
    #[error("nothing to fit: {0}")]
    NothingToFit(String),
}

impl OfflineError {
    pub fn output(path: &std::path::Path, e: impl std::fmt::Display) -> Self {
        OfflineError::Output {
            path: path.to_path_buf(),
            reason: e.to_string(),
        }
    }
}
