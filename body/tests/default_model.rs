//! The embedded default body: skinning, kinematics by hand, mesh sanity, shape, motion.

use std::collections::HashMap;
use std::f64::consts::FRAC_PI_2;

use aircap_body::frames::enu_from_body_model;
use aircap_body::joints::*;
use aircap_body::keypoints::KeypointLayout;
use aircap_body::{BodyModel, BodyPart, BodyPose, MotionClip, Playback, Shape};
use nalgebra::Vector3;

fn rest_pose_at_root(m: &BodyModel, shape: &Shape) -> BodyPose {
    let mut p = BodyPose::rest(24);
    p.root_translation_m = m.rest_joints(shape)[0];
    p
}

#[test]
fn rest_pose_returns_the_template() {
    let m = BodyModel::embedded_default();
    for shape in [
        Shape::zeros(10),
        Shape(vec![1.0, -0.5, 0.3, 0.0, 2.0, 0.0, 0.0, 0.0, -1.0, 0.5]),
    ] {
        let posed = m.pose(&rest_pose_at_root(&m, &shape), &shape);
        for (a, b) in posed.vertices_m.iter().zip(m.shaped_vertices(&shape)) {
            assert!((a - b).norm() < 1e-12);
        }
        for (a, b) in posed.joints_m.iter().zip(m.rest_joints(&shape)) {
            assert!((a - b).norm() < 1e-12);
        }
    }
}

#[test]
fn elbow_at_ninety_degrees_by_hand() {
    let m = BodyModel::embedded_default();
    let shape = Shape::zeros(10);
    let rest = m.rest_joints(&shape);
    let mut pose = rest_pose_at_root(&m, &shape);
    // Left arm points along +x in the T-pose; −90° about y turns the forearm to +z (forward).
    pose.joint_axis_angle[L_ELBOW] = Vector3::new(0.0, -FRAC_PI_2, 0.0);
    let j = m.joints(&pose, &shape);
    let forearm = rest[L_WRIST] - rest[L_ELBOW];
    let expected = rest[L_ELBOW] + Vector3::new(-forearm.z, forearm.y, forearm.x);
    assert!(
        (j[L_WRIST] - expected).norm() < 1e-12,
        "{:?} vs {expected:?}",
        j[L_WRIST]
    );
    assert!((j[L_ELBOW] - rest[L_ELBOW]).norm() < 1e-12);
    assert!((j[R_WRIST] - rest[R_WRIST]).norm() < 1e-12);
    // Global orientation 90° about y turns the body to face +x; the pelvis stays put.
    let mut turned = rest_pose_at_root(&m, &shape);
    turned.joint_axis_angle[PELVIS] = Vector3::new(0.0, FRAC_PI_2, 0.0);
    turned.root_translation_m = Vector3::new(1.0, 2.0, 3.0);
    let j = m.joints(&turned, &shape);
    assert!((j[PELVIS] - Vector3::new(1.0, 2.0, 3.0)).norm() < 1e-12);
    let d = rest[HEAD] - rest[PELVIS];
    let expected = Vector3::new(1.0, 2.0, 3.0) + Vector3::new(d.z, d.y, -d.x);
    assert!((j[HEAD] - expected).norm() < 1e-12);
}

#[test]
fn mesh_is_closed_skinned_and_covered() {
    let m = BodyModel::embedded_default();
    let nv = m.num_vertices();
    assert!((2000..8000).contains(&nv), "{nv} vertices");
    // Every edge of a closed surface is shared by exactly two faces, traversed in opposite directions.
    let mut edges: HashMap<(u32, u32), i32> = HashMap::new();
    for f in m.faces() {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            assert!((a as usize) < nv && a != b);
            *edges.entry((a.min(b), a.max(b))).or_default() += if a < b { 1 } else { -1 };
        }
    }
    assert!(
        edges.values().all(|&c| c == 0),
        "mesh not closed / inconsistently oriented"
    );
    let parts: std::collections::HashSet<BodyPart> = (0..nv).map(|v| m.vertex_part(v)).collect();
    assert_eq!(parts.len(), 5, "{parts:?}");
    // Standing on the floor at β = 0.
    let shape = Shape::zeros(10);
    let min_y = m
        .shaped_vertices(&shape)
        .iter()
        .map(|v| v.y)
        .fold(f64::INFINITY, f64::min);
    assert!(min_y.abs() < 0.03, "lowest vertex at {min_y}");
    let top = m
        .shaped_vertices(&shape)
        .iter()
        .map(|v| v.y)
        .fold(f64::NEG_INFINITY, f64::max);
    assert!((1.6..1.9).contains(&top), "height {top}");
}

