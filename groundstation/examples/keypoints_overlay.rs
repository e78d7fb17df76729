//! Runs the 2D keypoint pipeline on the real photograph and on hil-rendered views of the anny
//! body, prints box IoUs and keypoint errors, and writes an overlay image.
//!
//! ```text
//! cargo run -p aircap-groundstation --example keypoints_overlay [-- OUT.png]
//! ```
//! Default output: `docs/body-anny-keypoints.png` (green: detected keypoints and skeleton,
//! white: ground-truth SMPL joints, yellow: reference/truth box, cyan: keypoint box, magenta: SSD box).

#[path = "support/draw.rs"]
mod draw;
#[path = "support/eval.rs"]
mod eval;
#[path = "support/photos.rs"]
mod photos;
#[path = "support/scene.rs"]
mod scene;

use std::path::PathBuf;

use aircap_groundstation::keypoints2d::{BlazePose, KeypointConfig, ModelFiles, PersonKeypoints};
use aircap_perception::{CropRect, DetectorConfig, OnnxDetector, RgbImage};
use anyhow::{Context, anyhow};

fn draw_person(c: &mut draw::Canvas, p: &PersonKeypoints) {
    for (a, b) in draw::MEDIAPIPE_BONES {
        let (ka, kb) = (p.keypoints[a], p.keypoints[b]);
        if ka.confidence > 0.3 && kb.confidence > 0.3 {
            c.line([ka.x_px, ka.y_px], [kb.x_px, kb.y_px], [40, 230, 60]);
        }
    }
    for k in &p.keypoints {
        let col = if k.confidence > 0.5 {
            [40, 230, 60]
        } else {
            [20, 110, 30]
        };
        c.dot(k.x_px, k.y_px, 2, col);
    }
    c.rect(&p.person_box, [0, 220, 230]);
}

/// A square cut-out around a box (1.5× its height), so small figures stay visible.
fn crop_around(c: &draw::Canvas, b: &aircap_protocol::PixelRect) -> draw::Canvas {
    let side = (1.5 * b.height_px()).max(96.0).min(c.width_px.min(c.height_px) as f64) as u32;
    let cx = 0.5 * (b.x_min_px + b.x_max_px);
    let cy = 0.5 * (b.y_min_px + b.y_max_px);
    let x0 = (cx - side as f64 / 2.0).clamp(0.0, (c.width_px - side) as f64) as u32;
    let y0 = (cy - side as f64 / 2.0).clamp(0.0, (c.height_px - side) as f64) as u32;
    let mut rgb = Vec::with_capacity((side * side * 3) as usize);
    for y in y0..y0 + side {
        let i = ((y * c.width_px + x0) * 3) as usize;
        rgb.extend_from_slice(&c.rgb[i..i + side as usize * 3]);
    }
    draw::Canvas::new(side, side, rgb)
}

