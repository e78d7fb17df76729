//! Landmarks regressed from the model's mesh (`coco_regressor`, `coco_foot_regressor`): loading,
//! typed errors, the keypoint sources built from them, and how closely the rigid joint-frame
//! offset follows the skinned mesh — exactly on generated files (landmark vertices skinned to one
//! joint), within a measured bound on the prepared anny body (`models/cache`, required).

#[path = "support/smpl_fixture.rs"]
mod smpl_fixture;

use std::path::{Path, PathBuf};

use aircap_body::joints::{HEAD, L_ANKLE, L_FOOT, R_ANKLE, R_FOOT};
use aircap_body::keypoints::{KeypointLayout, KeypointSource};
use aircap_body::{BodyError, BodyModel, BodyPose, Shape};
use nalgebra::Vector3;
use ndarray::{Array2, Array3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use smpl_fixture::{COCO17, FOOT, NV, SmplFixture};

fn foot_names() -> Vec<&'static str> {
    FOOT.iter().map(|f| f.0).collect()
}

/// The generated model with both regressors and their names.
fn generated(dir: &Path) -> BodyModel {
    let path = dir.join("with_landmarks.npz");
    let mut e = SmplFixture::smpl_like(7, false)
        .with_coco_regressor()
        .with_foot_regressor()
        .entries();
    e.set_strings("coco_keypoint_names", COCO17);
    e.set_strings("coco_foot_keypoint_names", &foot_names());
    e.write(&path);
    BodyModel::load_smpl_npz(&path).unwrap()
}

/// Halpe-26 keypoint index → regressor name, for every keypoint the regressors cover.
fn halpe_regressed() -> Vec<(usize, &'static str)> {
    let mut v: Vec<(usize, &str)> = COCO17[..5].iter().copied().enumerate().collect();
    v.extend(foot_names().into_iter().enumerate().map(|(i, n)| (20 + i, n)));
    v
}

/// A seeded random pose: every local rotation uniform in [−a, a]³ rad (|ω| ≤ √3·a), the root
/// anywhere within a metre.
fn random_pose(rng: &mut ChaCha8Rng, a: f64) -> BodyPose {
    let mut pose = BodyPose::rest(24);
    pose.root_translation_m = Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0));
    for w in pose.joint_axis_angle.iter_mut() {
        *w = Vector3::from_fn(|_, _| rng.random_range(-a..a));
    }
    pose
}

/// Per landmark the largest distance (m) between the regressor applied to the LBS-posed mesh and
/// the rigid-offset keypoint, over `n` random poses at β = 0.
fn rigid_vs_lbs_m(m: &BodyModel, n: usize, a: f64) -> Vec<(&'static str, f64)> {
    let src = m.keypoint_sources(KeypointLayout::Halpe26);
    let shape = Shape::zeros(m.num_shape());
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut worst: Vec<(&str, f64)> = halpe_regressed().into_iter().map(|(_, n)| (n, 0.0)).collect();
    for _ in 0..n {
        let pose = random_pose(&mut rng, a);
        let posed = m.pose(&pose, &shape);
        let sk = m.skeleton(&pose, &shape);
        for ((i, name), w) in halpe_regressed().into_iter().zip(worst.iter_mut()) {
            let mesh = m.landmark_regressor(name).unwrap().apply(&posed.vertices_m);
            w.1 = w.1.max((mesh - src[i].position(&sk)).norm());
        }
    }
    worst
}

