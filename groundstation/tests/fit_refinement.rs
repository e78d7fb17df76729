//! Camera refinement on data that is not the model's own (issue 12): detector bias, landmark
//! offsets that differ from the model's, many keypoints, a good calibration, sequence-mode β.
//! Each scenario runs the legacy method (bounded prior, no scale gauge, β prior once per
//! sequence: `FitConfig::legacy_camera_prior()`) next to the fixed one, prints both
//! (`cargo test --workspace --test fit_refinement -j2 -- --nocapture`) and asserts the bounds of
//! docs/fitting.md on the fixed one.

use aircap_body::BodyModel;
use aircap_body::frames::enu_from_body_model;
use aircap_body::keypoints::KeypointLayout;
use aircap_groundstation::fit::eval::{RigErrors, rig_errors};
use aircap_groundstation::fit::prior::GaussianPosePrior;
use aircap_groundstation::fit::sequence::{SequenceConfig, fit_sequence};
use aircap_groundstation::fit::synthetic::{SyntheticConfig, SyntheticSequence, generate};
use aircap_groundstation::fit::{FitConfig, FrameFit, FrameFitter, Solver};
use aircap_protocol::frames::CameraPose;

fn prior(m: &BodyModel) -> GaussianPosePrior {
    let cache = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/cache");
    GaussianPosePrior::default_for_model(m, &cache).0
}

/// Like the real recording of issue 12: four cameras 4 m from the person at 2.5 m height, logged
/// poses off by ≈ 0.5 m / 2°, detections with the filmed person's landmarks 30 % closer to their
/// joints than the model's and a constant per-keypoint detector bias.
fn real_like(seed: u64, detectors: Vec<KeypointLayout>, bias_px: f64) -> SyntheticConfig {
    SyntheticConfig {
        seed,
        num_frames: 8,
        num_cameras: 4,
        distance_m: 4.0,
        altitude_m: 2.5,
        detectors,
        keypoint_bias_px: bias_px,
        landmark_offset_scale: 0.7,
        ..Default::default()
    }
}

#[derive(Debug, Clone, Copy)]
struct Outcome {
    rig: RigErrors,
    /// World-frame joint error, no alignment (m).
    global_mpjpe_m: f64,
    max_abs_beta: f64,
}

fn mean_rig(v: &[RigErrors]) -> RigErrors {
    let n = v.len().max(1) as f64;
    RigErrors {
        shared_shift_m: v.iter().map(|e| e.shared_shift_m).sum::<f64>() / n,
        relative_position_rms_m: v.iter().map(|e| e.relative_position_rms_m).sum::<f64>() / n,
        relative_rotation_mean_rad: v.iter().map(|e| e.relative_rotation_mean_rad).sum::<f64>() / n,
        scale_ratio: v.iter().map(|e| e.scale_ratio).sum::<f64>() / n,
        relative_position_scale_free_rms_m: v.iter().map(|e| e.relative_position_scale_free_rms_m).sum::<f64>() / n,
    }
}

/// Rig errors of the logged poses and of the refined ones, over the frames every camera sees.
fn outcome(m: &BodyModel, seq: &SyntheticSequence, fits: &[FrameFit]) -> (RigErrors, Outcome) {
    let mut logged = Vec::new();
    let mut refined = Vec::new();
    for ((obs, fit), truth) in seq.frames.iter().zip(fits).zip(&seq.truth) {
        if obs.views.iter().any(|v| v.detections.is_empty()) {
            continue;
        }
        let l: Vec<CameraPose> = obs.views.iter().map(|v| v.logged_pose).collect();
        let r: Vec<CameraPose> = obs
            .views
            .iter()
            .map(|v| fit.state.cameras[v.camera].apply(&v.logged_pose))
            .collect();
        logged.push(rig_errors(&l, &truth.camera_poses));
        refined.push(rig_errors(&r, &truth.camera_poses));
    }
    let e = enu_from_body_model();
    let global_mpjpe_m = fits
        .iter()
        .zip(&seq.truth)
        .map(|(f, t)| {
            let je = m.joints(&f.state.pose, &f.state.shape);
            je.iter()
                .zip(&t.joints_enu_m)
                .map(|(a, b)| (e * a - b).norm())
                .sum::<f64>()
                / je.len() as f64
        })
        .sum::<f64>()
        / fits.len() as f64;
    let max_abs_beta = fits
        .iter()
        .flat_map(|f| f.state.shape.0.iter())
        .fold(0.0f64, |a, b| a.max(b.abs()));
    (
        mean_rig(&logged),
        Outcome {
            rig: mean_rig(&refined),
            global_mpjpe_m,
            max_abs_beta,
        },
    )
}

