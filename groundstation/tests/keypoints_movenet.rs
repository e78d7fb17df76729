//! Real-model tests of the second keypoint family, MoveNet single-pose Thunder (COCO-17), on
//! the real photograph of `models/photos.toml` and on hil-rendered views of the anny body
//! posed by DeepMimic clips, through the same [`KeypointDetector`] shape as BlazePose (a person
//! box in, keypoints with per-joint confidence out). They need `scripts/prepare-models.sh`;
//! without the models they FAIL, unless `AIRCAP_ALLOW_MISSING_MODELS=1`.
//!
//! Bounds (the 12 COCO keypoints that are SMPL joints, relative to the true box height h):
//! figures ≥ 100 px: per view median < 8 %, every joint < 20 %, pooled median < 5 %; ~60 px
//! figures: per view median < 15 %, every joint < 35 %, pooled median < 10 %. BlazePose's
//! measured 1.8 % / 4.6 % pooled (keypoints_real_models.rs) with 6/15/4 % bounds; MoveNet's are
//! looser by 2 points because COCO annotates hips and shoulders further from the SMPL joint
//! centres than MediaPipe does, and these bounds were set before a measurement on this machine
//! (the run prints every view's numbers: tighten them from that). A swapped side or a limb on the
//! wrong bone still fails them (≥ 10 % on large figures, ~20 % on any).
//! On the photograph (measured in Python with the same crop, ONNX Runtime): nose 0.81, shoulders
//! 0.65 / 0.82 confidence.

#[path = "../examples/support/eval.rs"]
mod eval;
#[path = "../examples/support/photos.rs"]
mod photos;
#[path = "../examples/support/scene.rs"]
mod scene;

use aircap_body::keypoints::KeypointLayout;
use aircap_groundstation::keypoints2d::{
    BlazePose, KeypointConfig, KeypointDetector, ModelFiles, MoveNet, MoveNetConfig, PersonKeypoints,
};
use aircap_perception::{CropRect, DetectorConfig, OnnxDetector, RgbImage};
use aircap_protocol::PixelRect;

const LARGE_PX: f64 = 100.0;

/// (per-view median, per-view max, pooled median) error bounds as fractions of h.
fn bounds(box_height_px: f64) -> (f64, f64, f64) {
    if box_height_px >= LARGE_PX {
        (0.08, 0.20, 0.05)
    } else {
        (0.15, 0.35, 0.10)
    }
}
const MIN_IOU: f64 = 0.5;

fn models() -> Option<ModelFiles> {
    match ModelFiles::default_location() {
        Ok(f) => Some(f),
        Err(e) if std::env::var("AIRCAP_ALLOW_MISSING_MODELS").is_ok_and(|v| v == "1") => {
            eprintln!("SKIPPED (AIRCAP_ALLOW_MISSING_MODELS=1): {e}");
            None
        }
        Err(e) => panic!("{e}\n(set AIRCAP_ALLOW_MISSING_MODELS=1 to skip real-model tests)"),
    }
}

fn movenet(files: &ModelFiles) -> MoveNet {
    MoveNet::load(&files.movenet, &files.ort_library, MoveNetConfig::default()).unwrap_or_else(|e| panic!("{e}"))
}

fn check_shape(p: &PersonKeypoints) {
    assert_eq!(p.keypoints.len(), KeypointLayout::Coco17.len());
    assert!(
        p.keypoints
            .iter()
            .all(|k| k.x_px.is_finite() && k.y_px.is_finite() && (0.0..=1.0).contains(&k.confidence))
    );
    assert!((0.0..=1.0).contains(&p.presence) && p.detection.is_none());
}

fn coco(name: &str) -> usize {
    KeypointLayout::Coco17.names().iter().position(|n| *n == name).unwrap()
}

fn mediapipe(name: &str) -> usize {
    KeypointLayout::MediaPipe33
        .names()
        .iter()
        .position(|n| *n == name)
        .unwrap()
}

