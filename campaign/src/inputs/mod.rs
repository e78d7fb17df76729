//! Fuzzing entry points. Each takes arbitrary bytes, must never panic, and checks what must
//! hold for whatever the parser accepts (a decoded message re-encodes to itself, a recovered
//! MCAP reads back with the count it reported, a state from any MAVLink input is valid).
//! A violated property panics with a message naming it, which the fuzzer reports as a crash.

mod config;
mod mavlink_state;
mod mcap_read;
mod model_description;
mod protocol_codec;

pub use config::companion_config;
pub use mavlink_state::{mavlink_frames, mavlink_messages};
pub use mcap_read::{RECORD_LENGTH_LIMIT, for_each_record, mcap_read, read_all_records};
pub use model_description::model_description;
pub use protocol_codec::protocol_codec;

/// One fuzz entry point: it panics on a defect.
pub type EntryPoint = fn(&[u8]);

/// Every target by name (the fuzz target, corpus and regression folder names).
pub const TARGETS: [(&str, EntryPoint); 6] = [
    ("protocol_codec", protocol_codec),
    ("mavlink_frames", mavlink_frames),
    ("mavlink_messages", mavlink_messages),
    ("mcap_read", mcap_read),
    ("companion_config", companion_config),
    ("model_description", model_description),
];

/// Inputs that expose a defect not fixed yet (`fuzz/known-defects/<name>/`), with the entry
/// point that still fails on them (unfiltered) and where the fix belongs.
/// (The NaN ATTITUDE and battery > 100 % inputs of `mavlink_messages` were fixed in
/// companion/src/autopilot/state.rs; they replay from fuzz/regressions/mavlink_messages/.)
pub const KNOWN_DEFECTS: [(&str, EntryPoint, &str); 1] = [(
    "mcap_read",
    mcap_message_stream,
    "upstream mcap 0.26.0 sans_io/linear_reader.rs:543: MessageStream overflows on a record length near u64::MAX",
)];

/// `mcap::MessageStream` over the bytes, as the crate offers it (no record length limit).
pub fn mcap_message_stream(data: &[u8]) {
    if let Ok(stream) = mcap::MessageStream::new(data) {
        for m in stream {
            if m.is_err() {
                break;
            }
        }
    }
}
