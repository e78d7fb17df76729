//! The alert log: companions' own alerts (from heartbeats) and the ground station's derived
//! ones (link lost, separation, fence, person lost, low battery), deduplicated, newest first.

use aircap_protocol::{MavId, Severity, Timestamp};

/// A repeat of the same (MAV, code) within this window refreshes the entry instead of adding one
/// (companions repeat their alerts in every heartbeat for 10 s; conditions are re-checked every frame).
pub const REPEAT_WINDOW_S: f64 = 15.0;
/// An entry counts as active while it was seen this recently; the worst active one is shown.
pub const ACTIVE_S: f64 = 5.0;
const MAX_ENTRIES: usize = 500;

#[derive(Debug, Clone, PartialEq)]
pub struct LoggedAlert {
    /// When it was first raised (ground-station clock).
    pub first_seen: Timestamp,
    pub last_seen: Timestamp,
    /// `None` for fleet-wide alerts.
    pub mav: Option<MavId>,
    pub severity: Severity,
    pub code: String,
    pub text: String,
    /// How many times it was raised within the repeat window.
    pub count: u32,
}

impl LoggedAlert {
    pub fn is_active(&self, now: Timestamp) -> bool {
        now.seconds_since(self.last_seen) <= ACTIVE_S
    }
}

fn rank(s: Severity) -> u8 {
    match s {
        Severity::Info => 0,
        Severity::Warning => 1,
        Severity::Critical => 2,
    }
}

#[derive(Debug, Clone, Default)]
pub struct AlertLog {
    /// Oldest first (by first_seen).
    entries: Vec<LoggedAlert>,
}

impl AlertLog {
    pub fn raise(&mut self, now: Timestamp, mav: Option<MavId>, severity: Severity, code: &str, text: &str) {
        if let Some(e) = self
            .entries
            .iter_mut()
            .rev()
            .find(|e| e.mav == mav && e.code == code && now.seconds_since(e.last_seen) <= REPEAT_WINDOW_S)
        {
            e.last_seen = now;
            e.count += 1;
            // Escalation shows; text follows the latest wording (it may carry numbers).
            if rank(severity) > rank(e.severity) {
                e.severity = severity;
            }
            e.text = text.to_string();
            return;
        }
        self.entries.push(LoggedAlert {
            first_seen: now,
            last_seen: now,
            mav,
            severity,
            code: code.to_string(),
            text: text.to_string(),
            count: 1,
        });
        if self.entries.len() > MAX_ENTRIES {
            let drop = self.entries.len() - MAX_ENTRIES;
            self.entries.drain(..drop);
        }
    }

    /// Newest first.
    pub fn newest_first(&self) -> impl Iterator<Item = &LoggedAlert> {
        self.entries.iter().rev()
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The most severe active alert (the newest among equals).
    pub fn worst(&self, now: Timestamp) -> Option<&LoggedAlert> {
        self.entries
            .iter()
            .rev()
            .filter(|e| e.is_active(now))
            .fold(None, |best: Option<&LoggedAlert>, e| match best {
                Some(b) if rank(b.severity) >= rank(e.severity) => Some(b),
                _ => Some(e),
            })
    }
}

/// `HH:MM:SS` (UTC) of a wall-clock stamp.
pub fn clock_label(t: Timestamp) -> String {
    let s = t.as_secs_f64().rem_euclid(86_400.0) as u64;
    format!("{:02}:{:02}:{:02}", s / 3600, (s / 60) % 60, s % 60)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(s: f64) -> Timestamp {
        Timestamp::from_secs_f64(s)
    }

    #[test]
    fn repeats_refresh_and_worst_is_the_most_severe_active() {
        let mut log = AlertLog::default();
        log.raise(
            t(0.0),
            Some(MavId(1)),
            Severity::Warning,
            "battery.low",
            "mav1 battery 20 %",
        );
        log.raise(
            t(1.0),
            Some(MavId(1)),
            Severity::Warning,
            "battery.low",
            "mav1 battery 19 %",
        );
        assert_eq!(log.len(), 1);
        assert_eq!(log.newest_first().next().unwrap().count, 2);
        assert_eq!(log.newest_first().next().unwrap().text, "mav1 battery 19 %");
        log.raise(
            t(2.0),
            Some(MavId(2)),
            Severity::Critical,
            "link.lost",
            "mav2 link lost",
        );
        log.raise(t(3.0), None, Severity::Info, "person.found", "person found");
        let order: Vec<&str> = log.newest_first().map(|e| e.code.as_str()).collect();
        assert_eq!(order, ["person.found", "link.lost", "battery.low"]);
        assert_eq!(log.worst(t(3.0)).unwrap().code, "link.lost");
        // Once the critical one is no longer raised it stops being active; the log keeps it.
        log.raise(
            t(9.0),
            Some(MavId(1)),
            Severity::Warning,
            "battery.low",
            "mav1 battery 18 %",
        );
        assert_eq!(log.worst(t(9.0)).unwrap().code, "battery.low");
        assert_eq!(log.len(), 3);
        // Long after the window a repeat is a new entry.
        log.raise(
            t(40.0),
            Some(MavId(2)),
            Severity::Critical,
            "link.lost",
            "mav2 link lost",
        );
        assert_eq!(log.len(), 4);
        assert!(log.worst(t(100.0)).is_none());
    }

    #[test]
    fn clock_labels() {
        assert_eq!(clock_label(t(3600.0 * 25.0 + 61.5)), "01:01:01");
    }
}