#[test]
fn movenet_finds_the_upright_person_in_the_real_photograph_and_agrees_with_blazepose() {
    let Some(files) = models() else { return };
    let photos = photos::load_photos(&photos::photos_toml(), &files.models_dir).unwrap_or_else(|e| panic!("{e}"));
    assert!(!photos.is_empty());
    let mut mn = movenet(&files);
    assert_eq!(
        (mn.model_name(), mn.layout()),
        ("movenet_thunder", KeypointLayout::Coco17)
    );
    let mut bp = BlazePose::load(&files, KeypointConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    for photo in &photos {
        let img = RgbImage::new(photo.width_px, photo.height_px, &photo.rgb).unwrap();
        for reference in &photo.people {
            let p = mn.keypoints_in_box(&img, reference).unwrap();
            check_shape(&p);
            let k = |n: &str| p.keypoints[coco(n)];
            let (nose, ls, rs) = (k("nose"), k("left_shoulder"), k("right_shoulder"));
            println!(
                "{}: nose {nose:?} shoulders {ls:?} {rs:?}, score {:.2}",
                photo.name, p.presence
            );
            for (n, kp) in [("nose", nose), ("left_shoulder", ls), ("right_shoulder", rs)] {
                assert!(
                    kp.confidence >= 0.5,
                    "{}: {n} confidence {:.2}",
                    photo.name,
                    kp.confidence
                );
                let inside = kp.x_px >= reference.x_min_px
                    && kp.x_px <= reference.x_max_px
                    && kp.y_px >= reference.y_min_px
                    && kp.y_px <= reference.y_max_px;
                assert!(
                    inside,
                    "{}: {n} {kp:?} outside the person box {reference:?}",
                    photo.name
                );
            }
            // Upright, facing the camera: nose above the shoulders, the person's left on the
            // image's right.
            assert!(
                nose.y_px < ls.y_px && nose.y_px < rs.y_px,
                "{}: nose below a shoulder",
                photo.name
            );
            assert!(ls.x_px > rs.x_px, "{}: shoulders swapped", photo.name);
            // The other family on the same box: the shared head/shoulder points agree within
            // 20 % of the box height (different training data and annotation conventions, same
            // anatomy). Measured on the astronaut photo: nose 1.8 %, left shoulder 13.2 % (the
            // suit's padded shoulder, placed differently by the two families); a left/right swap
            // costs ~45 % here (the shoulders are ~230 px apart), so the bound still catches it.
            let q = bp.keypoints_in_box(&img, reference).unwrap();
            let h = reference.height_px();
            for n in ["nose", "left_shoulder", "right_shoulder", "left_eye", "right_eye"] {
                let (a, b) = (p.keypoints[coco(n)], q.keypoints[mediapipe(n)]);
                let d = (a.x_px - b.x_px).hypot(a.y_px - b.y_px);
                println!("{}: {n} MoveNet vs BlazePose {d:.1} px ({:.3} h)", photo.name, d / h);
                assert!(
                    d < 0.20 * h,
                    "{}: {n} MoveNet {a:?} vs BlazePose {b:?}: {d:.1} px",
                    photo.name
                );
            }
        }
    }
}

#[test]
fn movenet_keypoints_match_the_truth_in_hil_frames() {
    let Some(files) = models() else { return };
    let person = scene::PreparedPerson::load(&files.models_dir, false).unwrap_or_else(|e| panic!("{e}"));
    let mut ssd =
        OnnxDetector::load(&files.ssd, &files.ort_library, DetectorConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    let mut mn = movenet(&files);
    let (mut pooled_large, mut pooled_small) = (Vec::new(), Vec::new());
    let mut report = Vec::new();
    let mut checked = 0usize;
    for spec in &scene::TEST_VIEWS {
        let (_, _, r) = scene::render_spec(&person, &files.models_dir, spec).unwrap_or_else(|e| panic!("{e}"));
        let truth = r.truth.person_box.expect("the views are built to see the person");
        let h = truth.height_px();
        let (median_bound, max_bound, _) = bounds(h);
        let img = RgbImage::new(r.width_px, r.height_px, &r.rgb).unwrap();
        // The online detector's box, as the offline job gets it (the SSD finds every test view,
        // asserted in keypoints_real_models.rs).
        let boxes = ssd.detect_rgb(&img, CropRect::full(r.width_px, r.height_px)).unwrap();
        let Some(b) = boxes.iter().find(|b| b.rect.iou(&truth) >= MIN_IOU) else {
            panic!("{spec:?}: the SSD found no box with IoU ≥ {MIN_IOU}");
        };
        let p = mn.keypoints_in_box(&img, &b.rect).unwrap();
        check_shape(&p);
        let e = eval::joint_errors_px_for(KeypointLayout::Coco17, &p, &r.truth.joints_px);
        assert_eq!(e.len(), 12, "{spec:?}: every joint projects");
        let pool = if h >= LARGE_PX {
            &mut pooled_large
        } else {
            &mut pooled_small
        };
        pool.extend(e.iter().map(|x| x / h));
        let (med, max) = (eval::median(&e) / h, e.iter().cloned().fold(0.0, f64::max) / h);
        report.push(format!(
            "{} {:.0}° ({h:.0} px): median {med:.3} h, max {max:.3} h, score {:.2}",
            spec.clip, spec.heading_deg, p.presence
        ));
        assert!(
            med < median_bound && max < max_bound,
            "{spec:?}: MoveNet keypoint error median {med:.3} / max {max:.3} of the box height {h:.0} px\n{}",
            report.join("\n")
        );
        checked += 1;
    }
    println!("{}", report.join("\n"));
    for (pool, h, what) in [(&pooled_large, LARGE_PX, "large"), (&pooled_small, 0.0, "small")] {
        let m = eval::median(pool);
        println!("pooled median, {what} figures: {m:.3} h over {} joints", pool.len());
        assert!(
            !pool.is_empty() && m < bounds(h).2,
            "pooled median error {m:.3} of h on {what} figures"
        );
    }
    assert_eq!(checked, scene::TEST_VIEWS.len());
}

#[test]
fn movenet_refuses_bad_input_with_typed_errors() {
    let Some(files) = models() else { return };
    let mut mn = movenet(&files);
    let data = vec![0u8; 64 * 48 * 3];
    let img = RgbImage::new(64, 48, &data).unwrap();
    let bad = PixelRect {
        x_min_px: 10.0,
        y_min_px: f64::NAN,
        x_max_px: 20.0,
        y_max_px: 30.0,
    };
    let e = mn.keypoints_in_box(&img, &bad).unwrap_err();
    assert!(e.to_string().contains("person box"), "{e}");
    // A black crop is not an error: keypoints come back with low confidence.
    let whole = PixelRect {
        x_min_px: 0.0,
        y_min_px: 0.0,
        x_max_px: 63.0,
        y_max_px: 47.0,
    };
    let p = mn.keypoints_in_box(&img, &whole).unwrap();
    check_shape(&p);
    assert!(p.presence < 0.3, "a black image scores {:.2}", p.presence);
    // The BlazePose description is not a MoveNet model.
    let e = MoveNet::load(&files.landmarks, &files.ort_library, MoveNetConfig::default()).unwrap_err();
    assert!(e.to_string().contains("movenet_singlepose"), "{e}");
}