fn per_frame(m: &BodyModel, p: &GaussianPosePrior, seq: &SyntheticSequence, cfg: FitConfig) -> (RigErrors, Outcome) {
    let fits = FrameFitter::new(m, p, cfg, seq.truth[0].camera_poses.len(), Solver::LevenbergMarquardt)
        .fit_sequence(&seq.frames);
    outcome(m, seq, &fits)
}

fn show(name: &str, o: &Outcome) {
    eprintln!(
        "{name:<28} rel pos {:.3} m (scale-free {:.3})  rel rot {:.2}°  shift {:.3} m  scale {:.4}  global MPJPE {:.3} m  max|β| {:.2}",
        o.rig.relative_position_rms_m,
        o.rig.relative_position_scale_free_rms_m,
        o.rig.relative_rotation_mean_rad.to_degrees(),
        o.rig.shared_shift_m,
        o.rig.scale_ratio,
        o.global_mpjpe_m,
        o.max_abs_beta
    );
}

fn show_logged(r: &RigErrors) {
    eprintln!(
        "{:<28} rel pos {:.3} m (scale-free {:.3})  rel rot {:.2}°  shift {:.3} m  scale {:.4}",
        "logged",
        r.relative_position_rms_m,
        r.relative_position_scale_free_rms_m,
        r.relative_rotation_mean_rad.to_degrees(),
        r.shared_shift_m,
        r.scale_ratio
    );
}

const SEEDS: [u64; 3] = [1, 2, 3];

/// (a) + (d): the rig's scale stays the logged one; relative camera errors fall.
#[test]
fn refinement_pins_rig_scale_and_improves_relative_poses() {
    let m = BodyModel::embedded_default();
    let p = prior(&m);
    for seed in SEEDS {
        let seq = generate(&m, &real_like(seed, vec![KeypointLayout::MediaPipe33], 4.0));
        let (logged, legacy) = per_frame(&m, &p, &seq, FitConfig::legacy_camera_prior());
        let (_, fixed) = per_frame(&m, &p, &seq, FitConfig::default());
        eprintln!("seed {seed}");
        show_logged(&logged);
        show("legacy", &legacy);
        show("fixed", &fixed);
        // Failure (a) reproduced: the legacy refinement grows the rig beyond the logged scale.
        assert!(
            legacy.rig.scale_ratio / logged.scale_ratio > 1.015,
            "seed {seed}: legacy did not drift"
        );
        // Fixed: refinement adds no scale error (the body's size is unknown, so the images cannot
        // correct the logged scale either).
        let scale_vs_logged = fixed.rig.scale_ratio / logged.scale_ratio;
        assert!(
            (scale_vs_logged - 1.0).abs() < 0.005,
            "seed {seed}: scale {scale_vs_logged}"
        );
        // What the images see of the rig (up to shift and scale) is at least halved.
        assert!(
            fixed.rig.relative_position_scale_free_rms_m < 0.5 * logged.relative_position_scale_free_rms_m,
            "seed {seed}: relative position {} vs logged {}",
            fixed.rig.relative_position_scale_free_rms_m,
            logged.relative_position_scale_free_rms_m
        );
        assert!(
            fixed.rig.relative_rotation_mean_rad < logged.relative_rotation_mean_rad,
            "seed {seed}: relative rotation"
        );
    }
}

