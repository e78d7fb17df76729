//! Motion clips: sequences of [`BodyPose`]s at a fixed frame rate, in the body-model frame
//! (y up, the floor at y = 0, the root translation = the pelvis position).

mod npz;
mod procedural;
mod retarget;

use nalgebra::Vector3;

use crate::model::BodyPose;
use crate::rotation::slerp_axis_angle;

pub use procedural::PROCEDURAL_PELVIS_HEIGHT_M;
pub use retarget::rest_corrections;

/// What [`MotionClip::sample`] does outside `[0, duration]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Playback {
    /// Hold the first/last frame.
    Clamp,
    /// Wrap around; the root jumps back at each wrap.
    Loop,
    /// Wrap the pose, but carry the root forward by the clip's horizontal displacement per cycle
    /// (a walk keeps walking).
    LoopAdvancing,
}

#[derive(Debug, Clone, PartialEq)]
pub struct MotionClip {
    pub name: String,
    pub fps: f64,
    pub frames: Vec<BodyPose>,
}

impl MotionClip {
    /// Time from the first to the last frame, seconds.
    pub fn duration_s(&self) -> f64 {
        if self.frames.len() < 2 || self.fps.is_nan() || self.fps <= 0.0 {
            0.0
        } else {
            (self.frames.len() - 1) as f64 / self.fps
        }
    }

    /// The pose at time `t_s` (seconds from the first frame): roots interpolated linearly, joint
    /// rotations by slerp. An empty clip gives the rest pose of 24 joints.
    pub fn sample(&self, t_s: f64, playback: Playback) -> BodyPose {
        let Some(first) = self.frames.first() else {
            return BodyPose::rest(crate::joints::SMPL24_NAMES.len());
        };
        let duration = self.duration_s();
        if duration <= 0.0 || !t_s.is_finite() {
            return first.clone();
        }
        let (local_t, cycles) = match playback {
            Playback::Clamp => (t_s.clamp(0.0, duration), 0.0),
            Playback::Loop | Playback::LoopAdvancing => {
                let c = (t_s / duration).floor();
                (t_s - c * duration, c)
            }
        };
        let x = local_t * self.fps;
        let i = (x.floor() as usize).min(self.frames.len() - 2);
        let a = &self.frames[i];
        let b = &self.frames[i + 1];
        let t = (x - i as f64).clamp(0.0, 1.0);
        let n = a.joint_axis_angle.len().max(b.joint_axis_angle.len());
        let zero = Vector3::zeros();
        let joint_axis_angle = (0..n)
            .map(|j| {
                let ra = a.joint_axis_angle.get(j).unwrap_or(&zero);
                let rb = b.joint_axis_angle.get(j).unwrap_or(&zero);
                slerp_axis_angle(ra, rb, t)
            })
            .collect();
        let mut root = a.root_translation_m.lerp(&b.root_translation_m, t);
        if playback == Playback::LoopAdvancing {
            let last = self.frames.last().unwrap_or(first);
            let mut per_cycle = last.root_translation_m - first.root_translation_m;
            per_cycle.y = 0.0;
            root += cycles * per_cycle;
        }
        BodyPose {
            root_translation_m: root,
            joint_axis_angle,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_frame_clip() -> MotionClip {
        let mut a = BodyPose::rest(24);
        let mut b = BodyPose::rest(24);
        b.root_translation_m = Vector3::new(0.0, 0.0, 1.0);
        a.joint_axis_angle[18] = Vector3::new(0.0, 0.0, 0.0);
        b.joint_axis_angle[18] = Vector3::new(0.0, -1.0, 0.0);
        MotionClip {
            name: "t".into(),
            fps: 1.0,
            frames: vec![a, b],
        }
    }

    #[test]
    fn sample_interpolates_and_respects_playback() {
        let c = two_frame_clip();
        assert_eq!(c.duration_s(), 1.0);
        let mid = c.sample(0.5, Playback::Clamp);
        assert!((mid.root_translation_m.z - 0.5).abs() < 1e-12);
        assert!((mid.joint_axis_angle[18].y + 0.5).abs() < 1e-12);
        assert!((c.sample(7.0, Playback::Clamp).root_translation_m.z - 1.0).abs() < 1e-12);
        assert!((c.sample(2.25, Playback::Loop).root_translation_m.z - 0.25).abs() < 1e-12);
        assert!((c.sample(2.25, Playback::LoopAdvancing).root_translation_m.z - 2.25).abs() < 1e-12);
        assert!((c.sample(-0.75, Playback::Loop).root_translation_m.z - 0.25).abs() < 1e-12);
    }

    #[test]
    fn empty_clip_gives_rest_pose() {
        let c = MotionClip {
            name: "e".into(),
            fps: 30.0,
            frames: vec![],
        };
        assert_eq!(c.duration_s(), 0.0);
        assert_eq!(c.sample(1.0, Playback::Loop), BodyPose::rest(24));
    }
}
