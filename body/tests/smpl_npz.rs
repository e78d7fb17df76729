//! The SMPL-format loader against files generated here (same keys/dtypes as SMPL, reduced V).

use std::io::Write;
use std::path::Path;

use aircap_body::joints::{SMPL24_NAMES, SMPL24_PARENTS};
use aircap_body::{BodyError, BodyModel, BodyPose, MotionClip, Playback, Shape};
use nalgebra::Vector3;
use ndarray::{Array, Array1, Array2, Array3};
use ndarray_npy::WriteNpyExt;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const NV: usize = 300;
const NJ: usize = 24;
const NS: usize = 10;

fn npy<T: WriteNpyExt>(a: &T) -> Vec<u8> {
    let mut out = Vec::new();
    a.write_npy(&mut out).unwrap();
    out
}

/// A `<U12` 1-D numpy string array.
fn npy_strings(items: &[&str]) -> Vec<u8> {
    let mut h = format!(
        "{{'descr': '<U12', 'fortran_order': False, 'shape': ({},), }}",
        items.len()
    );
    while (10 + h.len() + 1) % 64 != 0 {
        h.push(' ');
    }
    h.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(h.len() as u16).to_le_bytes());
    out.extend_from_slice(h.as_bytes());
    for s in items {
        let mut c: Vec<u32> = s.chars().map(|c| c as u32).collect();
        c.resize(12, 0);
        for x in c {
            out.extend_from_slice(&x.to_le_bytes());
        }
    }
    out
}

struct Arrays {
    entries: Vec<(String, Vec<u8>)>,
}

impl Arrays {
    fn smpl_like(seed: u64, with_posedirs: bool) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let v_template = Array2::from_shape_fn((NV, 3), |_| rng.random_range(-0.5..0.5));
        let f = Array2::from_shape_fn((NV - 2, 3), |(i, k)| (i + k) as u32);
        let shapedirs = Array3::from_shape_fn((NV, 3, NS), |_| rng.random_range(-0.01..0.01));
        let posedirs = Array3::from_shape_fn((NV, 3, 9 * (NJ - 1)), |_| rng.random_range(-0.001..0.001));
        // Each joint regressed from a few vertices, rows summing to 1 (like SMPL's).
        let mut jreg = Array2::<f64>::zeros((NJ, NV));
        for j in 0..NJ {
            for k in 0..4 {
                jreg[[j, (j * 7 + k * 3) % NV]] = 0.25;
            }
        }
        let mut weights = Array2::<f64>::zeros((NV, NJ));
        for v in 0..NV {
            weights[[v, v % NJ]] = 0.7;
            weights[[v, (v + 1) % NJ]] = 0.3;
        }
        let mut kintree = Array2::<i64>::zeros((2, NJ));
        for j in 0..NJ {
            kintree[[0, j]] = SMPL24_PARENTS[j].map(|p| p as i64).unwrap_or(4294967295);
            kintree[[1, j]] = j as i64;
        }
        let mut entries = vec![
            ("v_template".to_string(), npy(&v_template)),
            ("f".to_string(), npy(&f)),
            ("shapedirs".to_string(), npy(&shapedirs)),
            ("J_regressor".to_string(), npy(&jreg)),
            ("weights".to_string(), npy(&weights.mapv(|x| x as f32))),
            ("kintree_table".to_string(), npy(&kintree)),
            ("joint_names".to_string(), npy_strings(&SMPL24_NAMES)),
        ];
        if with_posedirs {
            entries.push(("posedirs".to_string(), npy(&posedirs)));
        }
        Arrays { entries }
    }

    fn set(&mut self, key: &str, bytes: Vec<u8>) {
        self.entries.retain(|(k, _)| k != key);
        self.entries.push((key.to_string(), bytes));
    }

    fn remove(&mut self, key: &str) {
        self.entries.retain(|(k, _)| k != key);
    }

    fn write(&self, path: &Path) {
        let file = std::fs::File::create(path).unwrap();
        let mut zip = zip::ZipWriter::new(file);
        let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
        for (k, bytes) in &self.entries {
            zip.start_file(format!("{k}.npy"), opts).unwrap();
            zip.write_all(bytes).unwrap();
        }
        zip.finish().unwrap();
    }
}

#[test]
fn generated_smpl_file_loads_and_poses() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("smpl_like.npz");
    Arrays::smpl_like(1, true).write(&path);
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
    let mut a = Arrays::smpl_like(2, false);
    a.remove("joint_names");
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let vt32 = Array2::from_shape_fn((NV, 3), |_| rng.random_range(-0.5f32..0.5));
    a.set("v_template", npy(&vt32));
    a.write(&path);
    let m = BodyModel::load_smpl_npz(&path).unwrap();
    assert!(!m.has_pose_blend_shapes());
    assert_eq!(m.joint_names()[0], "Pelvis");
}

fn load_err(mutate: impl FnOnce(&mut Arrays)) -> BodyError {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.npz");
    let mut a = Arrays::smpl_like(4, true);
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
    match load_err(|a| a.set("weights", npy(&Array2::<f64>::zeros((NV, 3))))) {
        BodyError::BadShape { key, found, .. } => {
            assert_eq!(key, "weights");
            assert_eq!(found, vec![NV, 3]);
        }
        e => panic!("unexpected {e}"),
    }
    match load_err(|a| a.set("shapedirs", npy(&Array2::<f64>::zeros((NV, 3))))) {
        BodyError::BadShape { key, .. } => assert_eq!(key, "shapedirs"),
        e => panic!("unexpected {e}"),
    }
    match load_err(|a| a.set("f", npy(&Array2::from_elem((2, 3), NV as i32 + 5)))) {
        BodyError::BadValue { key, .. } => assert_eq!(key, "f"),
        e => panic!("unexpected {e}"),
    }
    match load_err(|a| a.set("v_template", npy(&Array2::from_elem((NV, 3), f64::NAN)))) {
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
    let mut a = Arrays { entries: vec![] };
    a.set("fps", npy(&fps));
    a.set("root_translation_m", npy(&root));
    a.set("pose_axis_angle", npy(&pose));
    a.set("joint_names", npy_strings(&SMPL24_NAMES));
    a.write(&path);
    let clip = MotionClip::load_npz(&path).unwrap();
    assert_eq!(clip.name, "walk");
    assert_eq!(clip.frames.len(), t);
    assert!((clip.duration_s() - 0.4).abs() < 1e-12);
    let mid = clip.sample(0.25, Playback::Clamp);
    assert!((mid.root_translation_m.z - 0.25).abs() < 1e-12);
    assert!((mid.joint_axis_angle[18].y + 0.25).abs() < 1e-9);

    a.set("pose_axis_angle", npy(&Array3::<f64>::zeros((t + 1, 24, 3))));
    a.write(&path);
    match MotionClip::load_npz(&path).unwrap_err() {
        BodyError::BadShape { key, .. } => assert_eq!(key, "pose_axis_angle"),
        e => panic!("unexpected {e}"),
    }
}
