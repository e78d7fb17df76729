//! Analytic derivatives of the fitting core against finite differences.

#[path = "../../body/tests/support/smpl_fixture.rs"]
mod smpl_fixture;

use aircap_body::keypoints::KeypointLayout;
use aircap_body::{BodyModel, BodyPose, Shape};
use aircap_groundstation::fit::kinematics::Kinematics;
use aircap_groundstation::fit::objective::FrameProblem;
use aircap_groundstation::fit::prior::GaussianPosePrior;
use aircap_groundstation::fit::synthetic::{SyntheticConfig, generate};
use aircap_groundstation::fit::{FitConfig, FrameFitter, Layout, Solver};
use nalgebra::Vector3;

fn test_pose() -> (BodyPose, Shape) {
    let mut pose = BodyPose::rest(24);
    pose.root_translation_m = Vector3::new(0.3, 0.9, -1.0);
    for j in 0..24 {
        let f = j as f64;
        pose.joint_axis_angle[j] = Vector3::new(0.3 * (f * 0.7).sin(), 0.2 * (f * 1.3).cos(), -0.25 * (f * 0.4).sin());
    }
    (pose, Shape((0..10).map(|k| 0.3 * (k as f64 - 4.0)).collect()))
}

#[test]
fn keypoint_jacobians_match_finite_differences() {
    check_keypoint_jacobians(&BodyModel::embedded_default());
}

/// A small generated SMPL-format model with a `coco_regressor` (face landmarks from its mesh):
/// the model-aware keypoint sources the fit uses are exact too.
#[test]
fn keypoint_jacobians_match_finite_differences_with_mesh_landmarks() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("smpl_like_coco.npz");
    smpl_fixture::SmplFixture::smpl_like(3, true)
        .with_coco_regressor()
        .write(&path);
    let m = BodyModel::load_smpl_npz(&path).unwrap();
    assert!(m.landmark_regressor("nose").is_some());
    // The case must exercise the mesh path: the face keypoints differ from the table's.
    let coco = m.keypoint_sources(KeypointLayout::Coco17);
    assert!((0..5).all(|i| coco[i] != KeypointLayout::Coco17.sources()[i]));
    check_keypoint_jacobians(&m);
}

/// The prepared anny body (mesh-regressed face and feet). `scripts/setup.sh` (the test command's
/// set-up) prepares it; a missing file fails the test instead of passing without checking.
#[test]
fn keypoint_jacobians_match_finite_differences_on_prepared_anny() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/cache/body/anny_smpl_layout_lowres.npz");
    assert!(
        path.is_file(),
        "{} is missing: run scripts/prepare-models.sh (scripts/setup.sh runs it) to prepare the anny body",
        path.display()
    );
    let m = BodyModel::load_smpl_npz(&path).unwrap();
    assert!(m.landmark_regressor("left_heel").is_some());
    check_keypoint_jacobians(&m);
}

fn check_keypoint_jacobians(m: &BodyModel) {
    let (pose, shape) = test_pose();
    let kin = Kinematics::new(m, &pose, &shape);
    let h = 1e-6;
    for layout in KeypointLayout::ALL {
        for src in m.keypoint_sources(layout) {
            let pj = kin.point_jacobian(&src);
            assert!((pj.position_enu_m - kin.position(&src)).norm() < 1e-12);
            for j in 0..24 {
                for a in 0..3 {
                    let mut pp = pose.clone();
                    let mut pm = pose.clone();
                    pp.joint_axis_angle[j][a] += h;
                    pm.joint_axis_angle[j][a] -= h;
                    let num = (Kinematics::new(m, &pp, &shape).position(&src)
                        - Kinematics::new(m, &pm, &shape).position(&src))
                        / (2.0 * h);
                    let ana = pj
                        .d_pose
                        .iter()
                        .find(|(jj, _)| *jj == j)
                        .map(|(_, d)| d.column(a).into_owned())
                        .unwrap_or_else(Vector3::zeros);
                    assert!(
                        (num - ana).norm() < 1e-6,
                        "{layout:?} {src:?} joint {j} axis {a}: {num:?} vs {ana:?}"
                    );
                }
            }
            for k in 0..10 {
                let mut sp = shape.clone();
                let mut sm = shape.clone();
                sp.0[k] += h;
                sm.0[k] -= h;
                let num = (Kinematics::new(m, &pose, &sp).position(&src)
                    - Kinematics::new(m, &pose, &sm).position(&src))
                    / (2.0 * h);
                assert!((num - pj.d_shape.column(k)).norm() < 1e-6, "shape {k}");
            }
            for a in 0..3 {
                let mut pp = pose.clone();
                pp.root_translation_m[a] += h;
                let num = (Kinematics::new(m, &pp, &shape).position(&src) - pj.position_enu_m) / h;
                assert!((num - pj.d_root.column(a)).norm() < 1e-6);
            }
        }
    }
}

