//! VPoser as the active pose prior: a VPoser-layout `.npz` with random weights (generated here,
//! same keys and shapes as the published v2 state dict) is loaded, its Jacobian checked, and a fit
//! in its latent space converges on synthetic data whose body poses were decoded by that same
//! decoder (so the prior is consistent with the data).

use std::fs::File;

use aircap_body::{BodyModel, MotionClip};
use aircap_groundstation::fit::adam::AdamSchedule;
use aircap_groundstation::fit::eval::{frame_errors, summarize};
use aircap_groundstation::fit::latent::{LatentPose, LatentProblem};
use aircap_groundstation::fit::objective::{FrameProblem, Objective};
use aircap_groundstation::fit::prior::GaussianPosePrior;
use aircap_groundstation::fit::prior::vposer::{LATENT_DIM, VPoserDecoder};
use aircap_groundstation::fit::sequence::{SequenceConfig, fit_sequence};
use aircap_groundstation::fit::synthetic::{SyntheticConfig, SyntheticSequence, generate};
use aircap_groundstation::fit::{FitConfig, FrameFitter, Layout, Solver};
use ndarray::{Array1, Array2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// A random decoder in the v2 layout, written to `dir`: small weights, output biases at the
/// identity's 6D so that z = 0 decodes to the rest pose and |z| ≈ 1 to moderate rotations.
fn write_random_vposer(dir: &std::path::Path) -> std::path::PathBuf {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let n = Normal::new(0.0, 1.0).unwrap();
    let path = dir.join("vposer_v2_random.npz");
    let mut w = ndarray_npy::NpzWriter::new(File::create(&path).unwrap());
    let dims = [(512, 32, 1.0), (512, 512, 1.0), (126, 512, 0.35)];
    for (k, (o, i, gain)) in ["decoder_net.0", "decoder_net.3", "decoder_net.5"].iter().zip(dims) {
        let scale = gain / (i as f64).sqrt();
        let wa = Array2::from_shape_fn((o, i), |_| (n.sample(&mut rng) * scale) as f32);
        let ba = if o == 126 {
            Array1::from_shape_fn(o, |r| [1.0f32, 0.0, 0.0, 1.0, 0.0, 0.0][r % 6])
        } else {
            Array1::from_shape_fn(o, |_| (n.sample(&mut rng) * 0.1) as f32)
        };
        w.add_array(format!("{k}.weight"), &wa).unwrap();
        w.add_array(format!("{k}.bias"), &ba).unwrap();
    }
    w.finish().unwrap();
    path
}

/// The procedural walk's root path and global orientation, with joints 1…21 decoded from a
/// smooth latent trajectory.
fn decoded_motion(decoder: &VPoserDecoder, frames: usize, fps: f64) -> (MotionClip, Vec<[f64; LATENT_DIM]>) {
    let walk = MotionClip::procedural_walk(1.2);
    let mut zs = Vec::new();
    let clip_frames = (0..frames)
        .map(|f| {
            let t = f as f64 / fps;
            let z: [f64; LATENT_DIM] = std::array::from_fn(|k| 0.8 * (1.3 * t + 0.9 * k as f64).sin());
            let mut pose = walk.sample(t, aircap_body::Playback::LoopAdvancing);
            for (j, w) in decoder.decode(&z).into_iter().enumerate() {
                pose.joint_axis_angle[1 + j] = w;
            }
            zs.push(z);
            pose
        })
        .collect();
    (
        MotionClip {
            name: "vposer-decoded".into(),
            fps,
            frames: clip_frames,
        },
        zs,
    )
}

fn sequence(m: &BodyModel, decoder: &VPoserDecoder, frames: usize) -> SyntheticSequence {
    let (clip, _) = decoded_motion(decoder, frames + 1, 30.0);
    generate(
        m,
        &SyntheticConfig {
            num_frames: frames,
            seed: 21,
            motion: Some(clip),
            ..Default::default()
        },
    )
}

#[test]
fn generated_vposer_npz_loads_and_its_latent_objective_gradient_matches_differences() {
    let dir = tempfile::tempdir().unwrap();
    let decoder = VPoserDecoder::load_npz(&write_random_vposer(dir.path())).unwrap();
    let z: [f64; LATENT_DIM] = std::array::from_fn(|k| 0.5 * (k as f64).cos());
    let theta = decoder.decode(&z);
    assert_eq!(theta.len(), 21);
    assert!(theta.iter().any(|w| w.norm() > 0.1), "the decoder does something");

    let m = BodyModel::embedded_default();
    let seq = sequence(&m, &decoder, 1);
    let prior = GaussianPosePrior::default_procedural();
    let cfg = FitConfig::default();
    let layout = Layout {
        num_joints: m.num_joints(),
        num_shape: m.num_shape(),
        num_cameras: 3,
    };
    let mut problem = FrameProblem::new(&m, &seq.frames[0], &cfg, &prior, layout);
    problem.use_latent_pose();
    let lp = LatentProblem::new(
        &problem,
        LatentPose {
            decoder: &decoder,
            weight_latent: 0.5,
        },
    );
    // Near, not at, the truth so that residuals and gradient are non-trivial.
    let mut truth = layout.pack(&aircap_groundstation::fit::FrameState {
        pose: seq.truth[0].pose.clone(),
        shape: seq.shape.clone(),
        cameras: vec![Default::default(); 3],
        latent: vec![],
    });
    truth[0] += 0.03;
    let z0: Vec<f64> = z.iter().map(|v| v * 0.7).collect();
    let y = lp.reduce(&truth, &z0);
    assert_eq!(y.len(), layout.len() - 63 + LATENT_DIM);
    let g = lp.evaluate(&y, false).gradient();
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    for i in 0..y.len() {
        let (mut yp, mut ym) = (y.clone(), y.clone());
        yp[i] += h;
        ym[i] -= h;
        let fd = (lp.cost(&yp) - lp.cost(&ym)) / (2.0 * h);
        worst = worst.max((fd - g[i]).abs() / (1.0 + fd.abs()));
    }
    assert!(worst < 1e-4, "worst relative gradient error {worst}");
    assert!(
        g.rows(y.len() - LATENT_DIM, LATENT_DIM).amax() > 1e-3,
        "latent gradient not trivial"
    );
}

#[test]
fn latent_fit_converges_on_data_decoded_by_the_same_vposer() {
    let dir = tempfile::tempdir().unwrap();
    let decoder = VPoserDecoder::load_npz(&write_random_vposer(dir.path())).unwrap();
    let m = BodyModel::embedded_default();
    let seq = sequence(&m, &decoder, 10);
    let prior = GaussianPosePrior::default_procedural();
    let latent = LatentPose {
        decoder: &decoder,
        weight_latent: 0.05,
    };
    let run = |solver: Solver, vposer: bool| {
        let mut fitter = FrameFitter::new(&m, &prior, FitConfig::default(), 3, solver);
        if vposer {
            fitter = fitter.with_vposer(latent);
        }
        let fits = fitter.fit_sequence(&seq.frames);
        let errs: Vec<_> = fits
            .iter()
            .zip(&seq.truth)
            .map(|(f, t)| frame_errors(&m, &f.state, &t.pose, &seq.shape, f.keypoints, f.low_confidence))
            .collect();
        (fits, summarize(&errs))
    };
    let (fits, lm) = run(Solver::LevenbergMarquardt, true);
    let (_, adam) = run(Solver::Adam(AdamSchedule::scaled()), true);
    let (_, gauss) = run(Solver::LevenbergMarquardt, false);
    eprintln!(
        "MPJPE m: VPoser LM {:.4}, VPoser Adam {:.4}, Gaussian LM {:.4}; PA {:.4}",
        lm.mpjpe_mean_m, adam.mpjpe_mean_m, gauss.mpjpe_mean_m, lm.pa_mpjpe_mean_m
    );
    assert!(fits.iter().all(|f| f.state.latent.len() == LATENT_DIM));
    // The decoded joints of the answer are the decoding of its latent.
    let z: [f64; LATENT_DIM] = fits[5].state.latent.clone().try_into().unwrap();
    let dec = decoder.decode(&z);
    assert!((fits[5].state.pose.joint_axis_angle[4] - dec[3]).norm() < 1e-12);
    assert!(lm.mpjpe_mean_m < 0.04, "VPoser LM MPJPE {}", lm.mpjpe_mean_m);
    assert!(lm.pa_mpjpe_mean_m < 0.03, "VPoser LM PA-MPJPE {}", lm.pa_mpjpe_mean_m);
    assert!(adam.mpjpe_mean_m < 0.06, "VPoser Adam MPJPE {}", adam.mpjpe_mean_m);

    // Sequence mode runs on the latent parameterisation too (one β, temporal anchors chain-ruled).
    let fitter = FrameFitter::new(&m, &prior, FitConfig::default(), 3, Solver::LevenbergMarquardt).with_vposer(latent);
    let seq_fits = fit_sequence(&fitter, &seq.frames, &SequenceConfig::default());
    let seq_errs: Vec<_> = seq_fits
        .iter()
        .zip(&seq.truth)
        .map(|(f, t)| frame_errors(&m, &f.state, &t.pose, &seq.shape, f.keypoints, f.low_confidence))
        .collect();
    let sm = summarize(&seq_errs);
    eprintln!("VPoser sequence MPJPE {:.4}", sm.mpjpe_mean_m);
    assert!(
        seq_fits.windows(2).all(|w| w[0].state.shape == w[1].state.shape),
        "one β"
    );
    assert!(sm.mpjpe_mean_m < 0.04, "VPoser sequence MPJPE {}", sm.mpjpe_mean_m);
}
