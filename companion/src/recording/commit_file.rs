//! The recording's file sink: a complete, readable MCAP on disk after every commit.
//!
//! The `mcap` writer streams a chunk to its sink with a length placeholder and seeks back to
//! patch it when the chunk closes, so a process killed mid-chunk leaves a file ending in a
//! record of length `u64::MAX`, and ordinary readers (Python `mcap`'s `make_reader`,
//! `NonSeekingReader`) give up on the whole file. This sink keeps everything after the last
//! commit in memory (the writer's seeks land there) and commits with one positioned write:
//! the new chunks and their message indexes, followed by a provisional trailer (`DataEnd`, a
//! `Footer` without a summary, the closing magic). The next commit overwrites that trailer.
//! Between commits the file on disk is always a whole MCAP file that every reader reads
//! linearly; only a kill inside the one `pwrite` itself can tear it, and
//! [`super::recover`] repairs that on the next start.
//!
//! The file is locked (`flock`, exclusive) while it is written, so recovery never touches a
//! file another recorder still owns.

use std::fs::File;
use std::io::{self, Seek, SeekFrom, Write};
use std::os::unix::fs::FileExt;

/// `DataEnd` (no CRC) + `Footer` (no summary) + magic: what ends the file between commits.
pub fn provisional_trailer() -> [u8; TRAILER_LEN] {
    let mut t = [0u8; TRAILER_LEN];
    t[0] = mcap::records::op::DATA_END;
    t[1..9].copy_from_slice(&4u64.to_le_bytes());
    // data_section_crc = 0: "not computed".
    t[13] = mcap::records::op::FOOTER;
    t[14..22].copy_from_slice(&20u64.to_le_bytes());
    // summary_start = 0, summary_offset_start = 0, summary_crc = 0: no summary section.
    t[42..50].copy_from_slice(mcap::MAGIC);
    t
}

/// Bytes of [`provisional_trailer`]: 9 + 4 (`DataEnd`), 9 + 20 (`Footer`), 8 (magic).
pub const TRAILER_LEN: usize = 50;

pub struct CommitFile {
    file: File,
    /// Bytes of the data section on disk (the provisional trailer follows them).
    committed: u64,
    /// Everything the writer wrote at or after `committed`.
    pending: Vec<u8>,
    /// The writer's position (absolute).
    pos: u64,
    /// Set by [`Self::commit_final`]: the writer has written its own summary and footer.
    closed: bool,
}

impl CommitFile {
    /// Create (truncate) `file`'s contents and lock it for this writer.
    pub fn new(file: File) -> io::Result<Self> {
        file.try_lock().map_err(|e| match e {
            std::fs::TryLockError::WouldBlock => {
                io::Error::new(io::ErrorKind::WouldBlock, "the file is locked by another recorder")
            }
            std::fs::TryLockError::Error(e) => e,
        })?;
        if file.metadata()?.is_file() {
            file.set_len(0)?;
        }
        Ok(CommitFile {
            file,
            committed: 0,
            pending: Vec::with_capacity(1 << 20),
            pos: 0,
            closed: false,
        })
    }

    /// Write the pending bytes and a provisional trailer in one positioned write.
    fn commit(&mut self) -> io::Result<()> {
        if self.closed || self.pending.is_empty() {
            return Ok(());
        }
        self.pending.extend_from_slice(&provisional_trailer());
        let result = self.file.write_all_at(&self.pending, self.committed);
        self.pending.truncate(self.pending.len() - TRAILER_LEN);
        result?;
        self.committed += self.pending.len() as u64;
        self.pending.clear();
        Ok(())
    }

    /// After `mcap::Writer::finish`: write the real end (data end, summary, footer), trim
    /// nothing (the real end is longer than the provisional trailer it overwrites) and sync.
    pub fn commit_final(&mut self) -> io::Result<()> {
        if !self.closed {
            self.file.write_all_at(&self.pending, self.committed)?;
            self.committed += self.pending.len() as u64;
            self.pending.clear();
            self.closed = true;
            // A summary shorter than the trailer would leave stale bytes: cut at the real end.
            if self.file.metadata()?.is_file() {
                self.file.set_len(self.committed)?;
            }
        }
        self.file.sync_all()
    }
}

impl Write for CommitFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        if self.closed {
            return Err(io::Error::other("the recording file is closed"));
        }
        let Some(at) = self.pos.checked_sub(self.committed) else {
            return Err(io::Error::other("write before the committed end of the recording"));
        };
        let at = at as usize;
        let end = at + buf.len();
        if end > self.pending.len() {
            self.pending.resize(end, 0);
        }
        self.pending[at..end].copy_from_slice(buf);
        self.pos += buf.len() as u64;
        Ok(buf.len())
    }

    /// `mcap::Writer::flush` calls this after closing the chunk: the commit point.
    fn flush(&mut self) -> io::Result<()> {
        self.commit()
    }
}

impl Seek for CommitFile {
    fn seek(&mut self, to: SeekFrom) -> io::Result<u64> {
        let end = self.committed + self.pending.len() as u64;
        let target = match to {
            SeekFrom::Start(p) => Some(p),
            SeekFrom::End(d) => end.checked_add_signed(d),
            SeekFrom::Current(d) => self.pos.checked_add_signed(d),
        };
        match target {
            // The writer only seeks inside the chunk it is closing, which is never committed.
            Some(p) if p >= self.committed && p <= end => {
                self.pos = p;
                Ok(p)
            }
            _ => Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!(
                    "seek to {to:?} outside the uncommitted part {}..={end} of the recording",
                    self.committed
                ),
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_trailer_parses_as_data_end_and_an_empty_footer() {
        let t = provisional_trailer();
        assert_eq!(t[0], 0x0f);
        match mcap::parse_record(t[13], &t[22..42]).unwrap() {
            mcap::records::Record::Footer(f) => {
                assert_eq!((f.summary_start, f.summary_offset_start, f.summary_crc), (0, 0, 0))
            }
            r => panic!("{r:?}"),
        }
        assert_eq!(&t[42..], mcap::MAGIC);
    }
}
