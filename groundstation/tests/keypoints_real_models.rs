//! Real-model tests of the 2D keypoint pipeline and the SSD person detector (issue 3), on the
//! real photograph of `models/photos.toml` and on hil-rendered views of the anny body posed by
//! DeepMimic clips. They need `scripts/prepare-models.sh`; without the models they FAIL, unless
//! `AIRCAP_ALLOW_MISSING_MODELS=1` (then they print why and pass).
//!
//! Keypoint bounds on the 12 keypoints that are SMPL joints (shoulders, elbows, wrists, hips,
//! knees, ankles), relative to the true box height h. Figures ≥ 100 px tall: per view the
//! median below 6 % of h and every joint below 15 %, pooled over the views the median below 4 %.
//! The ~60 px figures of the formation geometry (8 m out, 8 m up): per view median below 15 %
//! and every joint below 35 %, pooled median below 8 % (the issue suggests 10 %).
//! Why: MediaPipe's landmarks follow human annotations, the truth is the body model's joint
//! centres, a 2–5 cm (1–3 % of 1.7 m) difference by definition; at 60 px one pixel is already
//! 1.7 % of h and a figure seen from behind is ambiguous. A swapped side or a limb on the wrong
//! bone costs ≥ 10 % on the large figures and ~20 % (shoulder width) on any, a ROI mapping bug
//! far more. Measured (Dec 2026, box path): per-view medians 0.9–3.0 % (large) and 2.2–10.7 %
//! (small; the worst is a 57 px punch seen from behind), worst joint 7.5 % and 24 %; pooled
//! medians ≈ 1.8 % and ≈ 4 %. The hil renderer's look changes these by ~±2 %.

#[path = "../examples/support/eval.rs"]
mod eval;
#[path = "../examples/support/photos.rs"]
mod photos;
#[path = "../examples/support/scene.rs"]
mod scene;

use aircap_groundstation::keypoints2d::{BlazePose, KeypointConfig, MEDIAPIPE33_LEN, ModelFiles, PersonKeypoints};
use aircap_perception::{CropRect, DetectorConfig, OnnxDetector, RgbImage};
use aircap_protocol::PixelRect;

/// Figures at least this tall (pixels) are "large".
const LARGE_PX: f64 = 100.0;

/// (per-view median, per-view max, pooled median) error bounds as fractions of the true box
/// height, by figure size.
fn bounds(box_height_px: f64) -> (f64, f64, f64) {
    if box_height_px >= LARGE_PX {
        (0.06, 0.15, 0.04)
    } else {
        (0.15, 0.35, 0.08)
    }
}
const MIN_IOU: f64 = 0.5;

/// The prepared models, or `None` (test passes vacuously) only when missing models are allowed.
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

fn ssd(files: &ModelFiles) -> OnnxDetector {
    // The online detector's configuration: person score ≥ 0.3, as the reference system keeps.
    OnnxDetector::load(&files.ssd, &files.ort_library, DetectorConfig::default()).unwrap_or_else(|e| panic!("{e}"))
}

fn inside(r: &PixelRect, outer: &PixelRect) -> bool {
    r.x_min_px >= outer.x_min_px
        && r.y_min_px >= outer.y_min_px
        && r.x_max_px <= outer.x_max_px
        && r.y_max_px <= outer.y_max_px
}

fn check_keypoint_shape(p: &PersonKeypoints) {
    assert_eq!(p.keypoints.len(), MEDIAPIPE33_LEN);
    assert!(
        p.keypoints
            .iter()
            .all(|k| k.x_px.is_finite() && k.y_px.is_finite() && (0.0..=1.0).contains(&k.confidence))
    );
    assert!((0.0..=1.0).contains(&p.presence));
}

