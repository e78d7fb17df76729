//! Per-detector keypoint offsets (issue 12, `fit/keypoint_offsets.rs`): detectors whose
//! keypoints sit a few cm from the model's joints and landmarks, fitted in sequence mode with
//! the offsets estimated (`FitConfig::estimate_keypoint_offsets`) and without. Prints the numbers
//! with `cargo test -p aircap-groundstation --test fit_keypoint_offsets -- --nocapture
//! --test-threads 1`; the bounds are justified in docs/fitting.md ("Per-detector keypoint
//! offsets").

use aircap_body::BodyModel;
use aircap_body::frames::enu_from_body_model;
use aircap_body::keypoints::KeypointLayout;
use aircap_groundstation::fit::eval::{RigErrors, frame_errors, rig_errors, summarize};
use aircap_groundstation::fit::keypoint_offsets::DetectorOffsets;
use aircap_groundstation::fit::prior::GaussianPosePrior;
use aircap_groundstation::fit::sequence::{SequenceConfig, fit_sequence_with_offsets};
use aircap_groundstation::fit::synthetic::{SyntheticConfig, SyntheticSequence, generate};
use aircap_groundstation::fit::{FitConfig, FrameFitter, Solver};
use aircap_protocol::frames::CameraPose;

fn prior(m: &BodyModel) -> GaussianPosePrior {
    let cache = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/cache");
    GaussianPosePrior::default_for_model(m, &cache).0
}

/// The indoor rig (four cameras 4 m from the person at 2.5 m, logged poses off by
/// ≈ 0.5 m / 2°), BlazePose-33 and Halpe-26, each detector's keypoints off the model's by a
/// constant 3D offset of `offset_m` per axis (1-σ) in the carrier joint's frame.
fn scene(seed: u64, offset_m: f64) -> SyntheticConfig {
    SyntheticConfig {
        seed,
        num_frames: 16,
        num_cameras: 4,
        distance_m: 4.0,
        altitude_m: 2.5,
        detectors: vec![KeypointLayout::MediaPipe33, KeypointLayout::Halpe26],
        detector_offset_m: offset_m,
        ..Default::default()
    }
}

#[derive(Debug, Clone, Copy)]
struct Outcome {
    mpjpe_m: f64,
    global_mpjpe_m: f64,
    rig: RigErrors,
    /// RMS of estimated − true offsets over every keypoint of every detector (m).
    offset_rms_m: f64,
}

fn offset_rms(est: &[DetectorOffsets], truth: &[DetectorOffsets]) -> f64 {
    let mut sum = 0.0;
    let mut n = 0usize;
    for t in truth {
        let e = est.iter().find(|d| d.layout == t.layout);
        for (k, o) in t.offsets_m.iter().enumerate() {
            let oe = e.and_then(|d| d.offsets_m.get(k)).copied().unwrap_or_default();
            sum += (oe - o).norm_squared();
            n += 1;
        }
    }
    if n == 0 { 0.0 } else { (sum / n as f64).sqrt() }
}

fn run(m: &BodyModel, p: &GaussianPosePrior, seq: &SyntheticSequence, estimate: bool) -> Outcome {
    run_with(
        m,
        p,
        seq,
        FitConfig {
            estimate_keypoint_offsets: estimate,
            ..Default::default()
        },
    )
}

fn run_with(m: &BodyModel, p: &GaussianPosePrior, seq: &SyntheticSequence, cfg: FitConfig) -> Outcome {
    let cams = seq.truth[0].camera_poses.len();
    let fitter = FrameFitter::new(m, p, cfg, cams, Solver::LevenbergMarquardt);
    let out = fit_sequence_with_offsets(&fitter, &seq.frames, &SequenceConfig::default());
    let errs: Vec<_> = out
        .fits
        .iter()
        .zip(&seq.truth)
        .map(|(f, t)| frame_errors(m, &f.state, &t.pose, &seq.shape, f.keypoints, f.low_confidence))
        .collect();
    let e = enu_from_body_model();
    let global_mpjpe_m = out
        .fits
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
        / out.fits.len() as f64;
    let mut rigs = Vec::new();
    for ((obs, fit), truth) in seq.frames.iter().zip(&out.fits).zip(&seq.truth) {
        if obs.views.iter().any(|v| v.detections.is_empty()) {
            continue;
        }
        let r: Vec<CameraPose> = obs
            .views
            .iter()
            .map(|v| fit.state.cameras[v.camera].apply(&v.logged_pose))
            .collect();
        rigs.push(rig_errors(&r, &truth.camera_poses));
    }
    let n = rigs.len().max(1) as f64;
    let rig = RigErrors {
        shared_shift_m: rigs.iter().map(|e| e.shared_shift_m).sum::<f64>() / n,
        relative_position_rms_m: rigs.iter().map(|e| e.relative_position_rms_m).sum::<f64>() / n,
        relative_rotation_mean_rad: rigs.iter().map(|e| e.relative_rotation_mean_rad).sum::<f64>() / n,
        scale_ratio: rigs.iter().map(|e| e.scale_ratio).sum::<f64>() / n,
        relative_position_scale_free_rms_m: rigs.iter().map(|e| e.relative_position_scale_free_rms_m).sum::<f64>() / n,
    };
    Outcome {
        mpjpe_m: summarize(&errs).mpjpe_mean_m,
        global_mpjpe_m,
        rig,
        offset_rms_m: offset_rms(&out.keypoint_offsets, &seq.detector_offsets),
    }
}

