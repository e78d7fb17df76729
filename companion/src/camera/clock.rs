//! Capture clocks → UNIX time. Pure: the shells read the clocks and pass the readings in.
//!
//! Drivers stamp frames on a monotonic clock (V4L2: `CLOCK_MONOTONIC`; GStreamer: the
//! pipeline clock, by default also monotonic). Everything downstream (pose history,
//! recording, teammates) uses UNIX time, so each stamp is shifted by the offset between
//! the two clocks, measured by reading the source clock just before and just after the
//! UNIX clock. The shells re-measure it for every frame, so an NTP step or slew of the
//! system clock shows up in the stamps as it does in the autopilot's.

use aircap_protocol::Timestamp;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ClockError {
    #[error("source clock went backwards while reading the clocks ({before_ns} ns, then {after_ns} ns)")]
    NonMonotonicReading { before_ns: u64, after_ns: u64 },
    #[error("clock value {what} out of range: {value}")]
    OutOfRange { what: &'static str, value: i128 },
}

/// `unix = source + unix_minus_source_ns`, valid to within `half_window_ns`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClockOffset {
    pub unix_minus_source_ns: i64,
    /// Half the time the back-to-back reading took: the offset's uncertainty.
    pub half_window_ns: u64,
}

impl ClockOffset {
    /// From a source-clock reading, a UNIX reading, and a second source-clock reading; the
    /// UNIX reading is taken to lie at the midpoint of the two source readings.
    pub fn from_readings(source_before_ns: u64, unix_ns: i64, source_after_ns: u64) -> Result<Self, ClockError> {
        if source_after_ns < source_before_ns {
            return Err(ClockError::NonMonotonicReading {
                before_ns: source_before_ns,
                after_ns: source_after_ns,
            });
        }
        let window = source_after_ns - source_before_ns;
        let mid = source_before_ns as i128 + (window / 2) as i128;
        let offset = unix_ns as i128 - mid;
        Ok(ClockOffset {
            unix_minus_source_ns: fit_i64("clock offset", offset)?,
            half_window_ns: window / 2,
        })
    }

    /// A source-clock time in UNIX time.
    pub fn to_unix(&self, source_ns: u64) -> Result<Timestamp, ClockError> {
        let unix = source_ns as i128 + self.unix_minus_source_ns as i128;
        if unix < 0 {
            return Err(ClockError::OutOfRange {
                what: "capture time before 1970",
                value: unix,
            });
        }
        Ok(Timestamp::from_nanos(fit_i64("capture time", unix)?))
    }
}

/// A `struct timeval` (as V4L2 buffers carry it) in nanoseconds.
pub fn timeval_to_ns(sec: i64, usec: i64) -> Result<u64, ClockError> {
    if sec < 0 {
        return Err(ClockError::OutOfRange {
            what: "timeval seconds",
            value: sec as i128,
        });
    }
    if !(0..1_000_000).contains(&usec) {
        return Err(ClockError::OutOfRange {
            what: "timeval microseconds",
            value: usec as i128,
        });
    }
    let ns = sec as i128 * 1_000_000_000 + usec as i128 * 1_000;
    u64::try_from(ns).map_err(|_| ClockError::OutOfRange {
        what: "timeval",
        value: ns,
    })
}

/// A GStreamer buffer's time on the pipeline clock: the element's base time plus the
/// buffer's running time (its PTS mapped through the segment).
pub fn pipeline_clock_ns(base_time_ns: u64, running_time_ns: u64) -> Result<u64, ClockError> {
    base_time_ns.checked_add(running_time_ns).ok_or(ClockError::OutOfRange {
        what: "base time + running time",
        value: base_time_ns as i128 + running_time_ns as i128,
    })
}

fn fit_i64(what: &'static str, v: i128) -> Result<i64, ClockError> {
    i64::try_from(v).map_err(|_| ClockError::OutOfRange { what, value: v })
}
