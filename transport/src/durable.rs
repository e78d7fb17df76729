//! Crash-safe small-file writes: write a temporary file beside the target, fsync it, rename it
//! over the target, fsync the directory. A crash at any point leaves either the old or the new
//! content, never a torn file (rename is atomic on POSIX file systems).

use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
#[error("writing {path}: {source}")]
pub struct DurableWriteError {
    pub path: PathBuf,
    #[source]
    pub source: std::io::Error,
}

/// Replace `path` with `bytes` atomically and durably; the file gets permission `mode`.
pub fn write_atomically(path: &Path, bytes: &[u8], mode: u32) -> Result<(), DurableWriteError> {
    let err = |source| DurableWriteError {
        path: path.to_path_buf(),
        source,
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    {
        use std::os::unix::fs::OpenOptionsExt;
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .mode(mode)
            .open(&tmp)
            .map_err(err)?;
        f.write_all(bytes).map_err(err)?;
        f.sync_all().map_err(err)?;
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        err(e)
    })?;
    std::fs::File::open(&dir).and_then(|d| d.sync_all()).map_err(err)
}

/// A persisted, strictly increasing u64 (a decimal number in a text file).
pub fn read_counter(path: &Path) -> Result<Option<u64>, String> {
    match std::fs::read_to_string(path) {
        Ok(s) => s
            .trim()
            .parse::<u64>()
            .map(Some)
            .map_err(|e| format!("{}: not a counter ({e}): {:?}", path.display(), s.trim())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(format!("{}: {e}", path.display())),
    }
}

pub fn write_counter(path: &Path, value: u64) -> Result<(), DurableWriteError> {
    write_atomically(path, format!("{value}\n").as_bytes(), 0o600)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counters_round_trip_and_garbage_is_named() {
        let dir = std::env::temp_dir().join(format!("aircap-durable-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("counter");
        assert_eq!(read_counter(&p).unwrap(), None);
        write_counter(&p, 41).unwrap();
        write_counter(&p, 42).unwrap();
        assert_eq!(read_counter(&p).unwrap(), Some(42));
        std::fs::write(&p, "x").unwrap();
        assert!(read_counter(&p).unwrap_err().contains("counter"));
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1, "no temporary file left");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
