//! Machine-readable progress for a parent process (the GUI's after-the-flight tab):
//! `aircap-gs fit --progress-lines` prints one line per update on stderr,
//! `progress <stage> <pos>/<len>`. The format is defined (and parsed) here only, so the job
//! and its readers cannot drift apart.

use std::io::Write as _;

/// The prefix of every progress line.
pub const PREFIX: &str = "progress";

/// The job's stages in the order they run (a reader shows "stage k of N").
pub const STAGES: [&str; 8] = [
    "index",
    "detect",
    "smooth",
    "keypoints",
    "fit",
    "write",
    "overlays",
    "evaluate",
];

/// One progress update.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ProgressLine {
    pub stage: String,
    pub pos: u64,
    pub len: u64,
}

impl ProgressLine {
    /// Fraction of this stage done, in [0, 1].
    pub fn stage_fraction(&self) -> f64 {
        if self.len == 0 {
            0.0
        } else {
            (self.pos as f64 / self.len as f64).clamp(0.0, 1.0)
        }
    }

    /// Fraction of the whole job: finished stages count whole, this one by its fraction.
    /// Stages are weighted equally (their real durations depend on the session).
    pub fn job_fraction(&self) -> f64 {
        match STAGES.iter().position(|s| *s == self.stage) {
            Some(k) => (k as f64 + self.stage_fraction()) / STAGES.len() as f64,
            None => 0.0,
        }
    }
}

pub fn format_line(stage: &str, pos: u64, len: u64) -> String {
    format!("{PREFIX} {stage} {pos}/{len}")
}

/// A progress line, or `None` for any other output of the job.
pub fn parse_line(line: &str) -> Option<ProgressLine> {
    let mut it = line.split_whitespace();
    if it.next()? != PREFIX {
        return None;
    }
    let stage = it.next()?.to_string();
    let (pos, len) = it.next()?.split_once('/')?;
    if it.next().is_some() {
        return None;
    }
    Some(ProgressLine {
        stage,
        pos: pos.parse().ok()?,
        len: len.parse().ok()?,
    })
}

/// Prints the start of a stage that has no progress bar.
pub fn announce(enabled: bool, stage: &str) {
    if enabled {
        eprintln!("{}", format_line(stage, 0, 1));
    }
}

/// An indicatif terminal that turns each redraw of a bar (template
/// `progress {prefix} {pos}/{len}`) into one line on stderr; cursor moves are ignored.
#[derive(Debug)]
pub struct LineTerm;

pub const TEMPLATE: &str = "progress {prefix} {pos}/{len}";

impl indicatif::TermLike for LineTerm {
    fn width(&self) -> u16 {
        200
    }
    fn move_cursor_up(&self, _n: usize) -> std::io::Result<()> {
        Ok(())
    }
    fn move_cursor_down(&self, _n: usize) -> std::io::Result<()> {
        Ok(())
    }
    fn move_cursor_right(&self, _n: usize) -> std::io::Result<()> {
        Ok(())
    }
    fn move_cursor_left(&self, _n: usize) -> std::io::Result<()> {
        Ok(())
    }
    fn write_line(&self, s: &str) -> std::io::Result<()> {
        self.write_str(s)
    }
    fn write_str(&self, s: &str) -> std::io::Result<()> {
        let s = s.trim();
        if parse_line(s).is_some() {
            let mut e = std::io::stderr().lock();
            writeln!(e, "{s}")?;
        }
        Ok(())
    }
    fn clear_line(&self) -> std::io::Result<()> {
        Ok(())
    }
    fn flush(&self) -> std::io::Result<()> {
        std::io::stderr().flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_round_trip_and_other_output_is_not_progress() {
        let l = parse_line(&format_line("detect", 12, 48)).unwrap();
        assert_eq!(
            l,
            ProgressLine {
                stage: "detect".into(),
                pos: 12,
                len: 48
            }
        );
        assert!((l.stage_fraction() - 0.25).abs() < 1e-12);
        // detect is the second of eight stages.
        assert!((l.job_fraction() - 1.25 / 8.0).abs() < 1e-12);
        for other in [
            "",
            "aircap-gs fit: e2e (3 MAVs)",
            "progress detect",
            "progress detect 1of2",
            "progress detect x/2",
            "progress detect 1/2 extra",
        ] {
            assert_eq!(parse_line(other), None, "{other:?}");
        }
        let unknown = parse_line("progress later 1/2").unwrap();
        assert_eq!(unknown.job_fraction(), 0.0);
        assert_eq!(parse_line("progress fit 0/0").unwrap().stage_fraction(), 0.0);
    }
}
