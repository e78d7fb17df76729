//! Detector latency and rate on this machine, at the default model (SSD-MobileNetV2 OIDv4,
//! 300×300): `cargo bench -p aircap-perception --bench detector`.
//! Needs the prepared models (scripts/prepare-models.sh).

use std::time::Instant;

use aircap_perception::runtime::{default_models_dir, ort_library_path, require_prepared};
use aircap_perception::{CropRect, DetectorConfig, OnnxDetector, RgbImage};

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn main() {
    let dir = default_models_dir();
    let lib = match require_prepared(&ort_library_path(&dir)) {
        Ok(Some(p)) => p,
        Ok(None) => return,
        Err(e) => panic!("{e}"),
    };
    let desc = match require_prepared(&dir.join("detectors/ssd_mobilenetv2_oidv4.toml")) {
        Ok(Some(p)) => p,
        Ok(None) => return,
        Err(e) => panic!("{e}"),
    };
    let photo = image::open(dir.join("photos/astronaut.png")).map(|i| i.to_rgb8()).ok();
    // A 1280×720 frame with the reference photo pasted in (or grey when it is missing).
    let (w, h) = (1280u32, 720u32);
    let mut frame = vec![128u8; (w * h * 3) as usize];
    if let Some(p) = &photo {
        for y in 0..p.height().min(h) {
            for x in 0..p.width().min(w) {
                let i = ((y * w + x + 300) * 3) as usize;
                if i + 3 <= frame.len() {
                    frame[i..i + 3].copy_from_slice(&p.get_pixel(x, y).0);
                }
            }
        }
    }
    let img = RgbImage::new(w, h, &frame).expect("frame");
    for threads in [1usize, 2] {
        let cfg = DetectorConfig {
            intra_threads: threads,
            ..DetectorConfig::default()
        };
        let mut det = OnnxDetector::load(&desc, &lib, cfg).expect("SSD loads");
        for (label, crop) in [
            ("full frame", CropRect::full(w, h)),
            (
                "4:3 ROI 683×512",
                CropRect {
                    x0_px: 300,
                    y0_px: 0,
                    width_px: 683,
                    height_px: 512,
                },
            ),
        ] {
            for _ in 0..3 {
                det.detect_rgb(&img, crop).expect("warm-up");
            }
            let mut ms = Vec::new();
            let started = Instant::now();
            let n = 40;
            let mut found = 0;
            for _ in 0..n {
                let t = Instant::now();
                found += det.detect_rgb(&img, crop).expect("runs").len();
                ms.push(t.elapsed().as_secs_f64() * 1e3);
            }
            let rate = n as f64 / started.elapsed().as_secs_f64();
            ms.sort_by(|a, b| a.total_cmp(b));
            println!(
                "ssd_mobilenetv2_oidv4 {label}, {threads} thread(s): median {:.1} ms, p90 {:.1} ms, max {:.1} ms, {rate:.1} Hz ({} boxes/frame)",
                percentile(&ms, 0.5),
                percentile(&ms, 0.9),
                ms[ms.len() - 1],
                found / n
            );
        }
    }
}