fn show(name: &str, o: &Outcome) {
    eprintln!(
        "{name:<22} MPJPE {:.4} m  global {:.4} m  rel pos {:.3} m (scale-free {:.3})  rel rot {:.2}°  shift {:.3} m  scale {:.4}  offset rms {:.4} m",
        o.mpjpe_m,
        o.global_mpjpe_m,
        o.rig.relative_position_rms_m,
        o.rig.relative_position_scale_free_rms_m,
        o.rig.relative_rotation_mean_rad.to_degrees(),
        o.rig.shared_shift_m,
        o.rig.scale_ratio,
        o.offset_rms_m
    );
}

const SEEDS: [u64; 3] = [1, 2, 3];

/// The offsets cannot trade with the rig: the per-frame fits hold them and carry the scale gauge
/// and camera prior, so the rig's scale and shared shift are those of the fit without offsets.
fn assert_gauge_kept(seed: u64, off: &Outcome, on: &Outcome) {
    assert!(
        (on.rig.scale_ratio / off.rig.scale_ratio - 1.0).abs() < 1e-3,
        "seed {seed}: rig scale {} vs {} without offsets",
        on.rig.scale_ratio,
        off.rig.scale_ratio
    );
    assert!(
        (on.rig.shared_shift_m - off.rig.shared_shift_m).abs() < 0.01,
        "seed {seed}: shared camera shift {} vs {} m",
        on.rig.shared_shift_m,
        off.rig.shared_shift_m
    );
}

/// Detectors 3 cm (1-σ per axis) off the model: measured MPJPE 35.6 → 34.3, 39.0 → 36.2,
/// 53.5 → 52.5 mm (sum −4 %), relative camera rotation 1.66 → 1.60, 2.02 → 1.75, 1.70 → 1.39°,
/// offsets' RMS error 5.6 → 3.2–3.7 cm (the rest trades with pose and β: unobservable).
/// Bounds: lower on every seed, summed MPJPE ≤ 0.98 × without, offsets ≤ 0.75 × the error of 0.
#[test]
fn estimated_offsets_lower_the_error_under_detector_offsets() {
    let m = BodyModel::embedded_default();
    let p = prior(&m);
    let (mut sum_off, mut sum_on) = (0.0, 0.0);
    for seed in SEEDS {
        let seq = generate(&m, &scene(seed, 0.03));
        let off = run(&m, &p, &seq, false);
        let on = run(&m, &p, &seq, true);
        eprintln!("seed {seed}");
        show("offsets held at 0", &off);
        show("offsets estimated", &on);
        assert!(
            on.mpjpe_m < off.mpjpe_m,
            "seed {seed}: MPJPE {} vs {}",
            on.mpjpe_m,
            off.mpjpe_m
        );
        assert!(
            on.rig.relative_rotation_mean_rad < off.rig.relative_rotation_mean_rad,
            "seed {seed}: relative camera rotation"
        );
        assert!(
            on.offset_rms_m < 0.75 * off.offset_rms_m,
            "seed {seed}: offsets {} m from the truth vs {} m for none",
            on.offset_rms_m,
            off.offset_rms_m
        );
        assert_gauge_kept(seed, &off, &on);
        sum_off += off.mpjpe_m;
        sum_on += on.mpjpe_m;
    }
    assert!(sum_on < 0.98 * sum_off, "summed MPJPE {sum_on} vs {sum_off}");
}