/// (a) with a known body: the images then see the scale, and refinement moves the rig's scale
/// toward the truth (clean detections; measured 1.064 → 1.011, 1.016 → 1.001, 1.079 → 1.012).
#[test]
fn a_known_shape_corrects_the_rig_scale() {
    let m = BodyModel::embedded_default();
    let p = prior(&m);
    for seed in SEEDS {
        let seq = generate(
            &m,
            &SyntheticConfig {
                landmark_offset_scale: 1.0,
                ..real_like(seed, vec![KeypointLayout::MediaPipe33], 0.0)
            },
        );
        let cfg = FitConfig {
            known_shape: Some(seq.shape.0.clone()),
            ..Default::default()
        };
        let (logged, fixed) = per_frame(&m, &p, &seq, cfg);
        eprintln!("seed {seed}");
        show_logged(&logged);
        show("known shape", &fixed);
        let before = (logged.scale_ratio - 1.0).abs();
        let after = (fixed.rig.scale_ratio - 1.0).abs();
        assert!(
            after < 0.5 * before || after < 0.005,
            "seed {seed}: scale error {after} vs logged {before}"
        );
        assert!(after < 0.015, "seed {seed}: scale error {after}");
        assert!(
            fixed.rig.relative_position_rms_m < 0.5 * logged.relative_position_rms_m,
            "seed {seed}"
        );
    }
}

/// (b): a second detector on the same images never makes the cameras worse.
#[test]
fn more_detectors_do_not_make_cameras_worse() {
    let m = BodyModel::embedded_default();
    let p = prior(&m);
    for seed in SEEDS {
        let one = generate(&m, &real_like(seed, vec![KeypointLayout::MediaPipe33], 6.0));
        let two = generate(
            &m,
            &real_like(seed, vec![KeypointLayout::MediaPipe33, KeypointLayout::Halpe26], 6.0),
        );
        eprintln!("seed {seed}");
        let mut res = Vec::new();
        for (name, cfg) in [
            ("legacy", FitConfig::legacy_camera_prior()),
            ("fixed", FitConfig::default()),
        ] {
            let (logged, o1) = per_frame(&m, &p, &one, cfg.clone());
            let (_, o2) = per_frame(&m, &p, &two, cfg);
            show_logged(&logged);
            show(&format!("{name}, 1 detector"), &o1);
            show(&format!("{name}, 2 detectors"), &o2);
            res.push((o1, o2));
        }
        let (o1, o2) = res[1];
        assert!(
            o2.rig.relative_position_rms_m <= 1.1 * o1.rig.relative_position_rms_m + 0.01,
            "seed {seed}: {} vs {}",
            o2.rig.relative_position_rms_m,
            o1.rig.relative_position_rms_m
        );
        assert!(
            o2.rig.relative_rotation_mean_rad <= 1.1 * o1.rig.relative_rotation_mean_rad + 0.1f64.to_radians(),
            "seed {seed}"
        );
        assert!(o2.global_mpjpe_m <= o1.global_mpjpe_m + 0.01, "seed {seed}");
    }
}

/// (c): a good calibration (2 cm / 0.2°, reported as such) is not made worse by refining
/// against biased detections of a body that is not the model's.
#[test]
fn a_good_calibration_is_not_made_worse_by_detector_bias() {
    let m = BodyModel::embedded_default();
    let p = prior(&m);
    for seed in SEEDS {
        let seq = generate(
            &m,
            &SyntheticConfig {
                camera_translation_error_m: 0.02,
                camera_rotation_error_rad: 0.2f64.to_radians(),
                ..real_like(seed, vec![KeypointLayout::MediaPipe33, KeypointLayout::Halpe26], 8.0)
            },
        );
        let trust = FitConfig {
            refine_cameras: false,
            ..Default::default()
        };
        let (logged, none) = per_frame(&m, &p, &seq, trust);
        let (_, legacy) = per_frame(&m, &p, &seq, FitConfig::legacy_camera_prior());
        let (_, fixed) = per_frame(&m, &p, &seq, FitConfig::default());
        eprintln!("seed {seed}");
        show_logged(&logged);
        show("no refinement", &none);
        show("legacy", &legacy);
        show("fixed", &fixed);
        // Failure (c) reproduced: the legacy refinement makes the good rig worse.
        assert!(
            legacy.global_mpjpe_m > none.global_mpjpe_m + 0.005,
            "seed {seed}: legacy did not degrade"
        );
        assert!(
            fixed.global_mpjpe_m < none.global_mpjpe_m + 0.005,
            "seed {seed}: global MPJPE {} vs {} without refinement",
            fixed.global_mpjpe_m,
            none.global_mpjpe_m
        );
        assert!(
            fixed.rig.relative_position_rms_m < logged.relative_position_rms_m + 0.01,
            "seed {seed}"
        );
    }
}

