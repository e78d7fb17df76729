//! Per-MAV camera triggering: a nominal rate with a random phase per camera and jittered
//! capture times, so cameras are not synchronised (like the paper's rig).

use super::rng::{StreamRng, normal, uniform};

#[derive(Debug, Clone)]
pub struct CameraClock {
    period_ns: i64,
    jitter_ns: f64,
    /// Nominal time of the next frame (without jitter).
    nominal_ns: i64,
    /// Actual time of the next capture.
    next_ns: i64,
    seq: u64,
    rng: StreamRng,
}

impl CameraClock {
    pub fn new(rate_hz: f64, jitter_ms: f64, start_ns: i64, mut rng: StreamRng) -> Self {
        let period_ns = (1e9 / rate_hz).round() as i64;
        let phase = (uniform(&mut rng) * period_ns as f64) as i64;
        let nominal_ns = start_ns + phase;
        let jitter_ns = jitter_ms * 1e6;
        let mut c = CameraClock {
            period_ns,
            jitter_ns,
            nominal_ns,
            next_ns: nominal_ns,
            seq: 0,
            rng,
        };
        c.next_ns = c.jittered(nominal_ns);
        c
    }

    fn jittered(&mut self, nominal: i64) -> i64 {
        // Clamp the jitter to a third of the period so frames never reorder.
        let j =
            (self.jitter_ns * normal(&mut self.rng)).clamp(-(self.period_ns as f64) / 3.0, self.period_ns as f64 / 3.0);
        nominal + j as i64
    }

    /// A capture is due in the step ending at `now_ns`: returns its sequence number.
    pub fn poll(&mut self, now_ns: i64) -> Option<u64> {
        if now_ns < self.next_ns {
            return None;
        }
        let seq = self.seq;
        self.seq += 1;
        self.nominal_ns += self.period_ns;
        self.next_ns = self.jittered(self.nominal_ns);
        Some(seq)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::rng::stream_rng;

    #[test]
    fn rate_and_phase() {
        let mut a = CameraClock::new(35.0, 2.0, 0, stream_rng(1, "camera", 0));
        let mut b = CameraClock::new(35.0, 2.0, 0, stream_rng(1, "camera", 1));
        let (mut ta, mut tb) = (vec![], vec![]);
        for i in 0..4000 {
            let t = i * 2_500_000;
            if a.poll(t).is_some() {
                ta.push(t);
            }
            if b.poll(t).is_some() {
                tb.push(t);
            }
        }
        // 10 s at 35 Hz.
        assert!((349..=351).contains(&ta.len()), "{}", ta.len());
        assert_ne!(ta[..10], tb[..10]);
        let gaps: Vec<i64> = ta.windows(2).map(|w| w[1] - w[0]).collect();
        assert!(gaps.iter().any(|g| *g != gaps[0]), "jitter makes the gaps irregular");
    }
}