fn main() -> anyhow::Result<()> {
    let out = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../docs/body-anny-keypoints.png"));
    let files = ModelFiles::default_location()?;
    let mut pose = BlazePose::load(&files, KeypointConfig::default())?;
    let mut ssd =
        OnnxDetector::load(&files.ssd, &files.ort_library, DetectorConfig::default()).map_err(|e| anyhow!("{e}"))?;
    let mut tiles = Vec::new();

    for photo in photos::load_photos(&photos::photos_toml(), &files.models_dir).map_err(|e| anyhow!(e))? {
        let img = RgbImage::new(photo.width_px, photo.height_px, &photo.rgb)?;
        let people = pose.detect(&img)?;
        let boxes = ssd
            .detect_rgb(&img, CropRect::full(photo.width_px, photo.height_px))
            .map_err(|e| anyhow!("{e}"))?;
        let mut c = draw::Canvas::new(photo.width_px, photo.height_px, photo.rgb.clone());
        for r in &photo.people {
            c.rect(r, [250, 230, 40]);
        }
        if let Some(b) = boxes.first() {
            c.rect(&b.rect, [230, 40, 230]);
            println!(
                "{}: SSD best score {:.2} IoU {:.3}",
                photo.name,
                b.score,
                b.rect.iou(&photo.people[0])
            );
        }
        for p in &people {
            draw_person(&mut c, p);
            let d = p.detection.as_ref().context("detector path")?;
            println!(
                "{}: BlazePose score {:.2} presence {:.2} box IoU {:.3} hip {:?} radius {:.0} face {:?}",
                photo.name,
                d.score,
                p.presence,
                p.person_box.iou(&photo.people[0]),
                d.hip_centre_px(),
                d.body_radius_px(),
                d.face_box
            );
        }
        tiles.push(c);
    }

    let person = scene::PreparedPerson::load(&files.models_dir, false).map_err(|e| anyhow!(e))?;
    for (i, spec) in scene::TEST_VIEWS.iter().enumerate() {
        let (_, _, r) = scene::render_spec(&person, &files.models_dir, spec).map_err(|e| anyhow!(e))?;
        let truth_box = r.truth.person_box.context("person not in view")?;
        let img = RgbImage::new(r.width_px, r.height_px, &r.rgb)?;
        let mut c = draw::Canvas::new(r.width_px, r.height_px, r.rgb.clone());
        c.rect(&truth_box, [250, 230, 40]);
        let boxes = ssd
            .detect_rgb(&img, CropRect::full(r.width_px, r.height_px))
            .map_err(|e| anyhow!("{e}"))?;
        let ssd_iou = boxes.first().map_or(0.0, |b| b.rect.iou(&truth_box));
        if let Some(b) = boxes.first() {
            c.rect(&b.rect, [230, 40, 230]);
        }
        let mut people = pose.detect(&img)?;
        let mut how = "full frame";
        if people.is_empty()
            && let Some(crop) = boxes.first().and_then(|b| BlazePose::search_crop(&img, &b.rect, 2.0))
        {
            people = pose.detect_in(&img, crop)?;
            how = "SSD-box crop";
        }
        let det_line = match people.first() {
            Some(p) => {
                let e = eval::joint_errors_px(p, &r.truth.joints_px);
                format!(
                    "detector path ({how}): IoU {:.3} median {:.1} px = {:.3} h",
                    p.person_box.iou(&truth_box),
                    eval::median(&e),
                    eval::median(&e) / truth_box.height_px()
                )
            }
            None => "detector path: no person".into(),
        };
        let in_box = match boxes.first() {
            Some(b) => {
                let p = pose.keypoints_in_box(&img, &b.rect)?;
                let e = eval::joint_errors_px(&p, &r.truth.joints_px);
                draw_person(&mut c, &p);
                format!(
                    "box path: median {:.1} px = {:.3} h, max {:.1}",
                    eval::median(&e),
                    eval::median(&e) / truth_box.height_px(),
                    e.iter().cloned().fold(0.0, f64::max)
                )
            }
            None => {
                if let Some(p) = people.first() {
                    draw_person(&mut c, p);
                }
                "box path: no SSD box".into()
            }
        };
        for j in r.truth.joints_px.iter().flatten() {
            c.dot(j[0], j[1], 1, [255, 255, 255]);
        }
        println!(
            "view {i} {:?}: truth h {:.0} px, SSD IoU {ssd_iou:.3}; {det_line}; {in_box}",
            spec,
            truth_box.height_px()
        );
        tiles.push(crop_around(&c, &truth_box));
    }

    // A grid of 240×240 thumbnails (scaled to fit).
    let (tw, th, cols) = (240u32, 240u32, 4u32);
    let rows = (tiles.len() as u32).div_ceil(cols);
    let mut sheet = draw::Canvas::new(tw * cols, th * rows, vec![255; (tw * cols * th * rows * 3) as usize]);
    for (i, t) in tiles.iter().enumerate() {
        let img = image::RgbImage::from_raw(t.width_px, t.height_px, t.rgb.clone()).context("tile")?;
        let s = (tw as f64 / t.width_px as f64).min(th as f64 / t.height_px as f64);
        let small = image::imageops::resize(
            &img,
            (t.width_px as f64 * s) as u32,
            (t.height_px as f64 * s) as u32,
            image::imageops::FilterType::CatmullRom,
        );
        let tile = draw::Canvas::new(small.width(), small.height(), small.into_raw());
        sheet.paste(&tile, (i as u32 % cols) * tw, (i as u32 / cols) * th);
    }
    sheet.save_png(&out).map_err(|e| anyhow!(e))?;
    println!("wrote {}", out.display());
    Ok(())
}
