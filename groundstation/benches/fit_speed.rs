//! Per-frame LM vs the paper's Adam schedule on the same synthetic inputs: frames per second on
//! one core and the accuracy of each. `cargo bench -p aircap-groundstation --bench fit_speed`.
//! `FIT_BENCH_FRAMES=N` sets the length; `FIT_BENCH_LM_ONLY=1` runs only the per-frame LM row,
//! `FIT_BENCH_REPEAT=N` times (min and median printed: on a shared machine the min is the
//! least disturbed run).

use std::time::Instant;

use aircap_body::BodyModel;
use aircap_groundstation::fit::adam::AdamSchedule;
use aircap_groundstation::fit::eval::{frame_errors, summarize};
use aircap_groundstation::fit::latent::LatentPose;
use aircap_groundstation::fit::prior::GaussianPosePrior;
use aircap_groundstation::fit::prior::vposer::VPoserDecoder;
use aircap_groundstation::fit::sequence::{SequenceConfig, fit_sequence};
use aircap_groundstation::fit::synthetic::{SyntheticConfig, generate};
use aircap_groundstation::fit::{FitConfig, FrameFit, FrameFitter, Solver};
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

fn random_vposer() -> VPoserDecoder {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let n = Normal::new(0.0, 1.0).unwrap_or_else(|_| unreachable!());
    let mut layer = |o: usize, i: usize, gain: f64| {
        let scale = gain / (i as f64).sqrt();
        let w = DMatrix::from_fn(o, i, |_, _| n.sample(&mut rng) * scale);
        let b = if o == 126 {
            DVector::from_fn(o, |r, _| [1.0, 0.0, 0.0, 1.0, 0.0, 0.0][r % 6])
        } else {
            DVector::from_fn(o, |_, _| n.sample(&mut rng) * 0.1)
        };
        (w, b)
    };
    let layers = [layer(512, 32, 1.0), layer(512, 512, 1.0), layer(126, 512, 0.35)];
    VPoserDecoder::from_layers(layers, 0.01).unwrap_or_else(|| unreachable!("shapes are right"))
}