#[test]
fn generated_regressors_load_and_become_rigid_offsets_that_follow_the_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let m = generated(dir.path());
    assert_eq!(m.landmark_regressors().len(), 17 + 6);
    let rest_joints = m.rest_joints(&Shape::zeros(m.num_shape()));
    let template = m.shaped_vertices(&Shape::zeros(m.num_shape()));
    let src = m.keypoint_sources(KeypointLayout::Halpe26);
    let table = KeypointLayout::Halpe26.sources();
    let carriers = [
        HEAD, HEAD, HEAD, HEAD, HEAD, L_FOOT, R_FOOT, L_FOOT, R_FOOT, L_ANKLE, R_ANKLE,
    ];
    for ((i, name), carrier) in halpe_regressed().into_iter().zip(carriers) {
        let reg = m.landmark_regressor(name).unwrap();
        let expected = reg.apply(&template) - rest_joints[carrier];
        match src[i] {
            KeypointSource::Landmark { joint, offset_m } => {
                assert_eq!(joint, carrier, "{name}");
                assert!(
                    (offset_m - expected).norm() < 1e-12,
                    "{name}: {offset_m:?} vs {expected:?}"
                );
            }
            s => panic!("{name}: {s:?}"),
        }
        assert_ne!(src[i], table[i], "{name} should come from the mesh");
    }
    // Joints stay joints, uncovered marks (head top) keep the table.
    for (i, (a, b)) in src.iter().zip(&table).enumerate() {
        if matches!(b, KeypointSource::Joint(_)) || i == 17 {
            assert_eq!(a, b, "keypoint {i}");
        }
    }
    // Landmark vertices are skinned to the carrier only: rigid = LBS to rounding, any pose.
    for (name, err) in rigid_vs_lbs_m(&m, 10, 1.0) {
        assert!(err < 1e-9, "{name}: {err} m");
    }
    // Every layout gets the same length and carriers as its table.
    for layout in KeypointLayout::ALL {
        let s = m.keypoint_sources(layout);
        let t = layout.sources();
        assert_eq!(s.len(), t.len());
        assert!(s.iter().zip(&t).all(|(a, b)| a.joint() == b.joint()), "{layout:?}");
    }
}

#[test]
fn eye_corners_mouth_and_toe_tip_ride_on_their_regressed_neighbour() {
    let dir = tempfile::tempdir().unwrap();
    let m = generated(dir.path());
    let s = m.keypoint_sources(KeypointLayout::MediaPipe33);
    let t = KeypointLayout::MediaPipe33.sources();
    let off = |v: &[KeypointSource], i: usize| match v[i] {
        KeypointSource::Landmark { offset_m, .. } => offset_m,
        KeypointSource::Joint(_) => panic!("keypoint {i} is a joint"),
    };
    // (keypoint, its anchor): left eye inner/outer on left eye, right ones on right eye, the
    // mouth corners on the nose, the toe tips on the big toes (regressed here from Halpe/COCO).
    for (k, anchor) in [(1, 2), (3, 2), (4, 5), (6, 5), (9, 0), (10, 0)] {
        let d_model = off(&s, k) - off(&s, anchor);
        let d_table = off(&t, k) - off(&t, anchor);
        assert!((d_model - d_table).norm() < 1e-12, "keypoint {k}");
        assert_ne!(s[k], t[k]);
    }
    let h = m.keypoint_sources(KeypointLayout::Halpe26);
    let halpe_big_toe = |left: bool| off(&h, if left { 20 } else { 21 });
    let table_toe_delta = off(&t, 31) - off(&KeypointLayout::Halpe26.sources(), 20);
    assert!((off(&s, 31) - halpe_big_toe(true) - table_toe_delta).norm() < 1e-12);
    // Hands have no regressor: table offsets.
    for k in 17..23 {
        assert_eq!(s[k], t[k]);
    }
}

#[test]
fn models_without_regressors_keep_the_table_offsets() {
    let default = BodyModel::embedded_default();
    assert!(default.landmark_regressors().is_empty());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("plain.npz");
    SmplFixture::smpl_like(8, true).write(&path);
    let plain = BodyModel::load_smpl_npz(&path).unwrap();
    assert!(plain.landmark_regressors().is_empty());
    for m in [&default, &plain] {
        for layout in KeypointLayout::ALL {
            assert_eq!(m.keypoint_sources(layout), layout.sources(), "{} {layout:?}", m.name());
            assert!(m.keypoint_shape_basis(layout).iter().all(Option::is_none));
        }
    }
}

#[test]
fn coco_regressor_without_names_is_read_in_coco17_order() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("coco_only.npz");
    let fixture = SmplFixture::smpl_like(9, false).with_coco_regressor();
    fixture.write(&path);
    let m = BodyModel::load_smpl_npz(&path).unwrap();
    let names: Vec<&str> = m.landmark_regressors().iter().map(|r| r.name.as_str()).collect();
    assert_eq!(names, COCO17);
    // Row 1 (left_eye) averages its three vertices with the fixture's weights.
    let row = m.landmark_regressor("left_eye").unwrap();
    assert_eq!(row.weights.len(), 3);
    assert!((row.weights.iter().map(|w| w.1).sum::<f64>() - 1.0).abs() < 1e-12);
}