/// No detector offsets: estimating them must cost (almost) nothing. Measured on the rig above:
/// MPJPE −0.1 to −0.3 mm, global MPJPE +0.2 to +0.5 mm, relative rotation ±0.02°. On
/// fit_accuracy's geometry (3 cameras at 8 m, Halpe-26 + BODY_25, view drops, 24 frames) they
/// cost MPJPE +0.3 to +1.1 mm (the far views do not resolve them; why the default is off).
/// Bounds: MPJPE within +1 mm (4 m rig) / +2 mm (8 m), global MPJPE within +3 mm, relative
/// rotation within +0.05°, gauge kept.
#[test]
fn estimated_offsets_do_not_hurt_unbiased_data() {
    let m = BodyModel::embedded_default();
    let p = prior(&m);
    for seed in SEEDS {
        let accuracy_geometry = SyntheticConfig {
            num_frames: 24,
            seed,
            view_drop_probability: 0.15,
            ..Default::default()
        };
        for (name, cfg) in [
            ("4 cameras at 4 m", scene(seed, 0.0)),
            ("3 cameras at 8 m", accuracy_geometry),
        ] {
            let seq = generate(&m, &cfg);
            let off = run(&m, &p, &seq, false);
            let on = run(&m, &p, &seq, true);
            eprintln!("seed {seed}, {name}");
            show("offsets held at 0", &off);
            show("offsets estimated", &on);
            let tolerance_m = if name.contains("8 m") { 2e-3 } else { 1e-3 };
            assert!(
                on.mpjpe_m < off.mpjpe_m + tolerance_m,
                "seed {seed} {name}: MPJPE {} vs {}",
                on.mpjpe_m,
                off.mpjpe_m
            );
            assert!(
                on.global_mpjpe_m < off.global_mpjpe_m + 3e-3,
                "seed {seed} {name}: global MPJPE {} vs {}",
                on.global_mpjpe_m,
                off.global_mpjpe_m
            );
            assert!(
                on.rig.relative_rotation_mean_rad < off.rig.relative_rotation_mean_rad + 0.05f64.to_radians(),
                "seed {seed} {name}: relative rotation"
            );
            assert_gauge_kept(seed, &off, &on);
        }
    }
}

/// fit_refinement's detector model: a constant 2D bias per detector keypoint (4 px) and the
/// person's landmarks 30 % closer to their joints than the model's. The 3D offsets explain part
/// of it: measured MPJPE 23.2 → 22.0, 16.3 → 15.8, 30.6 → 29.8 mm. Bounds: summed MPJPE lower,
/// no seed worse by more than 0.5 mm, gauge kept.
#[test]
fn estimated_offsets_under_pixel_bias_and_landmark_mismatch() {
    let m = BodyModel::embedded_default();
    let p = prior(&m);
    let (mut sum_off, mut sum_on) = (0.0, 0.0);
    for seed in SEEDS {
        let cfg = SyntheticConfig {
            keypoint_bias_px: 4.0,
            landmark_offset_scale: 0.7,
            ..scene(seed, 0.0)
        };
        let seq = generate(&m, &cfg);
        let off = run(&m, &p, &seq, false);
        let on = run(&m, &p, &seq, true);
        eprintln!("seed {seed}");
        show("offsets held at 0", &off);
        show("offsets estimated", &on);
        assert!(
            on.mpjpe_m < off.mpjpe_m + 5e-4,
            "seed {seed}: MPJPE {} vs {}",
            on.mpjpe_m,
            off.mpjpe_m
        );
        assert_gauge_kept(seed, &off, &on);
        sum_off += off.mpjpe_m;
        sum_on += on.mpjpe_m;
    }
    assert!(sum_on < sum_off, "summed MPJPE {sum_on} vs {sum_off}");
}

/// The prior's σ on both rigs, with and without detector offsets (`--ignored probe_sigma`).
#[test]
#[ignore]
fn probe_sigma() {
    let m = BodyModel::embedded_default();
    let p = prior(&m);
    for seed in SEEDS {
        for (name, cfg) in [
            (
                "8m clean",
                SyntheticConfig {
                    num_frames: 24,
                    seed,
                    view_drop_probability: 0.15,
                    ..Default::default()
                },
            ),
            (
                "8m 3cm",
                SyntheticConfig {
                    num_frames: 24,
                    seed,
                    view_drop_probability: 0.15,
                    detector_offset_m: 0.03,
                    ..Default::default()
                },
            ),
            ("4m 3cm", scene(seed, 0.03)),
            ("4m clean", scene(seed, 0.0)),
        ] {
            let seq = generate(&m, &cfg);
            let off = run(&m, &p, &seq, false);
            eprintln!("seed {seed} {name}");
            show("off", &off);
            for sigma in [0.03, 0.02, 0.01] {
                let on = run_with(
                    &m,
                    &p,
                    &seq,
                    FitConfig {
                        estimate_keypoint_offsets: true,
                        sigma_keypoint_offset_m: sigma,
                        ..Default::default()
                    },
                );
                show(&format!("sigma {sigma}"), &on);
            }
        }
    }
}
