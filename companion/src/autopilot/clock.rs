//! Autopilot time → our wall clock (pure): stamps states with when the autopilot measured
//! them, not when we happened to read them.
//!
//! Two kinds of samples feed one offset estimate (`local − remote`):
//! - TIMESYNC round trips (MAVLink 111): remote time at the midpoint of a round trip, with
//!   ± rtt/2 of uncertainty; used when the autopilot answers and the round trip is short;
//! - passive samples from every timestamped message (`time_boot_ms` vs our receipt time):
//!   `receipt − remote = offset + delay`, delay ≥ 0, so the minimum over a window is the
//!   best bound (the least-delayed message). Works with any autopilot.
//!
//! A remote clock that jumps back (reboot) or a sample far below the estimate (the autopilot
//! restarted, or our clock stepped) resets the estimate.

use std::collections::VecDeque;

use aircap_protocol::Timestamp;

/// Passive samples kept (≈ 1 s at 100 Hz): long enough to contain a least-delayed message,
/// short enough to follow a remote clock that runs at another rate (a simulator under load).
const WINDOW: usize = 100;
/// A stamp is never put further back than this before its receipt (a bad estimate cannot
/// age states by more).
pub const MAX_LATENCY_NS: i64 = 250_000_000;
/// TIMESYNC round trips longer than this are not used (a loaded link says little).
const MAX_RTT_NS: i64 = 50_000_000;
/// A jump larger than this (either way) starts the estimate over.
const RESET_JUMP_NS: i64 = 2_000_000_000;

#[derive(Debug, Clone, Default)]
pub struct ClockSync {
    passive: VecDeque<i64>,
    /// Offset from the latest good TIMESYNC round trip and its half round trip.
    timesync: Option<(i64, i64)>,
    last_remote_ns: Option<i64>,
}

impl ClockSync {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn clear(&mut self) {
        *self = Self::default();
    }

    /// A message stamped `remote_ns` (autopilot clock) arrived at `local` (ours).
    pub fn on_passive(&mut self, remote_ns: i64, local: Timestamp) {
        if self.last_remote_ns.is_some_and(|l| remote_ns + RESET_JUMP_NS < l) {
            self.clear();
        }
        self.last_remote_ns = Some(remote_ns);
        let sample = local.0 - remote_ns;
        if let Some(best) = self.passive.iter().min()
            && (sample - best).abs() > RESET_JUMP_NS
        {
            self.passive.clear();
            self.timesync = None;
        }
        self.passive.push_back(sample);
        while self.passive.len() > WINDOW {
            self.passive.pop_front();
        }
    }

    /// A TIMESYNC answer: we sent at `sent` (our clock), the autopilot stamped `remote_ns`,
    /// it came back at `received`.
    pub fn on_timesync(&mut self, sent: Timestamp, remote_ns: i64, received: Timestamp) {
        let rtt = received.0 - sent.0;
        if !(0..=MAX_RTT_NS).contains(&rtt) {
            return;
        }
        let mid = sent.0 + rtt / 2;
        let offset = mid - remote_ns;
        // A newer round trip replaces an older one of similar quality (so drift is
        // followed); a much worse one does not.
        if self
            .timesync
            .is_none_or(|(_, half)| rtt / 2 <= half.saturating_mul(2).max(1_000_000))
        {
            self.timesync = Some((offset, rtt / 2));
        }
    }

    /// `local − remote`, ns; `None` before any sample.
    pub fn offset_ns(&self) -> Option<i64> {
        let passive = self.passive.iter().min().copied();
        match (self.timesync, passive) {
            // The passive bound can never be beaten by a true offset: clamp TIMESYNC to it.
            (Some((ts, _)), Some(p)) => Some(ts.min(p)),
            (Some((ts, _)), None) => Some(ts),
            (None, p) => p,
        }
    }

    /// Our wall time of an autopilot time; `receipt` until synced, never later than the
    /// receipt and never more than [`MAX_LATENCY_NS`] before it.
    pub fn stamp(&self, remote_ns: i64, receipt: Timestamp) -> Timestamp {
        match self.offset_ns() {
            Some(o) => Timestamp::from_nanos((remote_ns + o).clamp(receipt.0 - MAX_LATENCY_NS, receipt.0)),
            None => receipt,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(ns: i64) -> Timestamp {
        Timestamp::from_nanos(ns)
    }

    #[test]
    fn passive_minimum_finds_the_least_delayed_message() {
        let mut c = ClockSync::new();
        let offset = 1_000_000_000_000i64;
        // Delays 40, 5, 25 ms: the 5 ms one bounds the offset best.
        for (remote_ms, delay_ms) in [(100, 40), (120, 5), (140, 25)] {
            c.on_passive(remote_ms * 1_000_000, t(offset + (remote_ms + delay_ms) * 1_000_000));
        }
        assert_eq!(c.offset_ns(), Some(offset + 5_000_000));
        // A state measured at remote 140 ms is stamped at offset + 145 ms, not its receipt.
        let s = c.stamp(140_000_000, t(offset + 165_000_000));
        assert_eq!(s.0, offset + 145_000_000);
    }

    #[test]
    fn timesync_gives_the_offset_and_a_reboot_resets() {
        let mut c = ClockSync::new();
        let offset = 5_000_000_000i64;
        c.on_timesync(t(offset + 10_000_000), 14_000_000, t(offset + 18_000_000));
        assert_eq!(c.offset_ns(), Some(offset));
        c.on_passive(60_000_000_000, t(offset + 60_000_000_000 + 3_000_000));
        assert_eq!(c.offset_ns(), Some(offset));
        // Remote clock back to 1 s: rebooted.
        c.on_passive(1_000_000_000, t(offset + 70_000_000_000));
        assert_eq!(c.offset_ns(), Some(offset + 69_000_000_000));
    }
}