fn load_err(mutate: impl FnOnce(&mut SmplFixture), names: &[(&str, Vec<&str>)]) -> BodyError {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.npz");
    let mut f = SmplFixture::smpl_like(10, false)
        .with_coco_regressor()
        .with_foot_regressor();
    mutate(&mut f);
    let mut e = f.entries();
    for (key, items) in names {
        e.set_strings(key, items);
    }
    e.write(&path);
    BodyModel::load_smpl_npz(&path).unwrap_err()
}

#[test]
fn malformed_regressors_name_the_key() {
    let foot = || ("coco_foot_keypoint_names", foot_names());
    match load_err(
        |f| f.set_regressor("coco_regressor", Array2::<f64>::zeros((17, NV + 1)).into_dyn()),
        &[foot()],
    ) {
        BodyError::BadShape { key, found, .. } => {
            assert_eq!(key, "coco_regressor");
            assert_eq!(found, vec![17, NV + 1]);
        }
        e => panic!("unexpected {e}"),
    }
    match load_err(
        |f| f.set_regressor("coco_foot_regressor", Array3::<f64>::zeros((6, NV, 1)).into_dyn()),
        &[foot()],
    ) {
        BodyError::BadShape { key, .. } => assert_eq!(key, "coco_foot_regressor"),
        e => panic!("unexpected {e}"),
    }
    match load_err(
        |f| f.set_regressor("coco_regressor", Array2::from_elem((17, NV), f64::NAN).into_dyn()),
        &[foot()],
    ) {
        BodyError::BadValue { key, .. } => assert_eq!(key, "coco_regressor"),
        e => panic!("unexpected {e}"),
    }
    // A row that is not an average (sums to 0.5) would not move with the body.
    match load_err(
        |f| {
            f.set_regressor(
                "coco_regressor",
                Array2::from_elem((17, NV), 0.5 / NV as f64).into_dyn(),
            )
        },
        &[foot()],
    ) {
        BodyError::BadValue { key, reason, .. } => {
            assert_eq!(key, "coco_regressor");
            assert!(reason.contains("row 0"), "{reason}");
        }
        e => panic!("unexpected {e}"),
    }
    // The foot rows have no standard order: their names are required.
    match load_err(|_| {}, &[]) {
        BodyError::MissingKey { key, .. } => assert_eq!(key, "coco_foot_keypoint_names"),
        e => panic!("unexpected {e}"),
    }
    match load_err(|_| {}, &[foot(), ("coco_keypoint_names", COCO17[..16].to_vec())]) {
        BodyError::BadShape { key, found, .. } => {
            assert_eq!(key, "coco_keypoint_names");
            assert_eq!(found, vec![16]);
        }
        e => panic!("unexpected {e}"),
    }
    let mut dup = foot_names();
    dup[1] = "left_big_toe";
    match load_err(|_| {}, &[("coco_foot_keypoint_names", dup)]) {
        BodyError::BadValue { key, .. } => assert_eq!(key, "coco_foot_keypoint_names"),
        e => panic!("unexpected {e}"),
    }
}

/// The prepared anny files. `scripts/setup.sh` (the test command's set-up) prepares both; a
/// missing one fails the test instead of looping over nothing.
fn prepared_anny() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/cache/body");
    let files: Vec<PathBuf> = ["anny_smpl_layout.npz", "anny_smpl_layout_lowres.npz"]
        .iter()
        .map(|f| dir.join(f))
        .collect();
    for p in &files {
        assert!(
            p.is_file(),
            "{} is missing: run scripts/prepare-models.sh (scripts/setup.sh runs it) to prepare the anny body",
            p.display()
        );
    }
    files
}

