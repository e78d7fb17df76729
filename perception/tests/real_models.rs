//! The prepared real detector (SSD-MobileNetV2 OIDv4 from `scripts/prepare-models.sh`) in ONNX
//! Runtime. Fails when the models are missing unless `AIRCAP_ALLOW_MISSING_MODELS=1`.

use std::path::PathBuf;

use aircap_perception::anchors::ssd_anchors;
use aircap_perception::model_description::ModelDescription;
use aircap_perception::runtime::{default_models_dir, ort_library_path, require_prepared};
use aircap_perception::{CropRect, DetectorConfig, OnnxDetector, RgbImage};
use aircap_protocol::PixelRect;

const SSD: &str = "detectors/ssd_mobilenetv2_oidv4.toml";

fn prepared(rel: &str) -> Option<(PathBuf, PathBuf)> {
    let dir = default_models_dir();
    let lib = require_prepared(&ort_library_path(&dir)).expect("ONNX Runtime library")?;
    let file = require_prepared(&dir.join(rel)).expect("prepared model")?;
    Some((file, lib))
}

#[test]
fn rust_anchors_match_the_preparations_anchor_file() {
    let Some((desc_path, _)) = prepared(SSD) else { return };
    let desc = ModelDescription::load(&desc_path).unwrap();
    let anchors = ssd_anchors(desc.anchors.as_ref().unwrap());
    let csv = std::fs::read_to_string(desc_path.with_file_name("ssd_mobilenetv2_oidv4_anchors.csv")).unwrap();
    let rows: Vec<Vec<f32>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.trim().parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), anchors.len());
    for (a, r) in anchors.iter().zip(&rows) {
        let d = [
            (a.x_center - r[0]).abs(),
            (a.y_center - r[1]).abs(),
            (a.w - r[2]).abs(),
            (a.h - r[3]).abs(),
        ];
        assert!(d.iter().all(|&x| x < 1e-6), "{a:?} vs {r:?}");
    }
}

#[test]
fn ssd_finds_the_person_in_the_reference_photo() {
    let Some((desc_path, lib)) = prepared(SSD) else { return };
    let Some(photo) = require_prepared(&default_models_dir().join("photos/astronaut.png")).expect("photo") else {
        return;
    };
    let mut det = OnnxDetector::load(&desc_path, &lib, DetectorConfig::default()).expect("SSD loads");
    let img = image::open(&photo).unwrap().to_rgb8();
    let (w, h) = img.dimensions();
    let rgb = img.into_raw();
    let boxes = det
        .detect_rgb(&RgbImage::new(w, h, &rgb).unwrap(), CropRect::full(w, h))
        .unwrap();
    // models/photos.toml: the hand-checked person box (exclusive max → our convention).
    let truth = PixelRect {
        x_min_px: 19.5,
        y_min_px: 13.5,
        x_max_px: 364.5,
        y_max_px: 511.5,
    };
    assert!(!boxes.is_empty(), "no person found");
    let best = boxes[0];
    assert!(
        best.rect.iou(&truth) > 0.6,
        "best box {:?} (score {}) vs truth {truth:?}",
        best.rect,
        best.score
    );
    // Precision: nothing else of note is called a person.
    let others = boxes
        .iter()
        .filter(|b| b.rect.iou(&truth) < 0.3 && b.score > 0.5)
        .count();
    assert_eq!(others, 0, "{boxes:?}");
    // The same person found in a 4:3 ROI around it.
    let crop = CropRect {
        x0_px: 0,
        y0_px: 0,
        width_px: 512,
        height_px: 384,
    };
    let in_roi = det.detect_rgb(&RgbImage::new(w, h, &rgb).unwrap(), crop).unwrap();
    assert!(in_roi.first().is_some_and(|b| b.rect.y_min_px < 60.0), "{in_roi:?}");
}
