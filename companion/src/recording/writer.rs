//! The writer thread: owns the MCAP file, closes chunks by size or time and commits them
//! (with a provisional trailer, see [`super::commit_file`]) at every flush.

use std::collections::HashMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

use super::commit_file::CommitFile;
use super::{RecordMessage, RecorderOptions, RecorderStats};

pub enum WriterMsg {
    Message(RecordMessage),
    Image(RecordMessage),
    Finish,
}

pub type McapWriter = mcap::Writer<CommitFile>;

pub fn open(path: &Path, opts: &RecorderOptions) -> Result<(McapWriter, Option<mcap::McapError>), String> {
    if let Some(dir) = path.parent()
        && !dir.as_os_str().is_empty()
    {
        std::fs::create_dir_all(dir).map_err(|e| e.to_string())?;
    }
    // Not `File::create`: truncating before the lock could cut a file another recorder owns.
    let file = File::options()
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map_err(|e| e.to_string())?;
    let sink = CommitFile::new(file).map_err(|e| e.to_string())?;
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(opts.chunk_size_bytes))
        .profile("aircap")
        .library(concat!("aircap-companion ", env!("CARGO_PKG_VERSION")))
        .create(sink)
        .map_err(|e| e.to_string())?;
    // Commit the header at once: from here on the file on disk is always a readable MCAP. A
    // failure here (disk already full) is the writer thread's first failure, like any other.
    let first_error = w.flush().err();
    Ok((w, first_error))
}

/// Write the summary and footer and sync the file.
fn finish(mut w: McapWriter) -> Result<(), mcap::McapError> {
    w.finish()?;
    w.into_inner().commit_final()?;
    Ok(())
}

pub fn spawn(
    (w, first_error): (McapWriter, Option<mcap::McapError>),
    rx: Receiver<WriterMsg>,
    stats: Arc<RecorderStats>,
    flush_interval_s: f64,
    path: PathBuf,
) -> std::thread::JoinHandle<()> {
    std::thread::Builder::new()
        .name("mcap-writer".into())
        .spawn(move || {
            if let Some(e) = &first_error {
                fail(&stats, &path, e);
            }
            run(w, rx, &stats, flush_interval_s, &path, first_error.is_none())
        })
        .expect("spawning a thread only fails when the OS is out of resources")
}

fn fail(stats: &RecorderStats, path: &Path, e: &(dyn std::error::Error + 'static)) {
    // The whole source chain: the OS error (e.g. "No space left on device") is at its end.
    let mut text = format!("{}: {e}", path.display());
    let mut src = e.source();
    while let Some(s) = src {
        text += &format!(": {s}");
        src = s.source();
    }
    tracing::error!(%text, "recording stopped by a write error");
    if let Ok(mut g) = stats.failure.lock() {
        g.get_or_insert(text);
    }
    stats.failed.store(true, Ordering::Relaxed);
}

fn run(
    mut w: McapWriter,
    rx: Receiver<WriterMsg>,
    stats: &RecorderStats,
    flush_interval_s: f64,
    path: &Path,
    mut ok: bool,
) {
    let mut channels: HashMap<(String, String), u16> = HashMap::new();
    let mut schemas: HashMap<String, u16> = HashMap::new();
    let mut seq: u32 = 0;
    let interval = Duration::from_secs_f64(flush_interval_s);
    let mut last_flush = Instant::now();
    let mut dirty = false;
    loop {
        let msg = match rx.recv_timeout(interval) {
            Ok(m) => Some(m),
            Err(RecvTimeoutError::Timeout) => None,
            Err(RecvTimeoutError::Disconnected) => Some(WriterMsg::Finish),
        };
        match msg {
            Some(WriterMsg::Finish) => {
                if ok && let Err(e) = finish(w) {
                    fail(stats, path, &e);
                }
                return;
            }
            Some(WriterMsg::Message(m)) | Some(WriterMsg::Image(m)) if ok => {
                let is_image = m.topic == super::topics::IMAGE;
                match write_one(&mut w, &mut channels, &mut schemas, &mut seq, &m) {
                    Ok(()) => {
                        dirty = true;
                        stats.messages_written.fetch_add(1, Ordering::Relaxed);
                        if is_image {
                            stats.images_written.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                    Err(e) => {
                        fail(stats, path, &e);
                        ok = false;
                    }
                }
            }
            _ => {}
        }
        if ok && dirty && last_flush.elapsed() >= interval {
            match w.flush() {
                Ok(()) => {
                    stats.chunks_flushed.fetch_add(1, Ordering::Relaxed);
                    dirty = false;
                }
                Err(e) => {
                    fail(stats, path, &e);
                    ok = false;
                }
            }
            last_flush = Instant::now();
        }
    }
}

fn write_one(
    w: &mut McapWriter,
    channels: &mut HashMap<(String, String), u16>,
    schemas: &mut HashMap<String, u16>,
    seq: &mut u32,
    m: &RecordMessage,
) -> Result<(), mcap::McapError> {
    let key = (m.topic.clone(), m.schema.name.to_string());
    let channel_id = match channels.get(&key) {
        Some(&c) => c,
        None => {
            let schema_id = match schemas.get(m.schema.name.as_ref()) {
                Some(&s) => s,
                None => {
                    let s = w.add_schema(&m.schema.name, m.schema.encoding, m.schema.data.as_bytes())?;
                    schemas.insert(m.schema.name.to_string(), s);
                    s
                }
            };
            let c = w.add_channel(schema_id, &m.topic, "json", &Default::default())?;
            channels.insert(key, c);
            c
        }
    };
    *seq = seq.wrapping_add(1);
    let t = m.stamp.as_nanos().max(0) as u64;
    w.write_to_known_channel(
        &mcap::records::MessageHeader {
            channel_id,
            sequence: *seq,
            log_time: t,
            publish_time: t,
        },
        &m.data,
    )
}
