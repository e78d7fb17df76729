//! Landmark offsets that follow β (issue 12) in the fit, on the prepared anny body (mesh
//! regressors; `models/cache`, required): the filmed person's nose, eyes, ears, toes and heels
//! are the mesh's at their shape (`generate` uses `keypoint_sources_at`), and with a known shape
//! the fit's model puts them there too, so a known body pins the rig's scale as on the embedded
//! body (`fit_refinement::a_known_shape_corrects_the_rig_scale`). Prints the numbers with
//! `cargo test --workspace --test fit_shaped_landmarks -j2 -- --nocapture`.

use aircap_body::BodyModel;
use aircap_body::keypoints::KeypointLayout;
use aircap_groundstation::fit::eval::rig_errors;
use aircap_groundstation::fit::prior::GaussianPosePrior;
use aircap_groundstation::fit::reprojection::{median, pixel_errors};
use aircap_groundstation::fit::synthetic::{SyntheticConfig, generate};
use aircap_groundstation::fit::{FitConfig, FrameFitter, Solver};
use aircap_protocol::frames::CameraPose;

fn anny() -> BodyModel {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/cache/body/anny_smpl_layout_lowres.npz");
    assert!(
        path.is_file(),
        "{} is missing: run scripts/prepare-models.sh (scripts/setup.sh runs it) to prepare the anny body",
        path.display()
    );
    BodyModel::load_smpl_npz(&path).expect("the prepared anny body loads")
}

/// Four cameras 4 m from the person at 2.5 m (the indoor rig), logged poses off by
/// ≈ 0.5 m / 2°, BlazePose-33 without bias, a clearly non-mean body (β ~ N(0, 1.2²)).
fn scene(seed: u64) -> SyntheticConfig {
    SyntheticConfig {
        seed,
        num_frames: 6,
        num_cameras: 4,
        distance_m: 4.0,
        altitude_m: 2.5,
        detectors: vec![KeypointLayout::MediaPipe33],
        shape_std: 1.2,
        ..Default::default()
    }
}

/// Bounds: the scale error after refinement with the known shape below 1.5 % and at most half
/// the logged one (as on the embedded body: 1.0–1.2 % there), and the median pixel error of the
/// fit at most 1.5 × the detector noise (4 px, Gaussian: median ≈ 1.18 σ ≈ 4.7 px per keypoint;
/// 6 px allows the pose prior's pull). Measured in docs/fitting.md.
#[test]
fn known_shape_pins_the_rig_scale_with_shaped_landmarks() {
    let m = anny();
    let cache = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/cache");
    let p = GaussianPosePrior::default_for_model(&m, &cache).0;
    for seed in [1u64, 2, 3] {
        let seq = generate(&m, &scene(seed));
        let cfg = FitConfig {
            known_shape: Some(seq.shape.0.clone()),
            ..Default::default()
        };
        let fits = FrameFitter::new(&m, &p, cfg.clone(), 4, Solver::LevenbergMarquardt).fit_sequence(&seq.frames);
        let mut logged = Vec::new();
        let mut refined = Vec::new();
        let mut px = Vec::new();
        for ((obs, fit), truth) in seq.frames.iter().zip(&fits).zip(&seq.truth) {
            px.extend(pixel_errors(&m, &fit.state, obs, cfg.min_confidence));
            if obs.views.iter().any(|v| v.detections.is_empty()) {
                continue;
            }
            let l: Vec<CameraPose> = obs.views.iter().map(|v| v.logged_pose).collect();
            let r: Vec<CameraPose> = obs
                .views
                .iter()
                .map(|v| fit.state.cameras[v.camera].apply(&v.logged_pose))
                .collect();
            logged.push(rig_errors(&l, &truth.camera_poses).scale_ratio);
            refined.push(rig_errors(&r, &truth.camera_poses).scale_ratio);
        }
        assert!(!logged.is_empty(), "seed {seed}: no frame with every camera");
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let (before, after) = ((mean(&logged) - 1.0).abs(), (mean(&refined) - 1.0).abs());
        let med_px = median(px);
        eprintln!(
            "seed {seed}: |β| max {:.2}, scale logged {:.4} → refined {:.4}, median pixel error {med_px:.2} px",
            seq.shape.0.iter().fold(0.0f64, |a, b| a.max(b.abs())),
            mean(&logged),
            mean(&refined)
        );
        assert!(after < 0.015, "seed {seed}: scale error {after}");
        assert!(
            after < 0.5 * before || after < 0.005,
            "seed {seed}: scale error {after} vs logged {before}"
        );
        assert!(med_px < 6.0, "seed {seed}: median pixel error {med_px} px");
    }
}