#[test]
fn ssd_and_blazepose_find_the_person_in_the_real_photograph() {
    let Some(files) = models() else { return };
    let photos = photos::load_photos(&photos::photos_toml(), &files.models_dir).unwrap_or_else(|e| panic!("{e}"));
    assert!(!photos.is_empty());
    let mut ssd = ssd(&files);
    let mut pose = BlazePose::load(&files, KeypointConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    for photo in &photos {
        let img = RgbImage::new(photo.width_px, photo.height_px, &photo.rgb).unwrap();
        let boxes = ssd
            .detect_rgb(&img, CropRect::full(photo.width_px, photo.height_px))
            .unwrap();
        let people = pose.detect(&img).unwrap();
        for reference in &photo.people {
            // SSD: some box matches the reference (recall) with IoU ≥ 0.5.
            let best = boxes.iter().map(|b| b.rect.iou(reference)).fold(0.0, f64::max);
            assert!(
                best >= MIN_IOU,
                "{}: SSD best IoU {best:.3} ({} boxes)",
                photo.name,
                boxes.len()
            );
            // BlazePose: stage 1 finds a face inside the person, stage 2's keypoint box matches.
            let found = people.iter().find(|p| p.person_box.iou(reference) >= MIN_IOU);
            let p = found.unwrap_or_else(|| {
                let ious: Vec<f64> = people.iter().map(|p| p.person_box.iou(reference)).collect();
                panic!(
                    "{}: no BlazePose person with IoU ≥ {MIN_IOU} (IoUs {ious:?})",
                    photo.name
                )
            });
            check_keypoint_shape(p);
            let det = p.detection.as_ref().expect("the detector path keeps its detection");
            assert!(
                det.score >= 0.5 && inside(&det.face_box, reference),
                "{}: face box {:?} outside {reference:?}",
                photo.name,
                det.face_box
            );
            // Upright portrait: the nose is above both shoulders, the shoulders are left/right
            // the person's way (the person's left is on the image's right when facing us).
            let [nose, ls, rs] = [0, 11, 12].map(|i| p.keypoints[i]);
            assert!(
                nose.y_px < ls.y_px && nose.y_px < rs.y_px,
                "{}: nose {nose:?} shoulders {ls:?} {rs:?}",
                photo.name
            );
            assert!(
                ls.x_px > rs.x_px,
                "{}: left shoulder {ls:?} should be right of the right one {rs:?}",
                photo.name
            );
        }
    }
}

#[test]
fn ssd_and_blazepose_find_the_person_in_hil_frames_and_keypoints_match_the_truth() {
    let Some(files) = models() else { return };
    let person = scene::PreparedPerson::load(&files.models_dir, false).unwrap_or_else(|e| panic!("{e}"));
    let mut ssd = ssd(&files);
    let mut pose = BlazePose::load(&files, KeypointConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    let (mut ssd_found, mut pose_found) = (0usize, 0usize);
    let n = scene::TEST_VIEWS.len();
    let mut report = Vec::new();
    // Relative errors of the box path, pooled per figure size: (large, small).
    let (mut pooled_large, mut pooled_small) = (Vec::new(), Vec::new());
    for spec in &scene::TEST_VIEWS {
        let (_, _, r) = scene::render_spec(&person, &files.models_dir, spec).unwrap_or_else(|e| panic!("{e}"));
        let truth = r.truth.person_box.expect("the views are built to see the person");
        let h = truth.height_px();
        let (median_bound, max_bound, _) = bounds(h);
        let img = RgbImage::new(r.width_px, r.height_px, &r.rgb).unwrap();

        // SSD box → landmark model (the offline pipeline's path with the online detector's ROI).
        let boxes = ssd.detect_rgb(&img, CropRect::full(r.width_px, r.height_px)).unwrap();
        let matched = boxes.iter().find(|b| b.rect.iou(&truth) >= MIN_IOU);
        if let Some(b) = matched {
            ssd_found += 1;
            let p = pose.keypoints_in_box(&img, &b.rect).unwrap();
            check_keypoint_shape(&p);
            let e = eval::joint_errors_px(&p, &r.truth.joints_px);
            assert_eq!(e.len(), 12, "{spec:?}: every joint projects");
            let pool = if h >= LARGE_PX {
                &mut pooled_large
            } else {
                &mut pooled_small
            };
            pool.extend(e.iter().map(|x| x / h));
            let (med, max) = (eval::median(&e) / h, e.iter().cloned().fold(0.0, f64::max) / h);
            report.push(format!(
                "{} {:.0}°: box path median {med:.3} h, max {max:.3} h",
                spec.clip, spec.heading_deg
            ));
            assert!(
                med < median_bound && max < max_bound,
                "{spec:?}: keypoint error median {med:.3} / max {max:.3} of the box height {h:.0} px"
            );
        } else {
            report.push(format!(
                "{} {:.0}°: SSD missed (best IoU {:.3})",
                spec.clip,
                spec.heading_deg,
                boxes.iter().map(|b| b.rect.iou(&truth)).fold(0.0, f64::max)
            ));
        }

        // BlazePose's own detector → landmark model: on the whole frame, else (small figures)
        // on the crop around the SSD box.
        let mut people = pose.detect(&img).unwrap();
        if people.is_empty()
            && let Some(crop) = matched.and_then(|b| BlazePose::search_crop(&img, &b.rect, 2.0))
        {
            people = pose.detect_in(&img, crop).unwrap();
        }
        if let Some(p) = people.iter().find(|p| p.person_box.iou(&truth) >= MIN_IOU) {
            pose_found += 1;
            check_keypoint_shape(p);
            let e = eval::joint_errors_px(p, &r.truth.joints_px);
            let (med, max) = (eval::median(&e) / h, e.iter().cloned().fold(0.0, f64::max) / h);
            report.push(format!(
                "{} {:.0}°: detector path median {med:.3} h, max {max:.3} h",
                spec.clip, spec.heading_deg
            ));
            assert!(
                med < median_bound && max < max_bound,
                "{spec:?}: detector-path keypoint error median {med:.3} / max {max:.3} of {h:.0} px"
            );
        }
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
    // Recall at IoU ≥ 0.5: the SSD finds every view. BlazePose's detector is a face-detector
    // proxy: on the whole frame squeezed into 224² it misses figures ≲ 100 px, which the SSD-box
    // crop recovers; the 57 px punch from behind gets IoU 0.47 (measured 10/11).
    assert_eq!(ssd_found, n, "SSD recall {ssd_found}/{n}");
    assert!(
        pose_found * 10 >= n * 8,
        "BlazePose detector recall {pose_found}/{n} below 80 %"
    );
}

#[test]
fn a_bad_box_is_a_typed_error_not_a_panic() {
    let Some(files) = models() else { return };
    let mut pose = BlazePose::load(&files, KeypointConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    let data = vec![0u8; 64 * 48 * 3];
    let img = RgbImage::new(64, 48, &data).unwrap();
    let bad = PixelRect {
        x_min_px: 10.0,
        y_min_px: f64::NAN,
        x_max_px: 20.0,
        y_max_px: 30.0,
    };
    let e = pose.keypoints_in_box(&img, &bad).unwrap_err();
    assert!(e.to_string().contains("person box"), "{e}");
    // A black image: the detector finds nobody, and that is not an error.
    assert!(pose.detect(&img).unwrap().is_empty());
}