fn main() {
    let frames: usize = std::env::var("FIT_BENCH_FRAMES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(60);
    let model = BodyModel::embedded_default();
    let cache = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/cache");
    let (prior, _) = GaussianPosePrior::default_for_model(&model, &cache);
    println!("pose prior: {}", prior.source);
    let seq = generate(
        &model,
        &SyntheticConfig {
            num_frames: frames,
            seed: 21,
            view_drop_probability: 0.05,
            ..Default::default()
        },
    );
    println!(
        "synthetic: {frames} frames, 3 cameras, Halpe-26 + BODY_25, 4 px noise, 3 % outliers, 0.5 m / 2° camera error"
    );
    println!(
        "{:<22} {:>10} {:>12} {:>12} {:>9} {:>9} {:>9}",
        "method", "first s", "later s/fr", "later fr/s", "MPJPE m", "PA m", "root m"
    );
    let run = |name: &str, f: &dyn Fn() -> Vec<FrameFit>| {
        let t0 = Instant::now();
        let fits = f();
        let total = t0.elapsed().as_secs_f64();
        let errs: Vec<_> = fits
            .iter()
            .zip(&seq.truth)
            .map(|(fi, t)| frame_errors(&model, &fi.state, &t.pose, &seq.shape, fi.keypoints, fi.low_confidence))
            .collect();
        let s = summarize(&errs);
        println!(
            "{name:<22} {:>10} {:>12.4} {:>12.1} {:>9.3} {:>9.3} {:>9.3}",
            "-",
            total / frames as f64,
            frames as f64 / total,
            s.mpjpe_mean_m,
            s.pa_mpjpe_mean_m,
            s.root_error_mean_m
        );
    };
    // The synthetic person walks on flat ground at ENU z = 0 (ground-contact term on).
    let grounded = FitConfig {
        ground_height_enu_m: Some(0.0),
        ..Default::default()
    };
    let fitter = |solver| FrameFitter::new(&model, &prior, grounded.clone(), 3, solver);
    // First frame (cold start) timed on its own, then the whole sequence.
    // VPoser rows: speed only. No real weights ship, so the decoder is random (identity output
    // bias) and cannot represent the walk: its accuracy here means nothing and is not printed.
    let decoder = random_vposer();
    let lm_only = std::env::var("FIT_BENCH_LM_ONLY").is_ok_and(|v| v == "1");
    let repeat: usize = std::env::var("FIT_BENCH_REPEAT")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1)
        .max(1);
    for (name, solver, vposer) in [
        ("LM (ours)", Solver::LevenbergMarquardt, false),
        ("Adam literal", Solver::Adam(AdamSchedule::default()), false),
        ("Adam scaled", Solver::Adam(AdamSchedule::scaled()), false),
        ("LM + VPoser latent", Solver::LevenbergMarquardt, true),
        ("Adam scaled + VPoser", Solver::Adam(AdamSchedule::scaled()), true),
    ] {
        if lm_only && (vposer || solver != Solver::LevenbergMarquardt) {
            continue;
        }
        let mut f = fitter(solver);
        if vposer {
            f = f.with_vposer(LatentPose {
                decoder: &decoder,
                weight_latent: 0.05,
            });
        }
        let reps = if solver == Solver::LevenbergMarquardt && !vposer {
            repeat
        } else {
            1
        };
        let mut later_runs = Vec::with_capacity(reps);
        let mut first_s = 0.0;
        let mut fits = Vec::new();
        for _ in 0..reps {
            let t0 = Instant::now();
            let first = f.fit(&seq.frames[0], None, Vec::new());
            first_s = t0.elapsed().as_secs_f64();
            let t1 = Instant::now();
            fits = vec![first];
            for obs in &seq.frames[1..] {
                let prev = fits.iter().rev().find(|x| x.cost.is_finite()).map(|x| x.state.clone());
                fits.push(f.fit(obs, prev.as_ref(), Vec::new()));
            }
            later_runs.push(t1.elapsed().as_secs_f64() / (frames - 1).max(1) as f64);
        }
        later_runs.sort_by(f64::total_cmp);
        let later_s = later_runs[0];
        if reps > 1 {
            println!(
                "{name}: {reps} runs, later s/frame min {:.5} median {:.5} max {:.5}",
                later_runs[0],
                later_runs[reps / 2],
                later_runs[reps - 1]
            );
        }
        let errs: Vec<_> = fits
            .iter()
            .zip(&seq.truth)
            .map(|(fi, t)| frame_errors(&model, &fi.state, &t.pose, &seq.shape, fi.keypoints, fi.low_confidence))
            .collect();
        let s = summarize(&errs);
        if vposer {
            println!(
                "{name:<22} {first_s:>10.4} {later_s:>12.5} {:>12.1}       n/a       n/a       n/a",
                1.0 / later_s
            );
            continue;
        }
        println!(
            "{name:<22} {first_s:>10.4} {later_s:>12.5} {:>12.1} {:>9.3} {:>9.3} {:>9.3}",
            1.0 / later_s,
            s.mpjpe_mean_m,
            s.pa_mpjpe_mean_m,
            s.root_error_mean_m
        );
    }
    if lm_only {
        return;
    }
    let lm = fitter(Solver::LevenbergMarquardt);
    run("LM sequence (3 sweeps)", &|| {
        fit_sequence(&lm, &seq.frames, &SequenceConfig::default())
    });
    let no_ground = FrameFitter::new(&model, &prior, FitConfig::default(), 3, Solver::LevenbergMarquardt);
    run("LM, no ground height", &|| no_ground.fit_sequence(&seq.frames));
    let logged = FrameFitter::new(
        &model,
        &prior,
        FitConfig {
            refine_cameras: false,
            ..Default::default()
        },
        3,
        Solver::LevenbergMarquardt,
    );
    run("LM, logged cameras", &|| logged.fit_sequence(&seq.frames));
    println!("reference PyTorch Adam baseline (aircap.md): 1.39 s/frame later frames, 15.7 s first frame, 1 thread");
}