/// (e): sequence mode's shared β is regularised as in per-frame mode.
#[test]
fn sequence_shape_prior_counts_per_frame() {
    let m = BodyModel::embedded_default();
    let p = prior(&m);
    let seq = generate(
        &m,
        &SyntheticConfig {
            num_frames: 12,
            ..real_like(4, vec![KeypointLayout::MediaPipe33], 6.0)
        },
    );
    let truth_max = seq.shape.0.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    let seq_cfg = SequenceConfig {
        sweeps: 2,
        iterations_per_sweep: 4,
        ..Default::default()
    };
    let mut res = Vec::new();
    for (name, cfg) in [
        ("legacy", FitConfig::legacy_camera_prior()),
        ("fixed", FitConfig::default()),
    ] {
        let fitter = FrameFitter::new(&m, &p, cfg, 4, Solver::LevenbergMarquardt);
        let fits = fit_sequence(&fitter, &seq.frames, &seq_cfg);
        let (logged, o) = outcome(&m, &seq, &fits);
        if name == "legacy" {
            show_logged(&logged);
        }
        show(&format!("sequence, {name}"), &o);
        res.push(o);
    }
    eprintln!("true max|β| {truth_max:.2}");
    assert!(res[1].max_abs_beta < truth_max + 1.5, "max|β| {}", res[1].max_abs_beta);
    // Failure (e), mildly: with the prior once against all frames β strays further (1.60 vs 1.40).
    assert!(res[1].max_abs_beta < res[0].max_abs_beta);
}

/// A known height (the person's, measured) also shows the scale: the rig's scale error falls
/// and the fitted body has that height.
#[test]
fn a_known_height_corrects_the_rig_scale() {
    use aircap_groundstation::fit::height::rest_height_m;
    let m = BodyModel::embedded_default();
    let p = prior(&m);
    for seed in SEEDS {
        let seq = generate(
            &m,
            &SyntheticConfig {
                landmark_offset_scale: 1.0,
                ..real_like(seed, vec![KeypointLayout::MediaPipe33], 0.0)
            },
        );
        let height = rest_height_m(&m, &seq.shape);
        let cfg = FitConfig {
            known_height_m: Some(height),
            ..Default::default()
        };
        let fits = FrameFitter::new(&m, &p, cfg, 4, Solver::LevenbergMarquardt).fit_sequence(&seq.frames);
        let (logged, o) = outcome(&m, &seq, &fits);
        let fitted = fits.iter().map(|f| rest_height_m(&m, &f.state.shape)).sum::<f64>() / fits.len() as f64;
        eprintln!("seed {seed}: true height {height:.3} m, fitted {fitted:.3} m");
        show_logged(&logged);
        show("known height", &o);
        let before = (logged.scale_ratio - 1.0).abs();
        let after = (o.rig.scale_ratio - 1.0).abs();
        assert!(
            (fitted - height).abs() < 0.02,
            "seed {seed}: height {fitted} vs {height}"
        );
        assert!(
            after < 0.5 * before || after < 0.005,
            "seed {seed}: scale error {after} vs logged {before}"
        );
    }
}

