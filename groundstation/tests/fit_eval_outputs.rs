//! Table-1-style text/CSV and the PNG plots from a small synthetic run.

use aircap_body::BodyModel;
use aircap_groundstation::fit::eval::plots::{plot_error_over_time, plot_root_boxplots};
use aircap_groundstation::fit::eval::table::{csv_table, text_table};
use aircap_groundstation::fit::eval::{frame_errors, summarize};
use aircap_groundstation::fit::prior::GaussianPosePrior;
use aircap_groundstation::fit::synthetic::{SyntheticConfig, generate};
use aircap_groundstation::fit::{FitConfig, FrameFitter, Solver};

#[test]
fn tables_and_plots_are_written() {
    let m = BodyModel::embedded_default();
    let prior = GaussianPosePrior::default_procedural();
    let seq = generate(
        &m,
        &SyntheticConfig {
            num_frames: 6,
            seed: 4,
            ..Default::default()
        },
    );
    let fits =
        FrameFitter::new(&m, &prior, FitConfig::default(), 3, Solver::LevenbergMarquardt).fit_sequence(&seq.frames);
    let errs: Vec<_> = fits
        .iter()
        .zip(&seq.truth)
        .map(|(f, t)| frame_errors(&m, &f.state, &t.pose, &seq.shape, f.keypoints, f.low_confidence))
        .collect();
    let s = summarize(&errs);
    let text = text_table(&[("lm", &s)]);
    assert!(text.contains("L_Elbow") && text.contains("MPJPE"), "{text}");
    assert_eq!(text.lines().count(), 1 + 24 + 6);
    let csv = csv_table(&[("lm", &s)]);
    assert!(csv.starts_with("method,joint,e_jp_m,e_ja_deg\n"));
    assert_eq!(csv.lines().count(), 1 + 24 + 6);
    assert!(csv.contains("lm,summary,mpjpe_m,"));

    let dir = tempfile::tempdir().unwrap();
    let over_time = dir.path().join("error_over_time.png");
    let boxes = dir.path().join("root_boxplot.png");
    plot_error_over_time(&over_time, &[("lm", &errs)]).unwrap();
    plot_root_boxplots(&boxes, &[("lm", &errs), ("again", &errs)]).unwrap();
    for p in [over_time, boxes] {
        let bytes = std::fs::read(&p).unwrap();
        assert!(bytes.len() > 1000 && bytes.starts_with(b"\x89PNG"), "{}", p.display());
    }
}
