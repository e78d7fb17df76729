//! Recovery of a recording that did not finish (killed recorder, power loss, full disk), like
//! `mcap recover`: every complete message up to the first torn or corrupt record is copied,
//! with its channel, schema, times and sequence, into a fresh file with a summary (chunk
//! indexes, statistics) and footer, which then replaces the original atomically.
//!
//! Runs on the next recorder start for the files beside the new one
//! ([`spawn_recover_dir`]) and by hand (`aircap-companion recover FILE…`). A file another
//! recorder still has locked is left alone. Memory stays at one chunk; the copy needs as much
//! free disk as the recovered data (without it, the original stays as it is: it is readable
//! up to its last commit anyway, see `commit_file`).

use std::collections::HashSet;
use std::fs::File;
use std::io::{BufWriter, Read, Seek, Write};
use std::path::{Path, PathBuf};

use mcap::records::{Record, op};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};

/// No record we write comes near this (chunks are a few MiB); a torn length (`u64::MAX`) would
/// otherwise ask for an impossible buffer.
const RECORD_LENGTH_LIMIT: usize = 256 << 20;

#[derive(Debug, thiserror::Error)]
pub enum RecoverError {
    #[error("{path}: {reason}")]
    Io { path: String, reason: String },
    #[error("{path}: not an MCAP file (no magic at the start)")]
    NotMcap { path: String },
    #[error("{path}: another recorder holds the file (still recording)")]
    Locked { path: String },
}

/// The state of a recording on disk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileState {
    /// Ends with a footer that points at a summary: nothing to do.
    Finished,
    /// Ends with a footer without a summary (a recorder's provisional trailer): readable
    /// linearly; recovery adds the summary.
    NoSummary,
    /// Anything else: the tail is torn (or the file is empty).
    Torn,
}