/// A free β (no known shape): the fit's mesh landmarks follow its current β
/// (`FitConfig::landmarks_follow_shape`, the default) instead of sitting at their β = 0 offsets.
/// Same scene; per-frame LM. Measured (β = 0 offsets → following β): MPJPE 33.4 → 33.0,
/// 17.0 → 16.4, 37.9 → 37.8 mm; mean pixel error 6.77 → 6.67, 7.51 → 7.33, 7.78 → 7.78 px (only
/// face and feet move with β, ≤ 2 cm). Bounds: summed MPJPE and mean pixel error lower, no seed
/// worse by more than 0.5 mm / 0.05 px.
#[test]
fn free_shape_fit_with_landmarks_that_follow_beta() {
    use aircap_groundstation::fit::eval::{frame_errors, summarize};
    let m = anny();
    let cache = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/cache");
    let p = GaussianPosePrior::default_for_model(&m, &cache).0;
    let mut sums = [[0.0f64; 3]; 2];
    let mut per_seed = Vec::new();
    for seed in [1u64, 2, 3] {
        let seq = generate(&m, &scene(seed));
        for (i, follow) in [false, true].into_iter().enumerate() {
            let cfg = FitConfig {
                landmarks_follow_shape: follow,
                ..Default::default()
            };
            let fits = FrameFitter::new(&m, &p, cfg.clone(), 4, Solver::LevenbergMarquardt).fit_sequence(&seq.frames);
            let mut px = Vec::new();
            for (obs, fit) in seq.frames.iter().zip(&fits) {
                px.extend(pixel_errors(&m, &fit.state, obs, cfg.min_confidence));
            }
            let errs: Vec<_> = fits
                .iter()
                .zip(&seq.truth)
                .map(|(f, t)| frame_errors(&m, &f.state, &t.pose, &seq.shape, f.keypoints, f.low_confidence))
                .collect();
            let s = summarize(&errs);
            let mean_px = px.iter().sum::<f64>() / px.len() as f64;
            eprintln!(
                "seed {seed}, landmarks follow β: {follow}: MPJPE {:.4} m, PA-MPJPE {:.4} m, mean pixel error {mean_px:.3} px, median {:.3} px",
                s.mpjpe_mean_m,
                s.pa_mpjpe_mean_m,
                median(px.clone())
            );
            sums[i][0] += s.mpjpe_mean_m;
            sums[i][1] += s.pa_mpjpe_mean_m;
            sums[i][2] += mean_px;
            per_seed.push((seed, follow, s.mpjpe_mean_m, mean_px));
        }
    }
    eprintln!("sums (β = 0 offsets / following β): {sums:?}");
    for pair in per_seed.chunks(2) {
        let [(seed, _, mpjpe_fixed, px_fixed), (_, _, mpjpe_follow, px_follow)] = pair else {
            unreachable!("two runs per seed")
        };
        assert!(
            mpjpe_follow < &(mpjpe_fixed + 5e-4),
            "seed {seed}: MPJPE {mpjpe_follow} vs {mpjpe_fixed}"
        );
        assert!(
            px_follow < &(px_fixed + 0.05),
            "seed {seed}: pixel error {px_follow} vs {px_fixed}"
        );
    }
    assert!(sums[1][0] < sums[0][0], "summed MPJPE {} vs {}", sums[1][0], sums[0][0]);
    assert!(
        sums[1][2] < sums[0][2],
        "summed pixel error {} vs {}",
        sums[1][2],
        sums[0][2]
    );
}
