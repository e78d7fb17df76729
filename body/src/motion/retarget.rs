//! Re-expressing a clip for a body with a different rest pose (the prepared DeepMimic clips are
//! relative to the anny A-pose; the embedded default rests in a T-pose).
//!
//! Per joint j with exactly one child, `C_j` is the minimal rotation taking the target's rest bone
//! (j → child) onto the source's; elsewhere `C_j = I`. Keeping every global bone direction gives
//! `R'_j = C_parent(j)⁻¹ · R_j · C_j` (root: `R'_0 = R_0 · C_0`). Root translations are kept.

use nalgebra::{Rotation3, Vector3};

use super::MotionClip;
use crate::model::BodyPose;

/// The per-joint rest corrections `C_j` (rotation matrices), as described above.
pub fn rest_corrections(
    parents: &[Option<usize>],
    from_rest_joints: &[Vector3<f64>],
    to_rest_joints: &[Vector3<f64>],
) -> Vec<Rotation3<f64>> {
    let n = parents.len().min(from_rest_joints.len()).min(to_rest_joints.len());
    (0..n)
        .map(|j| {
            let children: Vec<usize> = (0..n).filter(|&c| parents[c] == Some(j)).collect();
            let [c] = children[..] else {
                return Rotation3::identity();
            };
            let d_from = from_rest_joints[c] - from_rest_joints[j];
            let d_to = to_rest_joints[c] - to_rest_joints[j];
            Rotation3::rotation_between(&d_to, &d_from).unwrap_or_else(Rotation3::identity)
        })
        .collect()
}

impl MotionClip {
    /// The clip for a body whose rest joints are `to_rest_joints`, given the rest joints of the
    /// body it was made for (same topology `parents`).
    pub fn retargeted(
        &self,
        parents: &[Option<usize>],
        from_rest_joints: &[Vector3<f64>],
        to_rest_joints: &[Vector3<f64>],
    ) -> MotionClip {
        let c = rest_corrections(parents, from_rest_joints, to_rest_joints);
        let frames = self
            .frames
            .iter()
            .map(|f| {
                let joint_axis_angle = f
                    .joint_axis_angle
                    .iter()
                    .enumerate()
                    .map(|(j, w)| {
                        let Some(cj) = c.get(j) else { return *w };
                        let r = Rotation3::from_scaled_axis(*w) * cj;
                        match parents.get(j).copied().flatten().and_then(|p| c.get(p)) {
                            Some(cp) => (cp.inverse() * r).scaled_axis(),
                            None => r.scaled_axis(),
                        }
                    })
                    .collect();
                BodyPose {
                    root_translation_m: f.root_translation_m,
                    joint_axis_angle,
                }
            })
            .collect();
        MotionClip {
            name: format!("{} (retargeted)", self.name),
            fps: self.fps,
            frames,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Global bone directions (j → its only child) under a pose, by plain forward kinematics.
    fn bone_dirs(parents: &[Option<usize>], rest: &[Vector3<f64>], pose: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
        let mut g = vec![Rotation3::identity(); parents.len()];
        for j in 0..parents.len() {
            let local = Rotation3::from_scaled_axis(pose[j]);
            g[j] = match parents[j] {
                Some(p) => g[p] * local,
                None => local,
            };
        }
        (0..parents.len())
            .filter_map(|c| parents[c].map(|p| (g[p] * (rest[c] - rest[p])).normalize()))
            .collect()
    }

    #[test]
    fn retargeting_keeps_every_global_bone_direction() {
        // pelvis → spine → shoulder → elbow → wrist, plus a second pelvis child (a leg).
        let parents = [None, Some(0), Some(1), Some(2), Some(3), Some(0)];
        let t_pose = [
            Vector3::zeros(),
            Vector3::new(0.0, 0.3, 0.0),
            Vector3::new(0.2, 0.5, 0.0),
            Vector3::new(0.5, 0.5, 0.0),
            Vector3::new(0.8, 0.5, 0.0),
            Vector3::new(0.1, -0.4, 0.0),
        ];
        // An A-pose: the arm hangs 45° down; the leg slightly apart.
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let a_pose = [
            Vector3::zeros(),
            Vector3::new(0.0, 0.3, 0.0),
            Vector3::new(0.2, 0.5, 0.0),
            Vector3::new(0.2 + 0.3 * s, 0.5 - 0.3 * s, 0.0),
            Vector3::new(0.2 + 0.6 * s, 0.5 - 0.6 * s, 0.02),
            Vector3::new(0.15, -0.4, 0.0),
        ];
        let pose: Vec<Vector3<f64>> = (0..6)
            .map(|j| Vector3::new(0.3 * j as f64 - 0.4, 0.2, -0.5 + 0.1 * j as f64))
            .collect();
        let clip = MotionClip {
            name: "test".into(),
            fps: 30.0,
            frames: vec![BodyPose {
                root_translation_m: Vector3::new(1.0, 2.0, 3.0),
                joint_axis_angle: pose.clone(),
            }],
        };
        let out = clip.retargeted(&parents, &a_pose, &t_pose);
        let want = bone_dirs(&parents, &a_pose, &pose);
        let got = bone_dirs(&parents, &t_pose, &out.frames[0].joint_axis_angle);
        // Bones below single-child joints are matched exactly; the pelvis children keep their
        // rest difference (no unique bone to align at a branching joint).
        for (k, (w, g)) in want.iter().zip(&got).enumerate() {
            if k == 0 || k == 4 {
                continue;
            }
            assert!((w - g).norm() < 1e-12, "bone {k}: {w:?} vs {g:?}");
        }
        assert!(
            (clip.frames[0].joint_axis_angle[2] - out.frames[0].joint_axis_angle[2]).norm() > 0.3,
            "the shoulder was corrected"
        );
        assert_eq!(out.frames[0].root_translation_m, clip.frames[0].root_translation_m);
    }
}
