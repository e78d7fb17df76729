//! The real ONNX Runtime session on a tiny generated SSD (see `aircap_perception::tiny_onnx`):
//! preprocessing (crop, resize, normalise), inference, anchor decoding, NMS and the mapping
//! back to full-image pixels, end to end, with a box whose position is known exactly.

use std::path::PathBuf;

use aircap_perception::detector::PersonDetector;
use aircap_perception::runtime::{default_models_dir, ort_library_path, require_prepared};
use aircap_perception::tiny_onnx::{tiny_ssd_description_toml, tiny_ssd_model};
use aircap_perception::{CropRect, DetectorConfig, OnnxDetector, RgbImage};
use aircap_protocol::{CameraFrame, ImageEncoding, MavId, Timestamp};

fn ort_library() -> Option<PathBuf> {
    require_prepared(&ort_library_path(&default_models_dir())).expect("ONNX Runtime library")
}

/// A black 128×96 image with a white rectangle.
fn image_with_white(x0: usize, y0: usize, x1: usize, y1: usize) -> Vec<u8> {
    let (w, h) = (128, 96);
    let mut data = vec![0u8; w * h * 3];
    for y in y0..y1 {
        for x in x0..x1 {
            data[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&[255, 255, 255]);
        }
    }
    data
}

fn assert_close(got: f64, want: f64, what: &str) {
    assert!((got - want).abs() < 0.05, "{what}: got {got}, want {want}");
}

#[test]
fn full_frame_detection_lands_on_the_white_cell() {
    let Some(lib) = ort_library() else { return };
    let (desc, bytes) = tiny_ssd_model();
    let mut det = OnnxDetector::from_memory(desc, &bytes, &lib, DetectorConfig::default()).expect("tiny model loads");
    // 128×96 → 32×32: one input cell (8 px) is 32×24 image pixels; cell (2, 1) is white.
    let data = image_with_white(64, 24, 96, 48);
    let img = RgbImage::new(128, 96, &data).unwrap();
    let boxes = det.detect_rgb(&img, CropRect::full(128, 96)).expect("inference runs");
    assert_eq!(boxes.len(), 1, "{boxes:?}");
    let b = boxes[0];
    assert!(b.score > 0.99, "score {}", b.score);
    // Anchor (0.5..0.75) wide; height doubled by the th encoding: 0.125..0.625 of the input.
    assert_close(b.rect.x_min_px, 63.5, "x_min");
    assert_close(b.rect.x_max_px, 95.5, "x_max");
    assert_close(b.rect.y_min_px, 11.5, "y_min");
    assert_close(b.rect.y_max_px, 59.5, "y_max");
    // Corner variance from the full-frame crop size (the original's constants).
    assert_close(b.corner_var_px2[0], 0.0039 * 128.0 * 128.0, "x_min variance");
    assert_close(b.corner_var_px2[3], 0.0045 * 96.0 * 96.0, "y_max variance");

    // A black image: nothing.
    let black = vec![0u8; 128 * 96 * 3];
    let none = det
        .detect_rgb(&RgbImage::new(128, 96, &black).unwrap(), CropRect::full(128, 96))
        .unwrap();
    assert!(none.is_empty(), "{none:?}");
}

#[test]
fn roi_crop_maps_back_to_full_image_pixels() {
    let Some(lib) = ort_library() else { return };
    let (desc, bytes) = tiny_ssd_model();
    let mut det = OnnxDetector::from_memory(desc, &bytes, &lib, DetectorConfig::default()).expect("tiny model loads");
    // Crop 64×48 at (32, 24): an input cell is 16×12 image pixels; white on crop cell (1, 1).
    let data = image_with_white(48, 36, 64, 48);
    let img = RgbImage::new(128, 96, &data).unwrap();
    let crop = CropRect {
        x0_px: 32,
        y0_px: 24,
        width_px: 64,
        height_px: 48,
    };
    let boxes = det.detect_rgb(&img, crop).expect("inference runs");
    assert_eq!(boxes.len(), 1, "{boxes:?}");
    let r = boxes[0].rect;
    assert_close(r.x_min_px, 47.5, "x_min");
    assert_close(r.x_max_px, 63.5, "x_max");
    assert_close(r.y_min_px, 29.5, "y_min");
    assert_close(r.y_max_px, 53.5, "y_max");
    assert_close(
        boxes[0].corner_var_px2[1],
        0.0014 * 48.0 * 48.0,
        "y_min variance of a 64×48 crop",
    );
}

#[test]
fn loads_from_a_description_file_and_runs_on_a_camera_frame() {
    let Some(lib) = ort_library() else { return };
    let dir = tempfile::tempdir().unwrap();
    let (_, bytes) = tiny_ssd_model();
    std::fs::write(dir.path().join("tiny_ssd.onnx"), &bytes).unwrap();
    std::fs::write(dir.path().join("tiny_ssd.toml"), tiny_ssd_description_toml()).unwrap();
    let mut det = OnnxDetector::load(&dir.path().join("tiny_ssd.toml"), &lib, DetectorConfig::default())
        .expect("loads from files");
    assert_eq!(det.name(), "tiny_ssd");
    let frame = CameraFrame {
        mav: MavId(1),
        stamp: Timestamp::from_millis(1000),
        seq: 7,
        width_px: 128,
        height_px: 96,
        encoding: ImageEncoding::Rgb8,
        data: image_with_white(0, 72, 32, 96),
        truth: None,
    };
    let boxes = det.detect(&frame, CropRect::full(128, 96)).unwrap();
    assert_eq!(boxes.len(), 1);
    assert!(
        boxes[0].rect.x_min_px < 0.0 && boxes[0].rect.y_max_px > 95.0,
        "{:?}",
        boxes[0].rect
    );

    // A description naming an output the model lacks is refused with a clear error.
    let wrong = tiny_ssd_description_toml().replace("boxes_output = \"boxes\"", "boxes_output = \"nope\"");
    std::fs::write(dir.path().join("wrong.toml"), wrong).unwrap();
    let err = OnnxDetector::load(&dir.path().join("wrong.toml"), &lib, DetectorConfig::default()).unwrap_err();
    assert!(err.to_string().contains("nope"), "{err}");
    // A missing model file names the preparation script.
    let err = OnnxDetector::load(&dir.path().join("absent.toml"), &lib, DetectorConfig::default()).unwrap_err();
    assert!(err.to_string().contains("prepare-models.sh"), "{err}");
}