#[derive(Debug, Clone, PartialEq)]
pub struct RecoveryReport {
    pub path: PathBuf,
    pub before: FileState,
    pub messages: u64,
    pub channels: usize,
    /// Sizes of the original and the recovered file.
    pub bytes_before: u64,
    pub bytes_after: u64,
    /// Why reading stopped before the end, if it did.
    pub stopped_by: Option<String>,
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> RecoverError {
    RecoverError::Io {
        path: path.display().to_string(),
        reason: e.to_string(),
    }
}

/// What the last bytes of the file say.
pub fn file_state(path: &Path) -> Result<FileState, RecoverError> {
    let bytes_len = std::fs::metadata(path).map_err(|e| io_err(path, e))?.len();
    // Footer record (9 + 20) + magic.
    const TAIL: u64 = 37;
    if bytes_len < 8 + TAIL {
        return Ok(FileState::Torn);
    }
    let mut f = File::open(path).map_err(|e| io_err(path, e))?;
    let mut tail = [0u8; TAIL as usize];
    use std::io::SeekFrom;
    f.seek(SeekFrom::End(-(TAIL as i64))).map_err(|e| io_err(path, e))?;
    f.read_exact(&mut tail).map_err(|e| io_err(path, e))?;
    if &tail[29..] != mcap::MAGIC || tail[0] != op::FOOTER || tail[1..9] != 20u64.to_le_bytes() {
        return Ok(FileState::Torn);
    }
    let summary_start = u64::from_le_bytes(tail[9..17].try_into().expect("8 bytes"));
    Ok(if summary_start == 0 {
        FileState::NoSummary
    } else {
        FileState::Finished
    })
}

/// Recover `path` in place when it is not [`FileState::Finished`]; `Ok(None)` when it is.
pub fn recover_file(path: &Path) -> Result<Option<RecoveryReport>, RecoverError> {
    let lock = File::open(path).map_err(|e| io_err(path, e))?;
    match lock.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            return Err(RecoverError::Locked {
                path: path.display().to_string(),
            });
        }
        Err(std::fs::TryLockError::Error(e)) => return Err(io_err(path, e)),
    }
    let before = file_state(path)?;
    if before == FileState::Finished {
        return Ok(None);
    }
    let tmp = path.with_extension("mcap.recovering");
    let result = copy_messages(path, &tmp, before);
    match result {
        Ok(report) => {
            std::fs::rename(&tmp, path).map_err(|e| io_err(path, e))?;
            if let Some(dir) = path.parent()
                && let Ok(d) = File::open(if dir.as_os_str().is_empty() {
                    Path::new(".")
                } else {
                    dir
                })
            {
                let _ = d.sync_all();
            }
            drop(lock);
            Ok(Some(report))
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

fn copy_messages(path: &Path, tmp: &Path, before: FileState) -> Result<RecoveryReport, RecoverError> {
    let total_len = std::fs::metadata(path).map_err(|e| io_err(path, e))?.len();
    let input = File::open(path).map_err(|e| io_err(path, e))?;
    let out = File::create(tmp).map_err(|e| io_err(tmp, e))?;
    let (copied, out) = match copy_recoverable(input, BufWriter::with_capacity(1 << 20, out)) {
        Ok(c) => c,
        Err(CopyError::NotMcap) => {
            return Err(RecoverError::NotMcap {
                path: path.display().to_string(),
            });
        }
        Err(CopyError::Read(e)) => return Err(io_err(path, e)),
        Err(CopyError::Write(e)) => return Err(io_err(tmp, e)),
    };
    let f = out.into_inner().map_err(|e| io_err(tmp, e.error()))?;
    f.sync_all().map_err(|e| io_err(tmp, e))?;
    let bytes_after = std::fs::metadata(tmp).map_err(|e| io_err(tmp, e))?.len();
    Ok(RecoveryReport {
        path: path.to_path_buf(),
        before,
        messages: copied.messages,
        channels: copied.channels,
        bytes_before: total_len,
        bytes_after,
        stopped_by: copied.stopped_by,
    })
}

/// What [`copy_recoverable`] copied.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Copied {
    pub messages: u64,
    pub channels: usize,
    /// Why reading stopped before a `DataEnd`/`Footer`, if it did.
    pub stopped_by: Option<String>,
}

#[derive(Debug, thiserror::Error)]
pub enum CopyError {
    #[error("not an MCAP file (no magic at the start)")]
    NotMcap,
    #[error("reading: {0}")]
    Read(std::io::Error),
    #[error("writing: {0}")]
    Write(String),
}

/// The core of recovery, on any byte source (also the fuzzing entry point): every complete
/// message of `input` up to the first torn or corrupt record, with its schema and channel, into
/// a finished MCAP on `out`. Never panics on any input.
pub fn copy_recoverable<R: Read, W: Write + Seek>(mut input: R, out: W) -> Result<(Copied, W), CopyError> {
    let mut magic = [0u8; 8];
    if input.read_exact(&mut magic).is_err() || magic != mcap::MAGIC {
        return Err(CopyError::NotMcap);
    }
    let opts = LinearReaderOptions::default()
        .with_skip_start_magic(true)
        .with_skip_end_magic(true)
        .with_prevalidate_chunk_crcs(true)
        .with_record_length_limit(RECORD_LENGTH_LIMIT);
    let mut reader = LinearReader::new_with_options(opts);
    let werr = |e: mcap::McapError| CopyError::Write(e.to_string());
    let mut out = Some(out);
    let mut writer: Option<mcap::Writer<W>> = None;
    let mut header: Option<mcap::records::Header> = None;
    let mut schemas = HashSet::new();
    let mut channels = HashSet::new();
    let mut messages = 0u64;
    let mut stopped_by = None;
    // The writer starts at the first schema/channel/message, with the original's header.
    macro_rules! writer {
        () => {{
            if writer.is_none() {
                let h = header.take().unwrap_or(mcap::records::Header {
                    profile: String::new(),
                    library: String::from("aircap-companion recover"),
                });
                let w = mcap::WriteOptions::new()
                    .compression(Some(mcap::Compression::Zstd))
                    .chunk_size(Some(4 << 20))
                    .profile(h.profile)
                    .library(h.library)
                    .create(out.take().expect("the output is used once"))
                    .map_err(werr)?;
                writer = Some(w);
            }
            writer.as_mut().expect("set above")
        }};
    }
    while let Some(event) = reader.next_event() {
        let event = match event {
            Ok(e) => e,
            Err(e) => {
                stopped_by = Some(e.to_string());
                break;
            }
        };
        match event {
            LinearReadEvent::ReadRequest(need) => {
                let n = input.read(reader.insert(need)).map_err(CopyError::Read)?;
                reader.notify_read(n);
                if n == 0 {
                    stopped_by = Some("end of file inside a record".into());
                    break;
                }
            }
            LinearReadEvent::Record { opcode, data } => {
                let record = match mcap::parse_record(opcode, data) {
                    Ok(r) => r,
                    Err(e) => {
                        stopped_by = Some(format!("unparsable record (opcode {opcode:#04x}): {e}"));
                        break;
                    }
                };
                match record {
                    Record::Header(h) => header = Some(h),
                    Record::DataEnd(_) | Record::Footer(_) => break,
                    Record::Schema { header: sh, data } if sh.id != 0 && !schemas.contains(&sh.id) => {
                        writer!()
                            .add_schema_with_id(sh.id, &sh.name, &sh.encoding, &data)
                            .map_err(werr)?;
                        schemas.insert(sh.id);
                    }
                    Record::Channel(c)
                        if (c.schema_id == 0 || schemas.contains(&c.schema_id)) && !channels.contains(&c.id) =>
                    {
                        writer!()
                            .add_channel_with_id(c.id, c.schema_id, &c.topic, &c.message_encoding, &c.metadata)
                            .map_err(werr)?;
                        channels.insert(c.id);
                    }
                    Record::Message { header: mh, data } if channels.contains(&mh.channel_id) => {
                        writer!().write_to_known_channel(&mh, &data).map_err(werr)?;
                        messages += 1;
                    }
                    // Indexes and statistics are rebuilt by the writer.
                    _ => {}
                }
            }
        }
    }
    let w = writer!();
    w.finish().map_err(werr)?;
    let out = writer.take().expect("set above").into_inner();
    Ok((
        Copied {
            messages,
            channels: channels.len(),
            stopped_by,
        },
        out,
    ))
}

/// The MAV number in a recorder's file name (`<session>_mav<N>.mcap` or
/// `<session>_mav<N>-<k>.mcap`, see `session_path`); `None` for any other file.
pub fn recording_mav(path: &Path) -> Option<u32> {
    let stem = path.file_name()?.to_str()?.strip_suffix(".mcap")?;
    let (_, tail) = stem.rsplit_once("_mav")?;
    let digits = match tail.split_once('-') {
        Some((n, k)) if !k.is_empty() && k.bytes().all(|b| b.is_ascii_digit()) => n,
        Some(_) => return None,
        None => tail,
    };
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    digits.parse().ok()
}

/// Recover every unfinished recording of the same MAV as `skip` (the file being started) in
/// `dir`, logging each result. Only this MAV's own files are touched: a shared folder also
/// holds other MAVs' recordings and other programs' MCAP files (the hil's truth recording,
/// still being written), which are never rewritten. Files still locked by a running recorder
/// are left alone.
pub fn recover_dir(dir: &Path, skip: Option<&Path>) -> Vec<Result<RecoveryReport, RecoverError>> {
    let Some(own_mav) = skip.and_then(recording_mav) else {
        return Vec::new();
    };
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| Some(p.as_path()) != skip && recording_mav(p) == Some(own_mav))
        .collect();
    files.sort();
    let mut out = Vec::new();
    for p in files {
        match recover_file(&p) {
            Ok(Some(r)) => {
                tracing::warn!(
                    path = %p.display(), before = ?r.before, messages = r.messages,
                    stopped_by = r.stopped_by.as_deref().unwrap_or("-"),
                    "recovered an unfinished recording"
                );
                out.push(Ok(r));
            }
            Ok(None) => {}
            Err(RecoverError::Locked { .. }) => {}
            Err(e) => {
                tracing::error!(%e, "recovering an unfinished recording failed");
                out.push(Err(e));
            }
        }
    }
    out
}

/// [`recover_dir`] on a background thread (never delays the recording that is starting).
pub fn spawn_recover_dir(dir: PathBuf, skip: PathBuf) {
    let _ = std::thread::Builder::new()
        .name("mcap-recover".into())
        .spawn(move || recover_dir(&dir, Some(&skip)));
}
