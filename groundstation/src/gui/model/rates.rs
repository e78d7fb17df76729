//! Message rates over a sliding window (detections per second, estimates per second).

use std::collections::VecDeque;

use aircap_protocol::Timestamp;

/// Counts events in the last `window_s` seconds of the times passed in.
#[derive(Debug, Clone)]
pub struct RateMeter {
    window_s: f64,
    events: VecDeque<Timestamp>,
}

impl RateMeter {
    pub fn new(window_s: f64) -> Self {
        RateMeter {
            window_s: window_s.max(1e-3),
            events: VecDeque::new(),
        }
    }

    pub fn record(&mut self, at: Timestamp) {
        self.events.push_back(at);
        self.trim(at);
    }

    fn trim(&mut self, now: Timestamp) {
        while self
            .events
            .front()
            .is_some_and(|t| now.seconds_since(*t) > self.window_s)
        {
            self.events.pop_front();
        }
    }

    /// Events per second over the window ending at `now`.
    pub fn rate_hz(&self, now: Timestamp) -> f64 {
        let n = self
            .events
            .iter()
            .filter(|t| now.seconds_since(**t) <= self.window_s)
            .count();
        n as f64 / self.window_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_counts_the_window_only() {
        let mut r = RateMeter::new(2.0);
        for i in 0..20 {
            r.record(Timestamp::from_secs_f64(i as f64 * 0.1));
        }
        // 20 events in [0, 1.9] s → 10 Hz over a 2 s window.
        assert!((r.rate_hz(Timestamp::from_secs_f64(1.9)) - 10.0).abs() < 1e-9);
        // 3 s later nothing remains in the window.
        assert_eq!(r.rate_hz(Timestamp::from_secs_f64(5.0)), 0.0);
    }
}