#[test]
fn objective_gradient_matches_finite_differences() {
    let m = BodyModel::embedded_default();
    let prior = GaussianPosePrior::default_procedural();
    let seq = generate(
        &m,
        &SyntheticConfig {
            num_frames: 1,
            ..Default::default()
        },
    );
    let cfg = FitConfig::default();
    let fitter = FrameFitter::new(&m, &prior, cfg.clone(), 3, Solver::LevenbergMarquardt);
    let layout: Layout = fitter.layout;
    let mut state = fitter.cold_start(&seq.frames[0]).expect("triangulable");
    // Off the optimum, with camera corrections and shape non-zero, limits active.
    state.shape = Shape((0..10).map(|k| 0.1 * k as f64).collect());
    state.cameras[1].rotation_rad = Vector3::new(0.01, -0.02, 0.015);
    state.cameras[2].translation_m = Vector3::new(0.2, -0.1, 0.3);
    state.pose.joint_axis_angle[4].x = -0.3;
    let mut problem = FrameProblem::new(&m, &seq.frames[0], &cfg, &prior, layout);
    problem
        .anchors
        .push(aircap_groundstation::fit::objective::TemporalAnchor::uniform(
            state.clone(),
            0.5,
        ));
    problem.anchors[0].state.pose.root_translation_m.x += 0.1;
    let x = layout.pack(&state);
    let ne = problem.evaluate(&x, true);
    let grad = ne.gradient();
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    for i in 0..layout.len() {
        let mut xp = x.clone();
        let mut xm = x.clone();
        xp[i] += h;
        xm[i] -= h;
        let num = (problem.cost(&xp) - problem.cost(&xm)) / (2.0 * h);
        let tol = 1e-4 * (1.0 + num.abs());
        worst = worst.max((num - grad[i]).abs() / (1.0 + num.abs()));
        assert!(
            (num - grad[i]).abs() < tol,
            "param {i}: numeric {num} vs analytic {}",
            grad[i]
        );
    }
    assert!(worst < 1e-4);
    // H is symmetric positive semi-definite (Gauss–Newton).
    assert!((&ne.h - ne.h.transpose()).amax() < 1e-9);
    assert!(ne.h.clone().symmetric_eigenvalues().min() > -1e-8);
}

/// Central differences of the whole objective against its analytic gradient; returns the worst
/// relative error.
fn assert_gradient_matches(problem: &FrameProblem, x: &nalgebra::DVector<f64>) -> f64 {
    let grad = problem.evaluate(x, false).gradient();
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    for i in 0..x.len() {
        let mut xp = x.clone();
        let mut xm = x.clone();
        xp[i] += h;
        xm[i] -= h;
        let num = (problem.cost(&xp) - problem.cost(&xm)) / (2.0 * h);
        let rel = (num - grad[i]).abs() / (1.0 + num.abs());
        worst = worst.max(rel);
        assert!(rel < 1e-4, "param {i}: numeric {num} vs analytic {}", grad[i]);
    }
    worst
}

