//! Time stamps. The protocol never reads a clock: callers pass time in.

use serde::{Deserialize, Serialize};

/// UNIX time in nanoseconds (i64 spans ±292 years around 1970).
///
/// Every message carries the time at which its content was true (capture time for an image,
/// measurement time for a state), not the time it was sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize)]
pub struct Timestamp(pub i64);

impl Timestamp {
    pub const ZERO: Timestamp = Timestamp(0);

    pub const fn from_nanos(ns: i64) -> Self {
        Timestamp(ns)
    }

    pub const fn as_nanos(self) -> i64 {
        self.0
    }

    pub const fn from_micros(us: i64) -> Self {
        Timestamp(us.saturating_mul(1_000))
    }

    pub const fn as_micros(self) -> i64 {
        self.0 / 1_000
    }

    pub const fn from_millis(ms: i64) -> Self {
        Timestamp(ms.saturating_mul(1_000_000))
    }

    /// Seconds (may be fractional); rounded to the nearest nanosecond, saturating.
    pub fn from_secs_f64(s: f64) -> Self {
        Timestamp((s * 1e9).round() as i64)
    }

    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 * 1e-9
    }

    /// `self − earlier` in seconds (negative when `earlier` is later).
    pub fn seconds_since(self, earlier: Timestamp) -> f64 {
        (self.0 - earlier.0) as f64 * 1e-9
    }

    /// This stamp shifted by `dt_s` seconds (negative shifts back).
    pub fn plus_secs(self, dt_s: f64) -> Self {
        Timestamp(self.0.saturating_add((dt_s * 1e9).round() as i64))
    }

    pub const fn plus_nanos(self, dt_ns: i64) -> Self {
        Timestamp(self.0.saturating_add(dt_ns))
    }
}

impl std::fmt::Display for Timestamp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}.{:09}",
            self.0.div_euclid(1_000_000_000),
            self.0.rem_euclid(1_000_000_000)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversions_round_trip() {
        // f64 seconds near 2026 resolve only ~0.2 µs (hence i64 nanoseconds on the wire).
        let t = Timestamp::from_secs_f64(1_765_000_000.125);
        assert!((t.as_nanos() - 1_765_000_000_125_000_000).abs() < 1_000, "{t}");
        assert_eq!(Timestamp::from_millis(1500).as_nanos(), 1_500_000_000);
        assert_eq!(Timestamp::from_micros(7).as_nanos(), 7_000);
        assert_eq!(Timestamp::from_nanos(2_500_000_000).as_micros(), 2_500_000);
        assert!((Timestamp::from_millis(2500).seconds_since(Timestamp::from_millis(1000)) - 1.5).abs() < 1e-12);
        assert_eq!(
            Timestamp::from_millis(1000).plus_secs(0.25),
            Timestamp::from_millis(1250)
        );
        assert_eq!(Timestamp::from_millis(-1500).to_string(), "-2.500000000");
        assert_eq!(Timestamp::from_millis(1500).to_string(), "1.500000000");
    }
}
