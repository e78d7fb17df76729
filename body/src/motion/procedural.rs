//! Procedural motion stand-ins that need no files: a walk, jumping jacks, an arm swing.
//!
//! Angles are hand-tuned gait/exercise curves (sinusoids), not motion capture: good enough to
//! drive a simulated person and to exercise the fitting; the prepared DeepMimic clips replace
//! them where they exist.

use std::f64::consts::{FRAC_PI_2, TAU};

use nalgebra::Vector3;

use super::MotionClip;
use crate::joints::*;
use crate::model::BodyPose;
use crate::rotation::{axis_angle_from_matrix, matrix_from_axis_angle};

/// Pelvis height of the procedural clips (the embedded default body's standing height).
pub const PROCEDURAL_PELVIS_HEIGHT_M: f64 = crate::procedural::PELVIS_HEIGHT_M;
const FPS: f64 = 30.0;

/// Arms hanging down from the T-pose, slightly away from the body.
fn arms_down(p: &mut BodyPose, abduction_rad: f64) {
    p.joint_axis_angle[L_SHOULDER] = Vector3::new(0.0, 0.0, -(FRAC_PI_2 - abduction_rad));
    p.joint_axis_angle[R_SHOULDER] = Vector3::new(0.0, 0.0, FRAC_PI_2 - abduction_rad);
}

/// Pre-multiplies a shoulder rotation by a swing about x (negative = hand forward).
fn swing_arm(p: &mut BodyPose, shoulder: usize, angle_rad: f64) {
    let r = matrix_from_axis_angle(&Vector3::new(angle_rad, 0.0, 0.0))
        * matrix_from_axis_angle(&p.joint_axis_angle[shoulder]);
    p.joint_axis_angle[shoulder] = axis_angle_from_matrix(&r);
}

fn clip(name: &str, period_s: f64, cycles: usize, f: impl Fn(f64) -> BodyPose) -> MotionClip {
    let n = (period_s * cycles as f64 * FPS).round() as usize + 1;
    MotionClip {
        name: name.to_string(),
        fps: FPS,
        frames: (0..n).map(|i| f(i as f64 / FPS)).collect(),
    }
}

impl MotionClip {
    /// Walking along +z (the facing direction) at `speed_mps` (clamped to 0.2–2.5 m/s): 2 gait
    /// cycles; play with [`super::Playback::LoopAdvancing`] to keep walking.
    pub fn procedural_walk(speed_mps: f64) -> MotionClip {
        let speed = if speed_mps.is_finite() {
            speed_mps.clamp(0.2, 2.5)
        } else {
            1.4
        };
        // Cadence grows with speed (≈ 1.8 steps/s at 1.4 m/s).
        let step_hz = 1.8 * (speed / 1.4).sqrt();
        let period = 2.0 / step_hz;
        let amp = 0.35 * (speed / 1.4).sqrt().min(1.3);
        clip("procedural_walk", period, 2, |t| {
            let ph = TAU * t / period;
            let mut p = BodyPose::rest(24);
            arms_down(&mut p, 0.12);
            // Hip flexion is a negative rotation about x (thigh forward); knees bend positive.
            p.joint_axis_angle[L_HIP] = Vector3::new(-amp * ph.sin(), 0.0, 0.0);
            p.joint_axis_angle[R_HIP] = Vector3::new(amp * ph.sin(), 0.0, 0.0);
            let knee = |x: f64| 0.1 + 0.55 * (0.5 + 0.5 * x).powi(2);
            p.joint_axis_angle[L_KNEE] = Vector3::new(knee((ph - 1.2).cos()), 0.0, 0.0);
            p.joint_axis_angle[R_KNEE] = Vector3::new(knee((ph - 1.2 + std::f64::consts::PI).cos()), 0.0, 0.0);
            // Arms swing opposite to the legs: a rotation about x (negative = forward) before hanging.
            let swing = 0.6 * amp * ph.sin();
            swing_arm(&mut p, L_SHOULDER, swing);
            swing_arm(&mut p, R_SHOULDER, -swing);
            p.joint_axis_angle[L_ELBOW] = Vector3::new(0.0, -0.25, 0.0);
            p.joint_axis_angle[R_ELBOW] = Vector3::new(0.0, 0.25, 0.0);
            p.joint_axis_angle[SPINE2] = Vector3::new(0.0, 0.1 * ph.sin(), 0.0);
            let bob = 0.02 * (2.0 * ph).cos();
            p.root_translation_m = Vector3::new(0.0, PROCEDURAL_PELVIS_HEIGHT_M - 0.03 + bob, speed * t);
            p
        })
    }

    /// Jumping jacks in place: 3 repetitions of 1.2 s.
    pub fn procedural_jumping_jacks() -> MotionClip {
        let period = 1.2;
        clip("procedural_jumping_jacks", period, 3, |t| {
            let s = 0.5 - 0.5 * (TAU * t / period).cos(); // 0 closed … 1 open
            let mut p = BodyPose::rest(24);
            // Arms from down (≈ −80°) to up (≈ +70°) about z.
            let arm = -1.4 + 2.6 * s;
            p.joint_axis_angle[L_SHOULDER] = Vector3::new(0.0, 0.0, arm);
            p.joint_axis_angle[R_SHOULDER] = Vector3::new(0.0, 0.0, -arm);
            p.joint_axis_angle[L_HIP] = Vector3::new(0.0, 0.0, 0.3 * s);
            p.joint_axis_angle[R_HIP] = Vector3::new(0.0, 0.0, -0.3 * s);
            p.joint_axis_angle[L_KNEE] = Vector3::new(0.15 * (1.0 - s), 0.0, 0.0);
            p.joint_axis_angle[R_KNEE] = Vector3::new(0.15 * (1.0 - s), 0.0, 0.0);
            let hop = 0.08 * (TAU * t / period * 2.0).sin().max(0.0);
            p.root_translation_m = Vector3::new(0.0, PROCEDURAL_PELVIS_HEIGHT_M - 0.02 * s + hop, 0.0);
            p
        })
    }

    /// Standing, both arms swinging forward and back with bending elbows: 3 cycles of 2 s.
    pub fn procedural_arm_swing() -> MotionClip {
        let period = 2.0;
        clip("procedural_arm_swing", period, 3, |t| {
            let ph = TAU * t / period;
            let mut p = BodyPose::rest(24);
            arms_down(&mut p, 0.1);
            swing_arm(&mut p, L_SHOULDER, -0.9 * ph.sin());
            swing_arm(&mut p, R_SHOULDER, -0.9 * ph.sin());
            p.joint_axis_angle[L_ELBOW] = Vector3::new(0.0, -0.5 - 0.5 * ph.cos(), 0.0);
            p.joint_axis_angle[R_ELBOW] = Vector3::new(0.0, 0.5 + 0.5 * ph.cos(), 0.0);
            p.joint_axis_angle[PELVIS] = Vector3::new(0.0, 0.15 * ph.sin(), 0.0);
            p.root_translation_m = Vector3::new(0.0, PROCEDURAL_PELVIS_HEIGHT_M, 0.0);
            p
        })
    }

    /// Every procedural clip (walk at 1.4 m/s).
    pub fn procedural_all() -> Vec<MotionClip> {
        vec![
            Self::procedural_walk(1.4),
            Self::procedural_jumping_jacks(),
            Self::procedural_arm_swing(),
        ]
    }
}