/// A known shape is held; an OpenCV extrinsic round-trips through `CameraPose`.
#[test]
fn known_shape_is_held_and_opencv_extrinsics_round_trip() {
    let m = BodyModel::embedded_default();
    let p = prior(&m);
    let seq = generate(
        &m,
        &SyntheticConfig {
            num_frames: 3,
            ..real_like(5, vec![KeypointLayout::Halpe26], 0.0)
        },
    );
    let cfg = FitConfig {
        known_shape: Some(seq.shape.0.clone()),
        ..Default::default()
    };
    let fits = FrameFitter::new(&m, &p, cfg, 4, Solver::LevenbergMarquardt).fit_sequence(&seq.frames);
    assert!(fits.iter().all(|f| f.state.shape == seq.shape));
    let pose = seq.truth[0].camera_poses[1];
    let (r, t) = pose.to_opencv();
    let back = CameraPose::from_opencv(&r, &t).expect("a rotation");
    assert!((back.position_enu_m - pose.position_enu_m).norm() < 1e-9);
    assert!(back.enu_from_optical.angle_to(&pose.enu_from_optical) < 1e-9);
    // x_cam = R x_world + t is the optical frame.
    let x = nalgebra::Vector3::new(1.0, 2.0, 0.5);
    assert!((r * x + t - pose.world_to_optical(&x)).norm() < 1e-9);
    assert!(CameraPose::from_opencv(&(2.0 * r), &t).is_none());
}

/// Not a check: prints the scenario of the first test for settings from the environment
/// (`PROBE_NOISE_PX`, `PROBE_REF_KP`, `PROBE_DIST_M`, `PROBE_ALT_M`, `PROBE_BIAS_PX`,
/// `PROBE_LANDMARK_SCALE`, `PROBE_SEQUENCE`, `PROBE_SEEDS`), to measure the defaults'
/// sensitivity: `cargo test --workspace --test fit_refinement -j2 -- --ignored --nocapture probe`.
#[test]
#[ignore]
fn probe() {
    let env = |k: &str, d: f64| std::env::var(k).ok().and_then(|v| v.parse().ok()).unwrap_or(d);
    let m = BodyModel::embedded_default();
    let p = prior(&m);
    let known = env("PROBE_KNOWN_SHAPE", 0.0) > 0.0;
    let cfg = FitConfig {
        keypoint_noise_px: env("PROBE_NOISE_PX", FitConfig::default().keypoint_noise_px),
        camera_prior_reference_keypoints: env("PROBE_REF_KP", FitConfig::default().camera_prior_reference_keypoints),
        ..Default::default()
    };
    let seeds = env("PROBE_SEEDS", 3.0) as u64;
    for seed in 1..=seeds {
        let seq = generate(
            &m,
            &SyntheticConfig {
                distance_m: env("PROBE_DIST_M", 4.0),
                altitude_m: env("PROBE_ALT_M", 2.5),
                landmark_offset_scale: env("PROBE_LANDMARK_SCALE", 0.7),
                ..real_like(seed, vec![KeypointLayout::MediaPipe33], env("PROBE_BIAS_PX", 4.0))
            },
        );
        eprintln!("seed {seed}");
        let fixed = FitConfig {
            known_shape: known.then(|| seq.shape.0.clone()),
            ..cfg.clone()
        };
        for (name, c) in [("legacy", FitConfig::legacy_camera_prior()), ("fixed", fixed)] {
            let (logged, o) = if env("PROBE_SEQUENCE", 0.0) > 0.0 {
                let fitter = FrameFitter::new(&m, &p, c, 4, Solver::LevenbergMarquardt);
                let fits = fit_sequence(&fitter, &seq.frames, &SequenceConfig::default());
                outcome(&m, &seq, &fits)
            } else {
                per_frame(&m, &p, &seq, c)
            };
            if name == "legacy" {
                show_logged(&logged);
            }
            show(name, &o);
        }
    }
}