#[test]
fn shape_components_change_lengths_and_girth() {
    let m = BodyModel::embedded_default();
    let base = m.rest_joints(&Shape::zeros(10));
    let tall = m.rest_joints(&Shape(vec![2.0]));
    let leg = |j: &[Vector3<f64>]| (j[L_HIP] - j[L_ANKLE]).norm();
    let arm = |j: &[Vector3<f64>]| (j[L_SHOULDER] - j[L_WRIST]).norm();
    assert!(leg(&tall) > leg(&base) * 1.05);
    let long_arms = m.rest_joints(&Shape(vec![0.0, 0.0, 0.0, 2.0]));
    assert!(arm(&long_arms) > arm(&base) * 1.05);
    assert!((leg(&long_arms) - leg(&base)).abs() < 1e-9);
    // Girth moves vertices but not joints.
    let girth = Shape(vec![0.0, 2.0]);
    let moved = m
        .shaped_vertices(&girth)
        .iter()
        .zip(m.shaped_vertices(&Shape::zeros(10)))
        .filter(|(a, b)| (*a - *b).norm() > 1e-3)
        .count();
    assert!(moved > m.num_vertices() / 2);
    for (a, b) in m.rest_joints(&girth).iter().zip(&base) {
        assert!((a - b).norm() < 1e-12);
    }
}

#[test]
fn procedural_walk_moves_forward_and_keeps_feet_near_the_floor() {
    let m = BodyModel::embedded_default();
    let shape = Shape::zeros(10);
    let clip = MotionClip::procedural_walk(1.4);
    assert!(clip.duration_s() > 1.0);
    let mut min_foot = f64::INFINITY;
    let mut max_foot = f64::NEG_INFINITY;
    for i in 0..40 {
        let p = clip.sample(i as f64 * 0.05, Playback::LoopAdvancing);
        let j = m.joints(&p, &shape);
        let foot = j[L_ANKLE].y.min(j[R_ANKLE].y);
        min_foot = min_foot.min(foot);
        max_foot = max_foot.max(foot);
        // Hands hang below the shoulders.
        assert!(j[L_WRIST].y < j[L_SHOULDER].y - 0.3);
    }
    assert!(min_foot > 0.0 && max_foot < 0.25, "ankles {min_foot}..{max_foot}");
    let p0 = clip.sample(0.0, Playback::LoopAdvancing).root_translation_m;
    let p4 = clip.sample(4.0, Playback::LoopAdvancing).root_translation_m;
    assert!(((p4.z - p0.z) - 5.6).abs() < 0.2, "{}", p4.z - p0.z);
    for c in MotionClip::procedural_all() {
        assert!(
            c.frames.len() > 10 && c.frames.iter().all(|f| f.joint_axis_angle.len() == 24),
            "{}",
            c.name
        );
    }
}

#[test]
fn keypoints_land_on_the_body_and_world_frame_is_consistent() {
    let m = BodyModel::embedded_default();
    let shape = Shape::zeros(10);
    let pose = rest_pose_at_root(&m, &shape);
    let sk = m.skeleton(&pose, &shape);
    let coco = KeypointLayout::Coco17.sources();
    let nose = coco[0].position(&sk);
    assert!(nose.z > sk.joints_m[HEAD].z && nose.y > sk.joints_m[NECK].y);
    // Facing +z in the body frame = facing north in ENU.
    let fwd = enu_from_body_model() * (nose - sk.joints_m[HEAD]);
    assert!(fwd.y > 0.05);
    let left = enu_from_body_model() * (sk.joints_m[L_SHOULDER] - sk.joints_m[R_SHOULDER]);
    assert!(left.x < -0.2, "a north-facing person's left is west");
}
