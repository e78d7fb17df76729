//! `--range START..END`: seconds from the session's first recorded message (either end may be
//! left out), resolved to absolute times once the session start is known.

use aircap_protocol::Timestamp;

use super::error::OfflineError;

/// A range as given on the command line, seconds relative to the session start.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RelativeRange {
    pub start_s: Option<f64>,
    pub end_s: Option<f64>,
}

impl std::str::FromStr for RelativeRange {
    type Err = OfflineError;
    fn from_str(s: &str) -> Result<Self, OfflineError> {
        let bad = |reason: &str| OfflineError::Range {
            range: s.to_string(),
            reason: reason.to_string(),
        };
        let (a, b) = s
            .split_once("..")
            .ok_or_else(|| bad("expected START..END in seconds, e.g. 10..40"))?;
        let num = |x: &str| -> Result<Option<f64>, OfflineError> {
            let x = x.trim();
            if x.is_empty() {
                return Ok(None);
            }
            let v: f64 = x
                .parse()
                .map_err(|_| bad(&format!("{x:?} is not a number of seconds")))?;
            if !v.is_finite() || v < 0.0 {
                return Err(bad(&format!("{x} must be a finite number ≥ 0")));
            }
            Ok(Some(v))
        };
        let r = RelativeRange {
            start_s: num(a)?,
            end_s: num(b)?,
        };
        if let (Some(a), Some(b)) = (r.start_s, r.end_s)
            && b <= a
        {
            return Err(bad("END must be after START"));
        }
        Ok(r)
    }
}

impl std::fmt::Display for RelativeRange {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = |v: Option<f64>| v.map(|v| format!("{v}")).unwrap_or_default();
        write!(f, "{}..{}", s(self.start_s), s(self.end_s))
    }
}

impl RelativeRange {
    pub fn resolve(&self, session_start: Timestamp) -> TimeRange {
        let at = |s: f64| session_start.plus_nanos((s * 1e9).round() as i64);
        TimeRange {
            start: self.start_s.map(at),
            end: self.end_s.map(at),
        }
    }
}

/// Absolute time range, ends included; `None` = open.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TimeRange {
    pub start: Option<Timestamp>,
    pub end: Option<Timestamp>,
}

impl TimeRange {
    pub const ALL: TimeRange = TimeRange { start: None, end: None };

    pub fn contains(&self, t: Timestamp) -> bool {
        self.start.is_none_or(|s| t >= s) && self.end.is_none_or(|e| t <= e)
    }

    /// Contained in the range widened by `margin_s` on both sides.
    pub fn contains_with_margin(&self, t: Timestamp, margin_s: f64) -> bool {
        let m = (margin_s * 1e9) as i64;
        self.start.is_none_or(|s| t >= s.plus_nanos(-m)) && self.end.is_none_or(|e| t <= e.plus_nanos(m))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_open_and_closed_ranges_and_rejects_bad_ones() {
        let r: RelativeRange = "10..40.5".parse().unwrap();
        assert_eq!((r.start_s, r.end_s), (Some(10.0), Some(40.5)));
        let r: RelativeRange = "..5".parse().unwrap();
        assert_eq!((r.start_s, r.end_s), (None, Some(5.0)));
        for bad in ["10", "a..b", "5..2", "-1..3", "nan..3"] {
            let e = bad.parse::<RelativeRange>().unwrap_err().to_string();
            assert!(e.contains(bad), "{e}");
        }
        let t = r.resolve(Timestamp::from_millis(1000));
        assert!(t.contains(Timestamp::from_millis(6000)) && !t.contains(Timestamp::from_millis(6001)));
    }
}
