//! BVH export of the fitted motion (Blender, MotionBuilder…): the body model's skeleton with
//! the fitted shape's rest offsets, metres, Y up (the body-model frame: x = the body's left at
//! zero heading = west, y = up, z = north), rotation channels ZXY in degrees. Fitted frames
//! come at the reference camera's (irregular) image times; BVH needs a constant frame time,
//! so the motion is resampled (root lerp, local rotations slerp).

use aircap_body::rotation::slerp_axis_angle;
use aircap_body::{BodyModel, BodyPose, Shape};
use nalgebra::{Rotation3, Vector3};

/// One fitted pose at a time (seconds from any origin), sorted by time.
#[derive(Debug, Clone, PartialEq)]
pub struct TimedPose {
    pub time_s: f64,
    pub pose: BodyPose,
}

/// Resamples at `fps` from the first to the last pose.
pub fn resample(poses: &[TimedPose], fps: f64) -> Vec<TimedPose> {
    let (Some(first), Some(last)) = (poses.first(), poses.last()) else {
        return Vec::new();
    };
    // The tolerance keeps the last frame of a span of whole frame times: k/fps in f64 nanosecond
    // stamps times fps is often a hair below k (4/30 s · 30 = 3.9999999999999996).
    let n = ((last.time_s - first.time_s) * fps + 1e-6).floor() as usize + 1;
    (0..n)
        .map(|k| {
            let t = first.time_s + k as f64 / fps;
            let i = poses.partition_point(|p| p.time_s <= t).clamp(1, poses.len());
            let a = &poses[i - 1];
            let b = poses.get(i).unwrap_or(a);
            let span = b.time_s - a.time_s;
            let w = if span > 0.0 {
                ((t - a.time_s) / span).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let nj = a.pose.joint_axis_angle.len().max(b.pose.joint_axis_angle.len());
            let get = |p: &BodyPose, j: usize| p.joint_axis_angle.get(j).copied().unwrap_or_default();
            TimedPose {
                time_s: t,
                pose: BodyPose {
                    root_translation_m: a.pose.root_translation_m.lerp(&b.pose.root_translation_m, w),
                    joint_axis_angle: (0..nj)
                        .map(|j| slerp_axis_angle(&get(&a.pose, j), &get(&b.pose, j), w))
                        .collect(),
                },
            }
        })
        .collect()
}

/// `R = Rz(z)·Rx(x)·Ry(y)` → (z, x, y) radians (BVH channel order Zrotation Xrotation Yrotation).
pub fn euler_zxy(r: &Rotation3<f64>) -> (f64, f64, f64) {
    let m = r.matrix();
    let x = m[(2, 1)].clamp(-1.0, 1.0).asin();
    if m[(2, 1)].abs() < 1.0 - 1e-12 {
        ((-m[(0, 1)]).atan2(m[(1, 1)]), x, (-m[(2, 0)]).atan2(m[(2, 2)]))
    } else {
        // Gimbal lock: y folded into z.
        (m[(1, 0)].atan2(m[(0, 0)]), x, 0.0)
    }
}

/// The BVH text. `poses` must be uniformly spaced at `1 / fps`.
pub fn write_bvh(model: &BodyModel, shape: &Shape, poses: &[TimedPose], fps: f64) -> String {
    let names = model.joint_names();
    let parents = model.parents();
    let rest = model.rest_joints(shape);
    let nj = model.num_joints();
    let kids: Vec<Vec<usize>> = (0..nj)
        .map(|j| (0..nj).filter(|&c| parents[c] == Some(j)).collect())
        .collect();
    let mut order = Vec::new();
    let mut s = String::from("HIERARCHY\n");
    #[allow(clippy::too_many_arguments)]
    fn node(
        j: usize,
        depth: usize,
        s: &mut String,
        order: &mut Vec<usize>,
        names: &[String],
        parents: &[Option<usize>],
        rest: &[Vector3<f64>],
        children: &[Vec<usize>],
    ) {
        let pad = "  ".repeat(depth);
        let off = match parents[j] {
            Some(p) => rest[j] - rest[p],
            None => Vector3::zeros(),
        };
        let kind = if parents[j].is_none() { "ROOT" } else { "JOINT" };
        let name: String = names[j]
            .chars()
            .map(|c| if c.is_whitespace() { '_' } else { c })
            .collect();
        *s += &format!("{pad}{kind} {name}\n{pad}{{\n");
        *s += &format!("{pad}  OFFSET {:.6} {:.6} {:.6}\n", off.x, off.y, off.z);
        if parents[j].is_none() {
            *s += &format!("{pad}  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n");
        } else {
            *s += &format!("{pad}  CHANNELS 3 Zrotation Xrotation Yrotation\n");
        }
        order.push(j);
        let kids = &children[j];
        if kids.is_empty() {
            // An end site continuing the bone by a third of its length (10 cm for the root).
            let tip = if off.norm() > 1e-9 {
                off / 3.0
            } else {
                Vector3::new(0.0, 0.1, 0.0)
            };
            *s += &format!(
                "{pad}  End Site\n{pad}  {{\n{pad}    OFFSET {:.6} {:.6} {:.6}\n{pad}  }}\n",
                tip.x, tip.y, tip.z
            );
        }
        for &c in kids {
            node(c, depth + 1, s, order, names, parents, rest, children);
        }
        *s += &format!("{pad}}}\n");
    }
    for root in (0..nj).filter(|&j| parents[j].is_none()) {
        node(root, 0, &mut s, &mut order, names, parents, &rest, &kids);
    }
    s += &format!("MOTION\nFrames: {}\nFrame Time: {:.6}\n", poses.len(), 1.0 / fps);
    for p in poses {
        let mut line = Vec::with_capacity(3 + 3 * nj);
        for &j in &order {
            if parents[j].is_none() {
                // Offsets are 0 at the root: the position channels carry the pelvis position.
                let r = p.pose.root_translation_m;
                line.extend([r.x, r.y, r.z]);
            }
            let w = p.pose.joint_axis_angle.get(j).copied().unwrap_or_default();
            let (z, x, y) = euler_zxy(&Rotation3::from_scaled_axis(w));
            line.extend([z.to_degrees(), x.to_degrees(), y.to_degrees()]);
        }
        s += &line.iter().map(|v| format!("{v:.6}")).collect::<Vec<_>>().join(" ");
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_zxy_round_trips() {
        for w in [
            Vector3::new(0.3, -0.2, 0.7),
            Vector3::new(-1.0, 0.4, 0.1),
            Vector3::zeros(),
        ] {
            let r = Rotation3::from_scaled_axis(w);
            let (z, x, y) = euler_zxy(&r);
            let back = Rotation3::from_axis_angle(&Vector3::z_axis(), z)
                * Rotation3::from_axis_angle(&Vector3::x_axis(), x)
                * Rotation3::from_axis_angle(&Vector3::y_axis(), y);
            assert!((back.matrix() - r.matrix()).abs().max() < 1e-12, "{w}");
        }
    }

    #[test]
    fn resampling_is_uniform_and_hits_the_samples() {
        let p = |t: f64, x: f64| TimedPose {
            time_s: t,
            pose: BodyPose {
                root_translation_m: Vector3::new(x, 0.0, 0.0),
                joint_axis_angle: vec![Vector3::zeros(); 2],
            },
        };
        let r = resample(&[p(0.0, 0.0), p(0.3, 3.0), p(1.0, 10.0)], 10.0);
        assert_eq!(r.len(), 11);
        assert!((r[3].pose.root_translation_m.x - 3.0).abs() < 1e-9);
        assert!((r[10].time_s - 1.0).abs() < 1e-12);
    }

    #[test]
    fn resampling_keeps_the_last_frame_of_whole_frame_spans() {
        let p = |t: f64| TimedPose {
            time_s: t,
            pose: BodyPose {
                root_translation_m: Vector3::new(t, 0.0, 0.0),
                joint_axis_angle: vec![Vector3::zeros(); 2],
            },
        };
        for n in 1..100_usize {
            // Frame times as nanosecond timestamps give them (`Timestamp::as_secs_f64`).
            let t = |k: usize| ((k as f64 / 30.0 * 1e9).round() as i64) as f64 * 1e-9;
            let r = resample(&(0..=n).map(|k| p(t(k))).collect::<Vec<_>>(), 30.0);
            assert_eq!(r.len(), n + 1, "span of {n} frames");
            assert!((r[n].pose.root_translation_m.x - t(n)).abs() < 1e-9);
        }
    }
}
