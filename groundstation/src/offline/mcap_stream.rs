//! Streaming MCAP reading, memory bounded: one chunk at a time (mcap's `io::MessageReader`
//! over a buffered file), never the whole file. A truncated or corrupt file (a crash, a full
//! disk) is read to its last good record; what could not be read is reported as a [`Skipped`]
//! naming the file, and the time after which data is missing.

use std::fs::File;
use std::io::BufReader;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use aircap_protocol::Timestamp;

use super::error::OfflineError;

/// One message as recorded.
#[derive(Debug, Clone)]
pub struct RawMessage {
    pub topic: String,
    /// Schema name (e.g. `foxglove.CompressedImage`, `aircap.VehicleState`), empty without one.
    pub schema: String,
    pub log_time: Timestamp,
    pub data: Vec<u8>,
}

/// Data the reader could not use: the rest of a damaged file, or one undecodable message.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Skipped {
    pub file: PathBuf,
    /// The channel of an undecodable message; `None` for the unreadable rest of a file.
    pub channel: Option<String>,
    /// The message's time, or for a damaged file the time of its last good message.
    pub time: Option<Timestamp>,
    pub reason: String,
}

impl std::fmt::Display for Skipped {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let t = self.time.map(|t| format!("{:.3} s", t.as_nanos() as f64 * 1e-9));
        match (&self.channel, t) {
            (Some(c), Some(t)) => write!(f, "{}: {c} at {t} (UNIX): {}", self.file.display(), self.reason),
            (Some(c), None) => write!(f, "{}: {c}: {}", self.file.display(), self.reason),
            (None, Some(t)) => write!(
                f,
                "{}: everything after the last good message at {t} (UNIX): {}",
                self.file.display(),
                self.reason
            ),
            (None, None) => write!(f, "{}: the whole file: {}", self.file.display(), self.reason),
        }
    }
}

/// How a pass over one file ended.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamEnd {
    pub messages: u64,
    /// Set when the file ended in an unreadable part.
    pub damaged: Option<Skipped>,
}

/// Calls `visit` for every message of `path` in file order, until it returns `Break` or the
/// file ends. Only a file that cannot be opened at all is an error.
pub fn for_each_message(
    path: &Path,
    mut visit: impl FnMut(RawMessage) -> ControlFlow<()>,
) -> Result<StreamEnd, OfflineError> {
    let file = File::open(path).map_err(|e| OfflineError::Open {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    let reader = mcap::io::MessageReader::new(BufReader::with_capacity(1 << 20, file));
    let mut messages = 0u64;
    let mut last_time: Option<Timestamp> = None;
    for m in reader {
        match m {
            Ok(m) => {
                messages += 1;
                let log_time = Timestamp::from_nanos(m.log_time.min(i64::MAX as u64) as i64);
                last_time = Some(log_time);
                let raw = RawMessage {
                    topic: m.channel.topic.clone(),
                    schema: m.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default(),
                    log_time,
                    data: m.data.into_owned(),
                };
                if visit(raw).is_break() {
                    break;
                }
            }
            Err(e) => {
                return Ok(StreamEnd {
                    messages,
                    damaged: Some(Skipped {
                        file: path.to_path_buf(),
                        channel: None,
                        time: last_time,
                        reason: e.to_string(),
                    }),
                });
            }
        }
    }
    Ok(StreamEnd {
        messages,
        damaged: None,
    })
}
