//! CPU inference time of the real models from Rust (ONNX Runtime 1.32 via `ort`), 1 and 2
//! intra-op threads: the SSD person detector (companion's `OnnxDetector`, preprocessing
//! included), the BlazePose detector and landmark model (network alone, then the whole stage
//! with pre/post-processing), and the two-stage pipeline on a hil-rendered 640×480 frame.
//!
//! ```text
//! cargo bench -p aircap-groundstation --bench keypoints
//! ```
//! Needs `scripts/prepare-models.sh`.

#[path = "../examples/support/scene.rs"]
mod scene;

use std::time::Duration;

use aircap_groundstation::keypoints2d::warp::{Normalisation, sample_roi};
use aircap_groundstation::keypoints2d::{BlazePose, KeypointConfig, ModelFiles, RotatedRoi};
use aircap_perception::{CropRect, DetectorConfig, OnnxDetector, RgbImage};
use criterion::{Criterion, black_box};

fn main() {
    let files = match ModelFiles::default_location() {
        Ok(f) => f,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    };
    let person = scene::PreparedPerson::load(&files.models_dir, false).unwrap_or_else(|e| panic!("{e}"));
    let (_, _, frame) =
        scene::render_spec(&person, &files.models_dir, &scene::TEST_VIEWS[1]).unwrap_or_else(|e| panic!("{e}"));
    let img = RgbImage::new(frame.width_px, frame.height_px, &frame.rgb).expect("rendered frame");
    let truth_box = frame.truth.person_box.expect("person in view");
    let roi = RotatedRoi::from_box(&truth_box, 1.25).expect("box");

    let mut c = Criterion::default()
        .sample_size(30)
        .warm_up_time(Duration::from_secs(2))
        .measurement_time(Duration::from_secs(5))
        .configure_from_args();
    for threads in [1usize, 2] {
        let config = DetectorConfig {
            intra_threads: threads,
            ..DetectorConfig::default()
        };
        let mut ssd = OnnxDetector::load(&files.ssd, &files.ort_library, config).unwrap_or_else(|e| panic!("{e}"));
        c.bench_function(
            &format!("ssd_mobilenetv2_oidv4 300x300 detect (incl. pre/post) {threads}t"),
            |b| {
                b.iter(|| {
                    black_box(
                        ssd.detect_rgb(&img, CropRect::full(img.width_px, img.height_px))
                            .expect("ssd"),
                    )
                })
            },
        );

        let kc = KeypointConfig {
            intra_threads: threads,
            ..KeypointConfig::default()
        };
        let mut pose = BlazePose::load(&files, kc).unwrap_or_else(|e| panic!("{e}"));
        let det_input = vec![0.1f32; 224 * 224 * 3];
        c.bench_function(&format!("blazepose_detector 224x224 network {threads}t"), |b| {
            b.iter(|| black_box(pose.detector.infer(&det_input).expect("detector")))
        });
        c.bench_function(
            &format!("blazepose_detector stage (letterbox+decode+nms) {threads}t"),
            |b| {
                b.iter(|| {
                    black_box(
                        pose.detect_people(&img, CropRect::full(img.width_px, img.height_px))
                            .expect("detect"),
                    )
                })
            },
        );
        let lm_input = vec![0.5f32; 256 * 256 * 3];
        if threads == 1 {
            let norm = Normalisation {
                mean: [0.0; 3],
                std: [255.0; 3],
            };
            let mut buf = Vec::new();
            c.bench_function("rotated crop warp 256x256 (pure)", |b| {
                b.iter(|| sample_roi(&img, &roi, 256, &norm, black_box(&mut buf)))
            });
            let mut warped = Vec::new();
            sample_roi(&img, &roi, 256, &norm, &mut warped);
            c.bench_function("blazepose_landmark_full 256x256 network on a real crop 1t", |b| {
                b.iter(|| black_box(pose.landmarks.infer(&warped).expect("landmarks")))
            });
        }
        c.bench_function(&format!("blazepose_landmark_full 256x256 network {threads}t"), |b| {
            b.iter(|| black_box(pose.landmarks.infer(&lm_input).expect("landmarks")))
        });
        c.bench_function(
            &format!("blazepose_landmark_full stage (warp+decode) {threads}t"),
            |b| b.iter(|| black_box(pose.landmarks.run(&img, &roi).expect("landmarks"))),
        );
        c.bench_function(
            &format!("blazepose pipeline 640x480 (detector + 2 landmark passes) {threads}t"),
            |b| b.iter(|| black_box(pose.detect(&img).expect("pipeline"))),
        );
    }
    c.final_summary();
}
