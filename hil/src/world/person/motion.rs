//! The person's repertoire: named in-place actions and the walk, as `aircap-body` motion clips.
//!
//! A prepared clip (`<motion_dir>/<stem>.npz`, motion capture retargeted by the models issue)
//! is used when one of the action's file stems exists; otherwise a procedural clip stands in.

use std::path::Path;

use aircap_body::MotionClip;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Action {
    JumpingJacks,
    Bending,
    ArmSwing,
    Punching,
    Kicking,
    Dancing,
}

impl Action {
    pub const ALL: [Action; 6] = [
        Action::JumpingJacks,
        Action::Bending,
        Action::ArmSwing,
        Action::Punching,
        Action::Kicking,
        Action::Dancing,
    ];
    pub const NAMES: [&'static str; 6] = [
        "jumping_jacks",
        "bending",
        "arm_swing",
        "punching",
        "kicking",
        "dancing",
    ];

    pub fn name(self) -> &'static str {
        Self::NAMES[Self::ALL.iter().position(|a| *a == self).unwrap_or(0)]
    }

    pub fn parse(s: &str) -> Option<Action> {
        Self::NAMES.iter().position(|n| *n == s).map(|i| Self::ALL[i])
    }

    /// File stems that hold this action among the prepared clips, preferred first.
    pub fn clip_stems(self) -> &'static [&'static str] {
        match self {
            Action::JumpingJacks => &["jumping_jacks", "jump", "humanoid3d_jump"],
            Action::Bending => &["bending", "bend", "humanoid3d_getup_facedown"],
            Action::ArmSwing => &["arm_swing"],
            Action::Punching => &["punching", "punch", "humanoid3d_punch"],
            Action::Kicking => &["kicking", "kick", "humanoid3d_kick", "spinkick", "humanoid3d_spinkick"],
            Action::Dancing => &[
                "dancing",
                "dance_a",
                "humanoid3d_dance_a",
                "dance_b",
                "humanoid3d_dance_b",
            ],
        }
    }

    /// The procedural stand-in (the body crate ships jumping jacks and an arm swing; the other
    /// actions reuse the nearest of those until prepared clips exist).
    pub fn procedural_clip(self) -> MotionClip {
        match self {
            Action::JumpingJacks | Action::Kicking | Action::Dancing => MotionClip::procedural_jumping_jacks(),
            Action::Bending | Action::ArmSwing | Action::Punching => MotionClip::procedural_arm_swing(),
        }
    }
}

/// Where a clip came from (reported at start so a run says what it simulated).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ClipSource {
    Prepared(String),
    Procedural,
}

/// The clip for an action: the first prepared file that exists and loads, else procedural.
/// A prepared file that exists but does not load is reported in the `Err` side of the source.
pub fn load_action(action: Action, motion_dir: Option<&Path>) -> (MotionClip, ClipSource, Option<String>) {
    let mut problem = None;
    if let Some(dir) = motion_dir {
        for stem in action.clip_stems() {
            let p = dir.join(format!("{stem}.npz"));
            if !p.is_file() {
                continue;
            }
            match MotionClip::load_npz(&p) {
                Ok(c) if c.frames.len() >= 2 => return (c, ClipSource::Prepared(p.display().to_string()), None),
                Ok(_) => problem = Some(format!("{}: fewer than 2 frames", p.display())),
                Err(e) => problem = Some(format!("{}: {e}", p.display())),
            }
        }
    }
    (action.procedural_clip(), ClipSource::Procedural, problem)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_missing_dir_falls_back() {
        for a in Action::ALL {
            assert_eq!(Action::parse(a.name()), Some(a));
        }
        assert_eq!(Action::parse("moonwalk"), None);
        let (clip, src, problem) = load_action(Action::Kicking, Some(Path::new("/nonexistent")));
        assert_eq!(src, ClipSource::Procedural);
        assert!(problem.is_none() && clip.duration_s() > 0.5);
    }

    #[test]
    fn a_corrupt_prepared_clip_is_reported_and_replaced() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("punch.npz"), b"not a zip").unwrap();
        let (_, src, problem) = load_action(Action::Punching, Some(dir.path()));
        assert_eq!(src, ClipSource::Procedural);
        assert!(problem.unwrap().contains("punch.npz"));
    }
}
