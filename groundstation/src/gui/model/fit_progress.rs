//! What the after-the-flight tab knows of a running offline job: its newest progress line
//! (stage, position) and the tail of its other output. Fed line by line; pure.

use std::collections::VecDeque;

use crate::offline::progress_lines::{ProgressLine, STAGES, parse_line};

/// Output lines kept for display.
pub const LOG_LINES: usize = 400;

#[derive(Debug, Clone, Default, PartialEq)]
pub struct FitProgress {
    pub latest: Option<ProgressLine>,
    /// Every stage reported so far, in order.
    pub stages_seen: Vec<String>,
    /// Lines that were not progress (the job's summary, errors), oldest first.
    pub log: VecDeque<String>,
}

impl FitProgress {
    pub fn feed(&mut self, line: &str) {
        match parse_line(line) {
            Some(p) => {
                if self.stages_seen.last() != Some(&p.stage) {
                    self.stages_seen.push(p.stage.clone());
                }
                self.latest = Some(p);
            }
            None => {
                if self.log.len() == LOG_LINES {
                    self.log.pop_front();
                }
                self.log.push_back(line.to_string());
            }
        }
    }

    /// "stage k/N: name pos/len" for the progress bar's text.
    pub fn label(&self) -> String {
        match &self.latest {
            None => "starting…".into(),
            Some(p) => {
                let k = STAGES.iter().position(|s| *s == p.stage).map_or(0, |k| k + 1);
                format!("stage {k}/{}: {} {}/{}", STAGES.len(), p.stage, p.pos, p.len)
            }
        }
    }

    pub fn fraction(&self) -> f32 {
        self.latest.as_ref().map_or(0.0, |p| p.job_fraction() as f32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn progress_lines_move_the_bar_and_other_lines_go_to_the_log() {
        let mut p = FitProgress::default();
        assert_eq!(p.label(), "starting…");
        p.feed("progress index 0/1");
        p.feed("progress detect 30/120");
        p.feed("some warning");
        assert_eq!(p.label(), "stage 2/8: detect 30/120");
        assert!((p.fraction() - (1.25 / 8.0) as f32).abs() < 1e-6);
        assert_eq!(p.log, ["some warning"]);
        assert_eq!(p.stages_seen, ["index", "detect"]);
        for i in 0..LOG_LINES + 5 {
            p.feed(&format!("line {i}"));
        }
        assert_eq!(p.log.len(), LOG_LINES);
        assert_eq!(p.log.back().map(String::as_str), Some("line 404"));
    }
}
