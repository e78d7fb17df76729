//! Accuracy of the fitting core on seeded synthetic multi-view data with ground truth
//! (3 cameras at 8 m altitude / 8 m distance, 4 px noise, 3 % outliers, 0.5 m / 2° camera error).

use aircap_body::BodyModel;
use aircap_body::frames::enu_from_body_model;
use aircap_groundstation::fit::adam::AdamSchedule;
use aircap_groundstation::fit::eval::{FrameErrors, SequenceSummary, frame_errors, summarize};
use aircap_groundstation::fit::prior::{GaussianPosePrior, PriorTraining};
use aircap_groundstation::fit::sequence::{SequenceConfig, fit_sequence};
use aircap_groundstation::fit::synthetic::{SyntheticConfig, SyntheticSequence, generate};
use aircap_groundstation::fit::{FitConfig, FrameFit, FrameFitter, Solver};

/// The default prior, fitted on the prepared DeepMimic clips: the synthetic motion (the
/// procedural walk) is then not the prior's training data. The procedural fallback would be
/// fitted on the test motion itself and flatter every accuracy number, so it fails the test
/// (`scripts/setup.sh` prepares the clips).
fn held_out_prior(m: &BodyModel) -> GaussianPosePrior {
    let cache = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/cache");
    let (prior, training) = GaussianPosePrior::default_for_model(m, &cache);
    match training {
        PriorTraining::DeepMimic { frames, .. } => assert!(frames > 100, "{}", prior.source),
        PriorTraining::Procedural { reason } => panic!(
            "the DeepMimic clips in {} are unusable ({reason}): the prior would be fitted on the test motion itself; \
             run scripts/prepare-models.sh (scripts/setup.sh runs it)",
            cache.display()
        ),
    }
    prior
}

fn errors(m: &BodyModel, seq: &SyntheticSequence, fits: &[FrameFit]) -> Vec<FrameErrors> {
    fits.iter()
        .zip(&seq.truth)
        .map(|(f, t)| frame_errors(m, &f.state, &t.pose, &seq.shape, f.keypoints, f.low_confidence))
        .collect()
}

fn per_frame(
    m: &BodyModel,
    prior: &GaussianPosePrior,
    seq: &SyntheticSequence,
    cfg: FitConfig,
    solver: Solver,
) -> (Vec<FrameFit>, SequenceSummary) {
    let fits = FrameFitter::new(m, prior, cfg, 3, solver).fit_sequence(&seq.frames);
    let s = summarize(&errors(m, seq, &fits));
    (fits, s)
}

#[test]
fn per_frame_lm_meets_joint_error_bounds() {
    let m = BodyModel::embedded_default();
    let prior = held_out_prior(&m);
    let seq = generate(
        &m,
        &SyntheticConfig {
            num_frames: 20,
            seed: 11,
            ..Default::default()
        },
    );
    let (fits, s) = per_frame(&m, &prior, &seq, FitConfig::default(), Solver::LevenbergMarquardt);
    let errs = errors(&m, &seq, &fits);
    assert!(s.mpjpe_mean_m < 0.04, "MPJPE {}", s.mpjpe_mean_m);
    assert!(s.pa_mpjpe_mean_m < 0.03, "PA-MPJPE {}", s.pa_mpjpe_mean_m);
    assert!(errs.iter().all(|e| e.mpjpe_m < 0.08), "a frame above 8 cm");
    // The camera error leaves the absolute position uncertain, but not wildly.
    assert!(s.root_error_mean_m < 0.8, "root {}", s.root_error_mean_m);
    assert!(fits.iter().all(|f| !f.low_confidence || f.informative_views < 2));
}

#[test]
fn camera_refinement_reduces_root_error_against_logged_poses() {
    let m = BodyModel::embedded_default();
    let prior = held_out_prior(&m);
    // The person stands on known ground (ENU z = 0), in both runs.
    let with_ground = FitConfig {
        ground_height_enu_m: Some(0.0),
        ..Default::default()
    };
    let (mut mpjpe_refined, mut mpjpe_logged) = (0.0, 0.0);
    for seed in 1..=6 {
        let seq = generate(
            &m,
            &SyntheticConfig {
                num_frames: 6,
                seed,
                ..Default::default()
            },
        );
        let (_, r) = per_frame(&m, &prior, &seq, with_ground.clone(), Solver::LevenbergMarquardt);
        // Logged cameras with and without the ground term (cameras held, the ground can only
        // bend the body): refinement must beat both.
        for logged_cfg in [FitConfig::default(), with_ground.clone()] {
            let ground = logged_cfg.ground_height_enu_m.is_some();
            let cfg = FitConfig {
                refine_cameras: false,
                ..logged_cfg
            };
            let (_, l) = per_frame(&m, &prior, &seq, cfg, Solver::LevenbergMarquardt);
            assert!(
                r.root_error_mean_m < l.root_error_mean_m,
                "seed {seed}: root error refined {} vs logged {} (logged with ground term: {ground})",
                r.root_error_mean_m,
                l.root_error_mean_m
            );
            if !ground {
                mpjpe_logged += l.mpjpe_mean_m;
            }
        }
        // Ground contact pins the fleet's shared vertical error, which refinement alone cannot see.
        let vertical = r.root_error_vertical_mean_m;
        assert!(vertical < 0.05, "seed {seed}: vertical root error {vertical}");
        mpjpe_refined += r.mpjpe_mean_m;
    }
    // Cameras that may move no longer bend the body to fit inconsistent rays.
    assert!(
        mpjpe_refined < 0.8 * mpjpe_logged,
        "MPJPE refined {mpjpe_refined} vs logged {mpjpe_logged}"
    );
}

