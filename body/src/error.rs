//! Typed errors of the loaders.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum BodyError {
    #[error("cannot read {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path} is not a readable .npz archive: {reason}")]
    NotNpz { path: PathBuf, reason: String },
    #[error("{path}: missing key `{key}`")]
    MissingKey { path: PathBuf, key: String },
    #[error("{path}: key `{key}` has shape {found:?}, expected {expected}")]
    BadShape {
        path: PathBuf,
        key: String,
        found: Vec<usize>,
        expected: String,
    },
    #[error("{path}: key `{key}` cannot be read: {reason}")]
    BadArray { path: PathBuf, key: String, reason: String },
    #[error("{path}: key `{key}` holds an invalid value: {reason}")]
    BadValue { path: PathBuf, key: String, reason: String },
}