/// The real anny mesh: face offsets are anatomically plausible, and the rigid offsets follow the
/// skinned mesh. Bound: 1 cm at local rotations uniform in [−0.5, 0.5]³ rad on every joint
/// (|ω| up to 0.87 rad; neck/head/ankle ranges of real motion), 40 poses.
#[test]
fn prepared_anny_landmarks_are_plausible_and_follow_the_skinned_mesh() {
    for path in prepared_anny() {
        let m = BodyModel::load_smpl_npz(&path).unwrap();
        let file = m.name().to_string();
        assert!(m.landmark_regressor("nose").is_some() && m.landmark_regressor("left_heel").is_some());
        let s = m.keypoint_sources(KeypointLayout::Halpe26);
        let off = |i: usize| match s[i] {
            KeypointSource::Landmark { offset_m, .. } => offset_m,
            KeypointSource::Joint(_) => panic!("{file}: keypoint {i} is a joint"),
        };
        let (nose, le, re, lear, rear) = (off(0), off(1), off(2), off(3), off(4));
        println!("{file}: offsets (m, head frame) nose {nose:?} eyes {le:?} {re:?} ears {lear:?} {rear:?}");
        // Nose in front of the head joint (facing +z) and on the midline.
        assert!(nose.z > 0.05 && nose.x.abs() < 0.01, "{file}: nose {nose:?}");
        // Eyes: left on +x, mirror images about the midline within 1 cm.
        assert!(le.x > 0.01 && re.x < -0.01, "{file}: eyes {le:?} {re:?}");
        let mirrored = Vector3::new(-re.x, re.y, re.z);
        assert!((le - mirrored).norm() < 0.01, "{file}: eyes {le:?} {re:?}");
        assert!(le.z > 0.0 && le.y > nose.y, "{file}: eyes above and in front: {le:?}");
        // Ears wider than the eyes and behind them.
        assert!(lear.x - rear.x > le.x - re.x, "{file}: ears {lear:?} {rear:?}");
        assert!(lear.z < le.z && rear.z < re.z, "{file}: ears behind the eyes");
        // Feet: big toe in front of the heel, heel behind (−z) and below the ankle.
        for (toe, heel, name) in [(20, 24, "left"), (21, 25, "right")] {
            let (t, h) = (off(toe), off(heel));
            println!("{file}: {name} big toe (foot frame) {t:?} heel (ankle frame) {h:?}");
            assert!(
                t.z > 0.0 && h.z < 0.0 && h.y < 0.0,
                "{file}: {name} toe {t:?} heel {h:?}"
            );
        }
        assert_eq!(s[20].joint(), L_FOOT);
        assert_eq!(s[25].joint(), R_ANKLE);

        let errs = rigid_vs_lbs_m(&m, 40, 0.5);
        println!("{file}: rigid offset vs LBS mesh landmark, max over 40 poses (m): {errs:?}");
        for (name, err) in &errs {
            // Measured (Dec 2026, both files): face and toes ≤ 0.04 mm (their vertices are
            // skinned to the head/foot alone), heels ≤ 2.5 mm (~10 % knee weight on them).
            let bound_m = if name.ends_with("heel") { 0.005 } else { 0.001 };
            assert!(*err < bound_m, "{file}: {name} {err} m (bound {bound_m} m)");
        }
        // Not asserted (the offsets are taken at β = 0): how far a shaped body's mesh landmark
        // moves from the β = 0 offset, β ~ N(0, 1) per component.
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut worst_m: Vec<(&str, f64)> = halpe_regressed().into_iter().map(|(_, n)| (n, 0.0)).collect();
        for _ in 0..10 {
            let shape = Shape((0..m.num_shape()).map(|_| rng.random_range(-1.5..1.5)).collect());
            let rest = m.rest_joints(&shape);
            let verts = m.shaped_vertices(&shape);
            for ((i, name), w) in halpe_regressed().into_iter().zip(worst_m.iter_mut()) {
                let mesh = m.landmark_regressor(name).unwrap().apply(&verts);
                let rigid = rest[s[i].joint()] + off(i);
                w.1 = w.1.max((mesh - rigid).norm());
            }
        }
        println!("{file}: β uniform in [-1.5, 1.5]^S, worst mesh landmark vs β = 0 offset (m): {worst_m:?}");
    }
}

/// Per landmark the largest distance (m) between the regressor applied to the LBS-posed mesh of
/// `shape` and the keypoint `sources` put there, over `n` random poses (`a` as in
/// [`rigid_vs_lbs_m`]; `a = 0` is the rest pose alone).
fn sources_vs_mesh_m(
    m: &BodyModel,
    src: &[KeypointSource],
    shape: &Shape,
    n: usize,
    a: f64,
) -> Vec<(&'static str, f64)> {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let mut worst: Vec<(&str, f64)> = halpe_regressed().into_iter().map(|(_, n)| (n, 0.0)).collect();
    for _ in 0..n {
        let pose = if a > 0.0 {
            random_pose(&mut rng, a)
        } else {
            BodyPose::rest(24)
        };
        let posed = m.pose(&pose, shape);
        let sk = m.skeleton(&pose, shape);
        for ((i, name), w) in halpe_regressed().into_iter().zip(worst.iter_mut()) {
            let mesh = m.landmark_regressor(name).unwrap().apply(&posed.vertices_m);
            w.1 = w.1.max((mesh - src[i].position(&sk)).norm());
        }
    }
    worst
}