#[test]
fn without_ground_height_refinement_leaves_the_shared_vertical_error() {
    // The gauge the images cannot see: with no ground term the vertical error is the fleet's.
    let m = BodyModel::embedded_default();
    let prior = held_out_prior(&m);
    let seq = generate(
        &m,
        &SyntheticConfig {
            num_frames: 6,
            seed: 4,
            ..Default::default()
        },
    );
    let (_, free) = per_frame(&m, &prior, &seq, FitConfig::default(), Solver::LevenbergMarquardt);
    let grounded = FitConfig {
        ground_height_enu_m: Some(0.0),
        ..Default::default()
    };
    let (_, pinned) = per_frame(&m, &prior, &seq, grounded, Solver::LevenbergMarquardt);
    let (v_free, v_pinned) = (free.root_error_vertical_mean_m, pinned.root_error_vertical_mean_m);
    assert!(
        v_pinned < 0.5 * v_free,
        "vertical with ground {v_pinned} vs without {v_free}"
    );
}

#[test]
fn sequence_mode_beats_per_frame_and_shares_one_shape() {
    let m = BodyModel::embedded_default();
    let prior = held_out_prior(&m);
    let seq = generate(
        &m,
        &SyntheticConfig {
            num_frames: 24,
            seed: 5,
            view_drop_probability: 0.15,
            single_view_frames: Some((10, 15)),
            ..Default::default()
        },
    );
    let fitter = FrameFitter::new(&m, &prior, FitConfig::default(), 3, Solver::LevenbergMarquardt);
    let pf = summarize(&errors(&m, &seq, &fitter.fit_sequence(&seq.frames)));
    let fits = fit_sequence(&fitter, &seq.frames, &SequenceConfig::default());
    let sq = summarize(&errors(&m, &seq, &fits));
    assert!(
        sq.mpjpe_mean_m < pf.mpjpe_mean_m,
        "sequence {} vs per-frame {}",
        sq.mpjpe_mean_m,
        pf.mpjpe_mean_m
    );
    assert!(sq.pa_mpjpe_mean_m < pf.pa_mpjpe_mean_m);
    let beta = &fits[0].state.shape;
    assert!(
        fits.iter().all(|f| &f.state.shape == beta),
        "one shape for the whole sequence"
    );
    assert!(
        fits[10..15].iter().all(|f| f.low_confidence),
        "single-view frames are flagged"
    );
}

#[test]
fn frames_with_one_or_no_view_do_not_jump() {
    let m = BodyModel::embedded_default();
    let prior = held_out_prior(&m);
    let mut seq = generate(
        &m,
        &SyntheticConfig {
            num_frames: 16,
            seed: 9,
            single_view_frames: Some((5, 9)),
            ..Default::default()
        },
    );
    // Frames 11 and 12 see nothing at all.
    for f in &mut seq.frames[11..13] {
        for v in &mut f.views {
            v.detections.clear();
        }
    }
    let fits =
        FrameFitter::new(&m, &prior, FitConfig::default(), 3, Solver::LevenbergMarquardt).fit_sequence(&seq.frames);
    let e = enu_from_body_model();
    for w in fits.windows(2) {
        let jump = (e * (w[1].state.pose.root_translation_m - w[0].state.pose.root_translation_m)).norm();
        assert!(jump < 0.25, "root jumped {jump} m between frames");
    }
    assert!(fits[5..9].iter().all(|f| f.low_confidence && f.informative_views == 1));
    assert!(
        fits[11..13]
            .iter()
            .all(|f| f.low_confidence && f.informative_views == 0)
    );
    assert_eq!(fits[12].state, fits[10].state, "no data: the last estimate is held");
    let errs = errors(&m, &seq, &fits);
    assert!(
        errs[5..9].iter().all(|x| x.mpjpe_m < 0.1),
        "single-view frames stay plausible"
    );
    // Cold start with no triangulable view gives a flagged rest pose, not a panic.
    let empty = aircap_groundstation::fit::FrameObservation {
        timestamp: seq.frames[0].timestamp,
        views: vec![],
    };
    let fit =
        FrameFitter::new(&m, &prior, FitConfig::default(), 3, Solver::LevenbergMarquardt).fit(&empty, None, vec![]);
    assert!(fit.low_confidence && fit.cost.is_nan());
}

#[test]
fn adam_schedule_runs_on_the_same_objective() {
    let m = BodyModel::embedded_default();
    let prior = held_out_prior(&m);
    let seq = generate(
        &m,
        &SyntheticConfig {
            num_frames: 3,
            seed: 2,
            ..Default::default()
        },
    );
    let schedule = AdamSchedule {
        iterations_first: 300,
        ..AdamSchedule::scaled()
    };
    let (_, adam) = per_frame(&m, &prior, &seq, FitConfig::default(), Solver::Adam(schedule));
    let (_, lm) = per_frame(&m, &prior, &seq, FitConfig::default(), Solver::LevenbergMarquardt);
    assert!(adam.mpjpe_mean_m < 0.08, "Adam MPJPE {}", adam.mpjpe_mean_m);
    assert!(
        lm.mpjpe_mean_m <= adam.mpjpe_mean_m * 1.2,
        "LM {} vs Adam {}",
        lm.mpjpe_mean_m,
        adam.mpjpe_mean_m
    );
}
