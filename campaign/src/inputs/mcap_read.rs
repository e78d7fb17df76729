//! MCAP files: the `mcap` crate's readers (the paths the offline job and the tests use) and
//! the companion's recovery copy (`recording::recover::copy_recoverable`).

use std::io::Cursor;

use aircap_companion::recording::recover::copy_recoverable;

/// Records longer than this are refused by our readers (chunks are 4 MiB).
pub const RECORD_LENGTH_LIMIT: usize = 256 << 20;

/// Every record of `data` through the crate's linear reader with a record length limit, the
/// way our readers must read a file (see the known defect below), decompressing chunks.
pub fn read_all_records(data: &[u8]) -> Result<u64, mcap::McapError> {
    let mut records = 0;
    for_each_record(data, |_| records += 1)?;
    Ok(records)
}

/// The linear read behind [`read_all_records`]: every parsed record of `data` to `f`, in file
/// order (record length limit, chunk CRCs checked).
pub fn for_each_record(data: &[u8], mut f: impl FnMut(mcap::records::Record<'_>)) -> Result<(), mcap::McapError> {
    use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_record_length_limit(RECORD_LENGTH_LIMIT)
            .with_prevalidate_chunk_crcs(true),
    );
    let mut rest = data;
    while let Some(event) = reader.next_event() {
        match event? {
            LinearReadEvent::ReadRequest(need) => {
                let n = need.min(rest.len());
                reader.insert(n).copy_from_slice(&rest[..n]);
                reader.notify_read(n);
                rest = &rest[n..];
                if n == 0 {
                    break;
                }
            }
            LinearReadEvent::Record { opcode, data } => f(mcap::parse_record(opcode, data)?),
        }
    }
    Ok(())
}

/// Known defect (upstream, mcap 0.26.0): `mcap::MessageStream` reads without a record length
/// limit, and `sans_io/linear_reader.rs:543` computes `9 + len` for a record of length near
/// `u64::MAX` (a corrupt or torn file): "attempt to add with overflow" with overflow checks
/// (our dev/test profile), a wrong slice without. `fuzz/known-defects/mcap_read/` holds the
/// input. Our readers use [`read_all_records`] (a limit) instead; so does this target.
pub fn mcap_read(data: &[u8]) {
    let _ = read_all_records(data);
    let _ = mcap::Summary::read(data);
    // Recovery: whatever it reports copied is what a reader then finds in its output.
    if let Ok((copied, out)) = copy_recoverable(Cursor::new(data), Cursor::new(Vec::new())) {
        let bytes = out.into_inner();
        let n = mcap::MessageStream::new(&bytes)
            .expect("the recovered file has the magic")
            .inspect(|m| assert!(m.is_ok(), "the recovered file reads without error: {m:?}"))
            .count() as u64;
        assert_eq!(
            n, copied.messages,
            "recovery reported {} messages, wrote {n}",
            copied.messages
        );
        let summary = mcap::Summary::read(&bytes)
            .expect("the recovered file's summary reads")
            .expect("the recovered file has a summary");
        let stats = summary.stats.expect("with statistics");
        assert_eq!(stats.message_count, copied.messages);
    }
}
