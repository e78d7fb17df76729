//! Prepared motion clips: `.npz` with `fps` (scalar or (1,)), `pelvis_position_m` (T,3) or
//! else `root_translation_m` (T,3), `pose_axis_angle` (T,J,3), optional `joint_names` (J,) —
//! body-model frame (SMPL, y up).

use std::path::Path;

use nalgebra::Vector3;

use super::MotionClip;
use crate::BodyError;
use crate::model::BodyPose;
use crate::npz_read::Npz;

impl MotionClip {
    pub fn load_npz(path: &Path) -> Result<MotionClip, BodyError> {
        let npz = Npz::open(path)?;
        let fps_arr = npz.floats("fps")?;
        if fps_arr.len() != 1 {
            return Err(npz.bad_shape("fps", fps_arr.shape(), "() or (1,)"));
        }
        let fps = fps_arr.iter().copied().next().unwrap_or(0.0);
        if fps.is_nan() || fps <= 0.0 {
            return Err(npz.bad_value("fps", format!("{fps} is not a positive frame rate")));
        }
        // `BodyPose::root_translation_m` is where the pelvis ends up. Prepared clips carry it as
        // `pelvis_position_m`; `root_translation_m` there is SMPL's `transl` (an offset added
        // after skinning, ≈ one pelvis height lower), used only when the pelvis key is absent.
        let root_key = if npz.has("pelvis_position_m") {
            "pelvis_position_m"
        } else {
            "root_translation_m"
        };
        let root = npz.floats(root_key)?;
        if root.ndim() != 2 || root.shape()[1] != 3 {
            return Err(npz.bad_shape(root_key, root.shape(), "(T, 3)"));
        }
        let t = root.shape()[0];
        let pose = npz.floats("pose_axis_angle")?;
        if pose.ndim() != 3 || pose.shape()[0] != t || pose.shape()[2] != 3 {
            return Err(npz.bad_shape("pose_axis_angle", pose.shape(), format!("({t}, J, 3)")));
        }
        let nj = pose.shape()[1];
        if npz.has("joint_names") {
            let names = npz.strings("joint_names")?;
            if names.len() != nj {
                return Err(npz.bad_shape("joint_names", &[names.len()], format!("({nj},)")));
            }
        }
        let frames = (0..t)
            .map(|i| BodyPose {
                root_translation_m: Vector3::new(root[[i, 0]], root[[i, 1]], root[[i, 2]]),
                joint_axis_angle: (0..nj)
                    .map(|j| Vector3::new(pose[[i, j, 0]], pose[[i, j, 1]], pose[[i, j, 2]]))
                    .collect(),
            })
            .collect();
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "clip".into());
        Ok(MotionClip { name, fps, frames })
    }
}
