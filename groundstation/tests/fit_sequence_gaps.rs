//! Sequence mode on a recording that starts with frames the per-frame pass cannot fit (one
//! view, nothing to triangulate, no history) — what the offline job meets when one MAV's camera
//! sees the person first. Those frames must start the sweeps from their fitted neighbours, not
//! from the rest pose at the origin (before the fix: a 12 m root error in a hil session).

use aircap_body::BodyModel;
use aircap_body::frames::enu_from_body_model;
use aircap_groundstation::fit::prior::GaussianPosePrior;
use aircap_groundstation::fit::sequence::{SequenceConfig, fit_sequence};
use aircap_groundstation::fit::synthetic::{SyntheticConfig, generate};
use aircap_groundstation::fit::{FitConfig, FrameFitter, Solver};

#[test]
fn unfittable_first_frames_start_from_their_neighbours_in_sequence_mode() {
    let m = BodyModel::embedded_default();
    let cache = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/cache");
    let (prior, _) = GaussianPosePrior::default_for_model(&m, &cache);
    let seq = generate(
        &m,
        &SyntheticConfig {
            num_frames: 14,
            seed: 21,
            single_view_frames: Some((0, 3)),
            ..Default::default()
        },
    );
    let fitter = FrameFitter::new(&m, &prior, FitConfig::default(), 3, Solver::LevenbergMarquardt);
    let per_frame = fitter.fit_sequence(&seq.frames);
    assert!(
        per_frame[..3].iter().all(|f| f.cost.is_nan()),
        "the premise: one view and no history cannot be cold-started"
    );
    let fits = fit_sequence(&fitter, &seq.frames, &SequenceConfig::default());
    let e = enu_from_body_model();
    for (t, (f, truth)) in fits.iter().zip(&seq.truth).enumerate() {
        let root_error_m = (e * (f.state.pose.root_translation_m - truth.pose.root_translation_m)).norm();
        assert!(root_error_m < 0.5, "frame {t}: root {root_error_m:.2} m from the truth");
    }
}
