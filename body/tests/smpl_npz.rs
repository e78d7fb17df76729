//! The SMPL-format loader against files generated here (same keys/dtypes as SMPL, reduced V).

#[path = "support/smpl_fixture.rs"]
mod smpl_fixture;

use aircap_body::joints::SMPL24_NAMES;
use aircap_body::{BodyError, BodyModel, BodyPose, MotionClip, Playback, Shape};
use nalgebra::Vector3;
use ndarray::{Array, Array1, Array2, Array3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use smpl_fixture::{NS, NV, NpzEntries, SmplFixture};

#[test]
fn generated_smpl_file_loads_and_poses() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("smpl_like.npz");
    SmplFixture::smpl_like(1, true).write(&path);
    let m = BodyModel::load_smpl_npz(&path).unwrap();
    assert_eq!(m.num_joints(), 24);
    assert_eq!(m.num_vertices(), NV);
    assert_eq!(m.num_shape(), NS);
    assert_eq!(m.faces().len(), NV - 2);
    assert!(m.is_smpl24() && m.has_pose_blend_shapes());
    assert_eq!(m.joint_names()[18], "L_Elbow");

    // Rest pose with the root placed at its rest joint reproduces the shaped template.
    let shape = Shape(vec![0.5, -1.0]);
    let rest = m.rest_joints(&shape);
    let mut pose = BodyPose::rest(24);
    pose.root_translation_m = rest[0];
    let posed = m.pose(&pose, &shape);
    for (a, b) in posed.vertices_m.iter().zip(m.shaped_vertices(&shape)) {
        assert!((a - b).norm() < 1e-9);
    }
    // A posed body moves, joints agree with the fast path, and stays finite.
    pose.joint_axis_angle[18] = Vector3::new(0.0, -1.2, 0.0);
    pose.joint_axis_angle[0] = Vector3::new(0.1, 0.2, 0.3);
    let posed = m.pose(&pose, &shape);
    let joints = m.joints(&pose, &shape);
    for (a, b) in posed.joints_m.iter().zip(&joints) {
        assert!((a - b).norm() < 1e-12);
    }
    assert!(posed.vertices_m.iter().all(|v| v.iter().all(|x| x.is_finite())));
    assert!(
        posed
            .vertices_m
            .iter()
            .zip(m.shaped_vertices(&shape))
            .any(|(a, b)| (a - b).norm() > 1e-3)
    );
}

#[test]
fn float32_and_missing_optional_keys_load() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("no_posedirs.npz");
    let mut a = SmplFixture::smpl_like(2, false).entries();
    a.remove("joint_names");
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let vt32 = Array2::from_shape_fn((NV, 3), |_| rng.random_range(-0.5f32..0.5));
    a.set("v_template", &vt32);
    a.write(&path);
    let m = BodyModel::load_smpl_npz(&path).unwrap();
    assert!(!m.has_pose_blend_shapes());
    assert_eq!(m.joint_names()[0], "Pelvis");
}

fn load_err(mutate: impl FnOnce(&mut NpzEntries)) -> BodyError {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.npz");
    let mut a = SmplFixture::smpl_like(4, true).entries();
    mutate(&mut a);
    a.write(&path);
    BodyModel::load_smpl_npz(&path).unwrap_err()
}

#[test]
fn malformed_files_name_the_key() {
    match load_err(|a| a.remove("J_regressor")) {
        BodyError::MissingKey { key, .. } => assert_eq!(key, "J_regressor"),
        e => panic!("unexpected {e}"),
    }
    match load_err(|a| a.set("weights", &Array2::<f64>::zeros((NV, 3)))) {
        BodyError::BadShape { key, found, .. } => {
            assert_eq!(key, "weights");
            assert_eq!(found, vec![NV, 3]);
        }
        e => panic!("unexpected {e}"),
    }
    match load_err(|a| a.set("shapedirs", &Array2::<f64>::zeros((NV, 3)))) {
        BodyError::BadShape { key, .. } => assert_eq!(key, "shapedirs"),
        e => panic!("unexpected {e}"),
    }
    match load_err(|a| a.set("f", &Array2::from_elem((2, 3), NV as i32 + 5))) {
        BodyError::BadValue { key, .. } => assert_eq!(key, "f"),
        e => panic!("unexpected {e}"),
    }
    match load_err(|a| a.set("v_template", &Array2::from_elem((NV, 3), f64::NAN))) {
        BodyError::BadValue { key, .. } => assert_eq!(key, "v_template"),
        e => panic!("unexpected {e}"),
    }
    let msg = load_err(|a| a.remove("kintree_table")).to_string();
    assert!(msg.contains("kintree_table"), "{msg}");
    // Not an npz at all.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("junk.npz");
    std::fs::write(&path, b"not a zip").unwrap();
    assert!(matches!(BodyModel::load_smpl_npz(&path), Err(BodyError::NotNpz { .. })));
    assert!(matches!(
        BodyModel::load_smpl_npz(&dir.path().join("absent.npz")),
        Err(BodyError::Io { .. })
    ));
}

#[test]
fn motion_clip_npz_round_trip_and_errors() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("walk.npz");
    let t = 5;
    let root = Array2::from_shape_fn((t, 3), |(i, k)| {
        if k == 2 {
            i as f64 * 0.1
        } else {
            0.9 * (k == 1) as u8 as f64
        }
    });
    let pose = Array3::from_shape_fn(
        (t, 24, 3),
        |(i, j, k)| if j == 18 && k == 1 { -0.1 * i as f64 } else { 0.0 },
    );
    let fps: Array1<f64> = Array::from_vec(vec![10.0]);
    let mut a = NpzEntries::default();
    a.set("fps", &fps);
    a.set("root_translation_m", &root);
    a.set("pose_axis_angle", &pose);
    a.set_strings("joint_names", &SMPL24_NAMES);
    a.write(&path);
    let clip = MotionClip::load_npz(&path).unwrap();
    assert_eq!(clip.name, "walk");
    assert_eq!(clip.frames.len(), t);
    assert!((clip.duration_s() - 0.4).abs() < 1e-12);
    let mid = clip.sample(0.25, Playback::Clamp);
    assert!((mid.root_translation_m.z - 0.25).abs() < 1e-12);
    assert!((mid.joint_axis_angle[18].y + 0.25).abs() < 1e-9);

    a.set("pose_axis_angle", &Array3::<f64>::zeros((t + 1, 24, 3)));
    a.write(&path);
    match MotionClip::load_npz(&path).unwrap_err() {
        BodyError::BadShape { key, .. } => assert_eq!(key, "pose_axis_angle"),
        e => panic!("unexpected {e}"),
    }
}
