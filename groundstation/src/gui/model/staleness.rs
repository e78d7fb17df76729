//! How old a piece of data is, and whether it is still to be trusted on screen.

use aircap_protocol::Timestamp;

/// Ages beyond which data counts as stale (greyed, age shown) and the link as lost (alert).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StaleLimits {
    /// Vehicle state arrives at ≈ 10 Hz: a second of silence is visible.
    pub state_stale_s: f64,
    /// Heartbeats arrive at ≈ 1–2 Hz.
    pub heartbeat_stale_s: f64,
    /// No state and no heartbeat for this long: the MAV's link is lost.
    pub link_lost_s: f64,
    /// Person estimates and detections (camera rate when tracking).
    pub perception_stale_s: f64,
}

impl Default for StaleLimits {
    fn default() -> Self {
        StaleLimits {
            state_stale_s: 1.0,
            heartbeat_stale_s: 3.0,
            link_lost_s: 5.0,
            perception_stale_s: 2.0,
        }
    }
}

/// Freshness of one datum at a given time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Freshness {
    /// Never received.
    Missing,
    Fresh {
        age_s: f64,
    },
    Stale {
        age_s: f64,
    },
}

impl Freshness {
    pub fn of(received: Option<Timestamp>, now: Timestamp, stale_after_s: f64) -> Self {
        match received {
            None => Freshness::Missing,
            Some(t) => {
                // A clock step backwards must not make data look younger than zero.
                let age_s = now.seconds_since(t).max(0.0);
                if age_s > stale_after_s {
                    Freshness::Stale { age_s }
                } else {
                    Freshness::Fresh { age_s }
                }
            }
        }
    }

    pub fn is_fresh(self) -> bool {
        matches!(self, Freshness::Fresh { .. })
    }

    pub fn age_s(self) -> Option<f64> {
        match self {
            Freshness::Missing => None,
            Freshness::Fresh { age_s } | Freshness::Stale { age_s } => Some(age_s),
        }
    }

    /// "0.2 s", "stale 12.0 s", "never".
    pub fn label(self) -> String {
        match self {
            Freshness::Missing => "never".into(),
            Freshness::Fresh { age_s } => format!("{age_s:.1} s"),
            Freshness::Stale { age_s } => format!("stale {age_s:.1} s"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ages_classify_by_limit_and_clamp_clock_steps() {
        let t = |s: f64| Timestamp::from_secs_f64(s);
        assert_eq!(Freshness::of(None, t(5.0), 1.0), Freshness::Missing);
        assert!(Freshness::of(Some(t(4.5)), t(5.0), 1.0).is_fresh());
        let s = Freshness::of(Some(t(2.0)), t(5.0), 1.0);
        assert_eq!(s, Freshness::Stale { age_s: 3.0 });
        assert_eq!(s.label(), "stale 3.0 s");
        assert_eq!(
            Freshness::of(Some(t(6.0)), t(5.0), 1.0),
            Freshness::Fresh { age_s: 0.0 }
        );
    }
}