#[test]
fn ground_contact_gradient_matches_finite_differences_on_both_branches() {
    use aircap_groundstation::fit::ground::SolePoints;
    use aircap_groundstation::fit::kinematics::Kinematics;
    let m = BodyModel::embedded_default();
    let prior = GaussianPosePrior::default_procedural();
    let seq = generate(
        &m,
        &SyntheticConfig {
            num_frames: 1,
            ..Default::default()
        },
    );
    let base = FitConfig {
        ground_height_enu_m: Some(0.0),
        ..Default::default()
    };
    let fitter = FrameFitter::new(&m, &prior, base.clone(), 3, Solver::LevenbergMarquardt);
    let layout: Layout = fitter.layout;
    let mut state = fitter.cold_start(&seq.frames[0]).expect("triangulable");
    state.shape = Shape((0..10).map(|k| 0.1 * k as f64).collect());
    state.pose.joint_axis_angle[4].x = 0.4;
    state.pose.joint_axis_angle[7].x = -0.2;
    let x = layout.pack(&state);
    let soles = SolePoints::for_model(&m);
    assert_eq!(soles.points.len(), 4, "heel and toe of both feet");
    let lowest = soles
        .lowest_height_m(&Kinematics::new(&m, &state.pose, &state.shape), 0.0)
        .expect("sole points");
    // Ground 5 cm below the lowest sole (Geman–McClure branch), then 5 cm above it (the body
    // penetrates: quadratic branch).
    for offset_m in [-0.05, 0.05] {
        let cfg = FitConfig {
            ground_height_enu_m: Some(lowest + offset_m),
            ..base.clone()
        };
        let with = FrameProblem::new(&m, &seq.frames[0], &cfg, &prior, layout);
        let no_ground = FitConfig {
            ground_height_enu_m: None,
            ..cfg.clone()
        };
        let without = FrameProblem::new(&m, &seq.frames[0], &no_ground, &prior, layout);
        let term = with.cost(&x) - without.cost(&x);
        let s2 = cfg.sigma_ground_m * cfg.sigma_ground_m;
        let expected = if offset_m < 0.0 {
            cfg.weight_ground * 0.0025 / (0.0025 + s2)
        } else {
            cfg.weight_ground * 0.0025 / s2
        };
        assert!((term - expected).abs() < 1e-9, "ground term {term} vs {expected}");
        assert!(assert_gradient_matches(&with, &x) < 1e-4);
        let ne = with.evaluate(&x, true);
        assert!(ne.h.clone().symmetric_eigenvalues().min() > -1e-8);
    }
}

/// A free β on the prepared anny body: the mesh landmarks' offsets follow β in the objective
/// (`o(β) = o₀ + D·β`), so their β-Jacobian `G_joint·D` is part of the gradient. BlazePose-33 has
/// the most regressed landmarks (face, ears, feet).
#[test]
fn objective_gradient_with_free_shape_and_mesh_landmarks_matches_finite_differences() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/cache/body/anny_smpl_layout_lowres.npz");
    assert!(
        path.is_file(),
        "{} is missing: run scripts/prepare-models.sh (scripts/setup.sh runs it) to prepare the anny body",
        path.display()
    );
    let m = BodyModel::load_smpl_npz(&path).unwrap();
    let prior = GaussianPosePrior::default_procedural();
    let seq = generate(
        &m,
        &SyntheticConfig {
            num_frames: 1,
            detectors: vec![KeypointLayout::MediaPipe33, KeypointLayout::Halpe26],
            shape_std: 1.0,
            ..Default::default()
        },
    );
    let cfg = FitConfig::default();
    let fitter = FrameFitter::new(&m, &prior, cfg.clone(), 3, Solver::LevenbergMarquardt);
    let layout: Layout = fitter.layout;
    let mut state = fitter.cold_start(&seq.frames[0]).expect("triangulable");
    state.shape = Shape((0..m.num_shape()).map(|k| 0.3 * (k as f64 - 4.0)).collect());
    state.cameras[1].rotation_rad = Vector3::new(0.01, -0.02, 0.015);
    let problem = FrameProblem::new(&m, &seq.frames[0], &cfg, &prior, layout);
    let x = layout.pack(&state);
    assert!(assert_gradient_matches(&problem, &x) < 1e-4);
    // The case exercises the shaped landmarks (regressed face and feet with a β-basis).
    assert!(
        m.keypoint_shape_basis(KeypointLayout::MediaPipe33)
            .iter()
            .filter(|d| d.as_ref().is_some_and(|d| d.amax() > 1e-3))
            .count()
            >= 9
    );
}