/// Not a check: root error of refined vs logged cameras on the default synthetic data
/// (`fit_accuracy`'s protocol) for `PROBE_NOISE_PX` / `PROBE_REF_KP`.
#[test]
#[ignore]
fn probe_root() {
    let env = |k: &str, d: f64| std::env::var(k).ok().and_then(|v| v.parse().ok()).unwrap_or(d);
    let m = BodyModel::embedded_default();
    let p = prior(&m);
    let ground = FitConfig {
        ground_height_enu_m: Some(0.0),
        keypoint_noise_px: env("PROBE_NOISE_PX", FitConfig::default().keypoint_noise_px),
        camera_prior_reference_keypoints: env("PROBE_REF_KP", FitConfig::default().camera_prior_reference_keypoints),
        ..Default::default()
    };
    let root = |seq: &SyntheticSequence, cfg: FitConfig| {
        let fits = FrameFitter::new(&m, &p, cfg, 3, Solver::LevenbergMarquardt).fit_sequence(&seq.frames);
        let e = enu_from_body_model();
        fits.iter()
            .zip(&seq.truth)
            .map(|(f, t)| (e * f.state.pose.root_translation_m - t.joints_enu_m[0]).norm())
            .sum::<f64>()
            / fits.len() as f64
    };
    let (mut wins, mut sum_r, mut sum_l) = (0, 0.0, 0.0);
    let seeds = env("PROBE_SEEDS", 6.0) as u64;
    for seed in 1..=seeds {
        let seq = generate(
            &m,
            &SyntheticConfig {
                num_frames: 6,
                seed,
                ..Default::default()
            },
        );
        let r = root(&seq, ground.clone());
        let legacy = root(
            &seq,
            FitConfig {
                ground_height_enu_m: Some(0.0),
                ..FitConfig::legacy_camera_prior()
            },
        );
        let l = [FitConfig::default(), ground.clone()]
            .into_iter()
            .map(|c| {
                root(
                    &seq,
                    FitConfig {
                        refine_cameras: false,
                        ..c
                    },
                )
            })
            .fold(f64::INFINITY, f64::min);
        wins += usize::from(r < l);
        sum_r += r;
        sum_l += l;
        eprintln!("seed {seed}: refined {r:.3} legacy {legacy:.3} best logged {l:.3}");
    }
    eprintln!(
        "refined wins {wins}/{seeds}; mean refined {:.3} logged {:.3}",
        sum_r / seeds as f64,
        sum_l / seeds as f64
    );
}

/// The held-out check keeps the fixed refinement on a poor rig and leaves a good rig good. It is
/// no guard against the gauge failures: on the good rig it accepts the legacy refinement, whose
/// rig grew 6.6 % (global MPJPE 2.6 → 12.5 cm) while the held-out pixels improved (13.4 → 13.1 px
/// median), since a scale change of rig and body is invisible in every image. Hence the gauge.
#[test]
fn held_out_reprojection_gates_refinement() {
    use aircap_groundstation::fit::holdout::fit_with_holdout_check;
    let m = BodyModel::embedded_default();
    let p = prior(&m);
    let good = generate(
        &m,
        &SyntheticConfig {
            camera_translation_error_m: 0.02,
            camera_rotation_error_rad: 0.2f64.to_radians(),
            ..real_like(1, vec![KeypointLayout::MediaPipe33, KeypointLayout::Halpe26], 8.0)
        },
    );
    let poor = generate(&m, &real_like(1, vec![KeypointLayout::MediaPipe33], 4.0));
    for (name, seq, cfg) in [
        ("good rig, legacy", &good, FitConfig::legacy_camera_prior()),
        ("good rig, fixed", &good, FitConfig::default()),
        ("poor rig, fixed", &poor, FitConfig::default()),
    ] {
        let fitter = FrameFitter::new(&m, &p, cfg, 4, Solver::LevenbergMarquardt);
        let (fits, d) = fit_with_holdout_check(&fitter, &seq.frames, 5, None);
        let (logged, o) = outcome(&m, seq, &fits);
        eprintln!(
            "{name}: held-out median {:.2} px refined vs {:.2} px logged, accepted {}",
            d.refined_px, d.logged_px, d.refinement_accepted
        );
        show(name, &o);
        match name {
            "poor rig, fixed" => {
                assert!(d.refinement_accepted, "{name}");
                assert!(
                    o.rig.relative_position_scale_free_rms_m < 0.5 * logged.relative_position_scale_free_rms_m,
                    "{name}"
                );
            }
            // Within 5 mm of the good calibration's fit (2.6 cm without refinement, seed 1).
            "good rig, fixed" => assert!(o.global_mpjpe_m < 0.031, "{name}: {}", o.global_mpjpe_m),
            _ => assert!(
                d.refinement_accepted && o.global_mpjpe_m > 0.05,
                "the limit above moved: {d:?}"
            ),
        }
    }
}

