//! The synthetic 3-camera sequence fitted by per-frame LM, sequence mode and the Adam baseline;
//! writes the Table-1-style text/CSV and the plots (error over time, root-error box plots).
//!
//! `cargo run -p aircap-groundstation --example fit_synthetic -- [OUT_DIR] [FRAMES]`
//! (defaults: `docs/`, 60 frames). Output names: `fitting-table.txt`, `fitting-table.csv`,
//! `fitting-error-over-time.png`, `fitting-root-error.png`.

use std::path::PathBuf;

use aircap_body::BodyModel;
use aircap_groundstation::fit::adam::AdamSchedule;
use aircap_groundstation::fit::eval::plots::{plot_error_over_time, plot_root_boxplots};
use aircap_groundstation::fit::eval::table::{csv_table, text_table};
use aircap_groundstation::fit::eval::{FrameErrors, frame_errors, summarize};
use aircap_groundstation::fit::prior::GaussianPosePrior;
use aircap_groundstation::fit::sequence::{SequenceConfig, fit_sequence};
use aircap_groundstation::fit::synthetic::{SyntheticConfig, generate};
use aircap_groundstation::fit::{FitConfig, FrameFit, FrameFitter, Solver};

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let manifest = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let out = args
        .next()
        .map(PathBuf::from)
        .unwrap_or_else(|| manifest.join("../docs"));
    let frames: usize = args.next().map(|s| s.parse()).transpose()?.unwrap_or(60);
    std::fs::create_dir_all(&out)?;

    let model = BodyModel::embedded_default();
    let (prior, _) = GaussianPosePrior::default_for_model(&model, &manifest.join("../models/cache"));
    let cfg = SyntheticConfig {
        num_frames: frames,
        seed: 21,
        // A stretch seen by one camera only, to show the low-view behaviour (paper Fig. 4).
        single_view_frames: Some((frames / 2, frames / 2 + 6)),
        ..Default::default()
    };
    let seq = generate(&model, &cfg);
    // The synthetic person walks on flat ground at ENU z = 0: the ground-contact term is on.
    let grounded = FitConfig {
        ground_height_enu_m: Some(0.0),
        ..Default::default()
    };
    let fitter = |solver| FrameFitter::new(&model, &prior, grounded.clone(), 3, solver);
    let score = |fits: &[FrameFit]| -> Vec<FrameErrors> {
        fits.iter()
            .zip(&seq.truth)
            .map(|(f, t)| frame_errors(&model, &f.state, &t.pose, &seq.shape, f.keypoints, f.low_confidence))
            .collect()
    };
    let lm = score(&fitter(Solver::LevenbergMarquardt).fit_sequence(&seq.frames));
    let sequence = score(&fit_sequence(
        &fitter(Solver::LevenbergMarquardt),
        &seq.frames,
        &SequenceConfig::default(),
    ));
    let adam = score(&fitter(Solver::Adam(AdamSchedule::scaled())).fit_sequence(&seq.frames));
    let no_ground = score(
        &FrameFitter::new(&model, &prior, FitConfig::default(), 3, Solver::LevenbergMarquardt)
            .fit_sequence(&seq.frames),
    );
    let logged = score(
        &FrameFitter::new(
            &model,
            &prior,
            // The plain logged-pose fit (no refinement, no ground term), the baseline to beat.
            FitConfig {
                refine_cameras: false,
                ..Default::default()
            },
            3,
            Solver::LevenbergMarquardt,
        )
        .fit_sequence(&seq.frames),
    );
    let methods: [(&str, &[FrameErrors]); 5] = [
        ("LM per frame", &lm),
        ("LM sequence", &sequence),
        ("Adam (paper schedule)", &adam),
        ("LM, logged cameras", &logged),
        ("LM, no ground height", &no_ground),
    ];
    let summaries: Vec<_> = methods.iter().map(|(n, e)| (*n, summarize(e))).collect();
    let refs: Vec<(&str, &_)> = summaries.iter().map(|(n, s)| (*n, s)).collect();
    let header = format!(
        "Synthetic: {frames} frames, 3 cameras at 8 m altitude / 8 m distance, procedural walk 1.2 m/s, \
         Halpe-26 + BODY_25, 4 px noise, 3 % outliers, 0.5 m / 2 deg camera error,\n\
         ground height known (ENU z = 0) except in \"logged cameras\" and \"no ground height\";\n\
         frames {}..{} seen by one camera only. Pose prior: {}.\n\
         e_jp: per-joint position error, pelvis aligned, global position and rotation zeroed (m); \
         e_ja: per-joint angle error (deg).\n\n",
        frames / 2,
        frames / 2 + 6,
        prior.source
    );
    std::fs::write(out.join("fitting-table.txt"), header + &text_table(&refs))?;
    std::fs::write(out.join("fitting-table.csv"), csv_table(&refs))?;
    plot_error_over_time(&out.join("fitting-error-over-time.png"), &methods[..3])?;
    plot_root_boxplots(&out.join("fitting-root-error.png"), &methods)?;
    for (n, s) in &summaries {
        println!(
            "{n:<24} MPJPE {:.3} m  PA-MPJPE {:.3} m  root mean {:.3} m (vertical {:.3} m)",
            s.mpjpe_mean_m, s.pa_mpjpe_mean_m, s.root_error_mean_m, s.root_error_vertical_mean_m
        );
    }
    println!("wrote {}", out.display());
    Ok(())
}