/// Issue 12: landmark offsets that follow β. On the prepared anny body, at β ≠ 0 the shape-aware
/// sources (`keypoint_sources_at`) put every regressed landmark on the shaped mesh: exactly at the
/// rest pose (offsets are linear in β; 1e-9 m allows rounding), and under pose within the bounds
/// the β = 0 test measured for pose alone (1 mm face/toes, 5 mm heels). The β = 0 sources on the
/// same bodies must miss by more than 5 mm somewhere (measured up to ≈ 2 cm), so the test tells
/// the two apart. At β = 0 both constructions agree exactly.
#[test]
fn prepared_anny_landmarks_follow_the_shaped_mesh() {
    for path in prepared_anny() {
        let m = BodyModel::load_smpl_npz(&path).unwrap();
        let file = m.name().to_string();
        let zero = Shape::zeros(m.num_shape());
        assert_eq!(
            m.keypoint_sources_at(KeypointLayout::Halpe26, &zero),
            m.keypoint_sources(KeypointLayout::Halpe26),
            "{file}: β = 0"
        );
        let fixed = m.keypoint_sources(KeypointLayout::Halpe26);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut fixed_worst_m = 0.0_f64;
        for k in 0..6 {
            let shape = Shape((0..m.num_shape()).map(|_| rng.random_range(-1.5..1.5)).collect());
            let shaped = m.keypoint_sources_at(KeypointLayout::Halpe26, &shape);
            let rest = sources_vs_mesh_m(&m, &shaped, &shape, 1, 0.0);
            for (name, err) in &rest {
                assert!(
                    *err < 1e-9,
                    "{file} shape {k}: {name} at rest {err} m from the shaped mesh"
                );
            }
            let posed = sources_vs_mesh_m(&m, &shaped, &shape, 10, 0.5);
            for (name, err) in &posed {
                let bound_m = if name.ends_with("heel") { 0.005 } else { 0.001 };
                assert!(
                    *err < bound_m,
                    "{file} shape {k}: {name} posed {err} m (bound {bound_m} m)"
                );
            }
            let old = sources_vs_mesh_m(&m, &fixed, &shape, 1, 0.0);
            fixed_worst_m = old.iter().fold(fixed_worst_m, |a, (_, e)| a.max(*e));
            println!("{file} shape {k}: shaped sources posed worst {posed:?}; β = 0 sources at rest {old:?}");
        }
        assert!(
            fixed_worst_m > 0.005,
            "{file}: β = 0 offsets miss the shaped mesh by only {fixed_worst_m} m: the test would not tell them apart"
        );
    }
}

/// The landmarks' shape basis (what a free-β fit differentiates): `o(β) = o(0) + D·β` equals the
/// offsets taken on the shaped rest mesh, for every layout, on both prepared anny files; `None`
/// exactly where the source is not mesh-regressed.
#[test]
fn prepared_anny_landmark_shape_basis_is_the_offsets_derivative() {
    for path in prepared_anny() {
        let m = BodyModel::load_smpl_npz(&path).unwrap();
        let file = m.name().to_string();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for layout in KeypointLayout::ALL {
            let basis = m.keypoint_shape_basis(layout);
            let zero = m.keypoint_sources(layout);
            assert_eq!(basis.len(), zero.len());
            assert!(
                basis.iter().any(Option::is_some),
                "{file} {layout:?}: no regressed landmark"
            );
            for _ in 0..4 {
                let shape = Shape((0..m.num_shape()).map(|_| rng.random_range(-1.5..1.5)).collect());
                let b = nalgebra::DVector::from_column_slice(&shape.0);
                let shaped = m.keypoint_sources_at(layout, &shape);
                for (k, ((z, s), d)) in zero.iter().zip(&shaped).zip(&basis).enumerate() {
                    match (z, s, d) {
                        (
                            KeypointSource::Landmark { offset_m: oz, .. },
                            KeypointSource::Landmark { offset_m: os, .. },
                            Some(d),
                        ) => {
                            let err = (oz + d * &b - os).norm();
                            assert!(err < 1e-12, "{file} {layout:?} keypoint {k}: {err} m");
                        }
                        (_, _, None) => assert_eq!(z, s, "{file} {layout:?} keypoint {k} moved with β"),
                        _ => panic!("{file} {layout:?} keypoint {k}: a basis on a joint keypoint"),
                    }
                }
            }
        }
    }
}