/// Not a check: per-frame LM time on the bench's data (seed 21, 3 cameras, Halpe-26 + BODY_25,
/// ground known) in this test profile, `PROBE_FRAMES` frames (default 30).
#[test]
#[ignore]
fn probe_speed() {
    let env = |k: &str, d: f64| std::env::var(k).ok().and_then(|v| v.parse().ok()).unwrap_or(d);
    let m = BodyModel::embedded_default();
    let p = prior(&m);
    let frames = env("PROBE_FRAMES", 30.0) as usize;
    let seq = generate(
        &m,
        &SyntheticConfig {
            num_frames: frames,
            seed: 21,
            ..Default::default()
        },
    );
    let cfg = FitConfig {
        ground_height_enu_m: Some(0.0),
        lm_relative_tolerance: env("PROBE_TOL", FitConfig::default().lm_relative_tolerance),
        ..Default::default()
    };
    let fitter = FrameFitter::new(&m, &p, cfg, 3, Solver::LevenbergMarquardt);
    let first = fitter.fit(&seq.frames[0], None, Vec::new());
    let t0 = std::time::Instant::now();
    let mut fits = vec![first];
    let mut iterations = 0;
    for obs in &seq.frames[1..] {
        let prev = fits.iter().rev().find(|x| x.cost.is_finite()).map(|x| x.state.clone());
        let f = fitter.fit(obs, prev.as_ref(), Vec::new());
        iterations += f.iterations;
        fits.push(f);
    }
    let later = t0.elapsed().as_secs_f64() / (frames - 1) as f64;
    let errs: Vec<_> = fits
        .iter()
        .zip(&seq.truth)
        .map(|(f, t)| aircap_groundstation::fit::eval::frame_errors(&m, &f.state, &t.pose, &seq.shape, 0, false))
        .collect();
    let s = aircap_groundstation::fit::eval::summarize(&errs);
    eprintln!(
        "later frames: {:.2} ms/frame ({:.0} frames/s), {:.1} LM iterations/frame, MPJPE {:.4} m, root {:.3} m",
        1e3 * later,
        1.0 / later,
        iterations as f64 / (frames - 1) as f64,
        s.mpjpe_mean_m,
        s.root_error_mean_m
    );
}

/// Sequence mode's three-colour parallel sweeps: deterministic, and as accurate as the
/// sequential forward/backward sweeps.
#[test]
fn parallel_sequence_sweeps_match_the_sequential_ones() {
    use aircap_groundstation::fit::eval::{frame_errors, summarize};
    let m = BodyModel::embedded_default();
    let p = prior(&m);
    let seq = generate(
        &m,
        &SyntheticConfig {
            num_frames: 12,
            seed: 9,
            ..Default::default()
        },
    );
    let fitter = FrameFitter::new(&m, &p, FitConfig::default(), 3, Solver::LevenbergMarquardt);
    let mpjpe = |fits: &[FrameFit]| {
        let errs: Vec<_> = fits
            .iter()
            .zip(&seq.truth)
            .map(|(f, t)| frame_errors(&m, &f.state, &t.pose, &seq.shape, f.keypoints, f.low_confidence))
            .collect();
        summarize(&errs).mpjpe_mean_m
    };
    let par = SequenceConfig {
        parallel: true,
        ..Default::default()
    };
    let t0 = std::time::Instant::now();
    let a = fit_sequence(&fitter, &seq.frames, &SequenceConfig::default());
    let t1 = std::time::Instant::now();
    let b = fit_sequence(&fitter, &seq.frames, &par);
    let t2 = std::time::Instant::now();
    let c = fit_sequence(&fitter, &seq.frames, &par);
    let (ea, eb) = (mpjpe(&a), mpjpe(&b));
    eprintln!(
        "sequence MPJPE sequential {ea:.4} m ({:.0} ms), parallel {eb:.4} m ({:.0} ms)",
        1e3 * (t1 - t0).as_secs_f64(),
        1e3 * (t2 - t1).as_secs_f64()
    );
    assert_eq!(b, c, "parallel sweeps are deterministic");
    assert!(eb < ea + 0.002, "parallel {eb} vs sequential {ea}");
}
