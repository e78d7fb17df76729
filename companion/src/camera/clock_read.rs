//! Reading the clocks for `clock::ClockOffset` (the shell half of the mapping).

use super::clock::{ClockError, ClockOffset};
use crate::autopilot::link::wall_now;

/// A reading window this short (10 µs) is good enough; a longer one means we were
/// preempted between the reads, so read again (up to 4 times) and keep the tightest.
const GOOD_HALF_WINDOW_NS: u64 = 10_000;
const MAX_READINGS: usize = 4;

/// The offset from `read_source_ns`'s clock to UNIX time, now.
pub(crate) fn measure_offset(read_source_ns: impl Fn() -> u64) -> Result<ClockOffset, ClockError> {
    let read = || {
        let before = read_source_ns();
        let unix = wall_now();
        let after = read_source_ns();
        ClockOffset::from_readings(before, unix.as_nanos(), after)
    };
    let mut best = read()?;
    for _ in 1..MAX_READINGS {
        if best.half_window_ns <= GOOD_HALF_WINDOW_NS {
            break;
        }
        let o = read()?;
        if o.half_window_ns < best.half_window_ns {
            best = o;
        }
    }
    Ok(best)
}
