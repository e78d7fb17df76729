//! The fitted skeleton over a chosen camera's image at the timeline's frame: the image the
//! MAV recorded for that frame (read from its MCAP on a worker thread), the bones projected
//! through the camera's refined pose with the offline job's overlay projection.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, channel};

use egui::{Color32, Stroke, pos2};

use crate::gui::model::fit_result::FitResult;
use crate::gui::results_loader::load_image;
use crate::offline::images::DecodedImage;
use crate::offline::overlay::SKELETON_RGB;

type Key = (PathBuf, u16, i64);

/// The image being shown or loaded.
#[derive(Default)]
pub struct OverlayImage {
    key: Option<Key>,
    pending: Option<Receiver<Result<DecodedImage, String>>>,
    /// The texture, its size and the image's time.
    texture: Option<(egui::TextureHandle, [u32; 2], i64)>,
    error: Option<String>,
}

impl OverlayImage {
    /// Starts loading the image for `key` unless it is the one shown or being loaded.
    fn want(&mut self, key: Key) {
        if self.key.as_ref() == Some(&key) {
            return;
        }
        let (tx, rx) = channel();
        let (session, mav, stamp) = key.clone();
        std::thread::spawn(move || {
            let _ = tx.send(load_image(&session, mav, stamp));
        });
        self.key = Some(key);
        self.pending = Some(rx);
        self.error = None;
    }

    fn poll(&mut self, ctx: &egui::Context) {
        let Some(rx) = &self.pending else { return };
        match rx.try_recv() {
            Ok(Ok(img)) => {
                let ci = egui::ColorImage::from_rgb([img.width_px as usize, img.height_px as usize], &img.rgb);
                let tex = ctx.load_texture("after-flight-overlay", ci, egui::TextureOptions::LINEAR);
                self.texture = Some((tex, [img.width_px, img.height_px], img.stamp.as_nanos()));
                self.pending = None;
            }
            Ok(Err(e)) => {
                self.error = Some(e);
                self.texture = None;
                self.pending = None;
            }
            Err(std::sync::mpsc::TryRecvError::Empty) => {
                ctx.request_repaint_after(std::time::Duration::from_millis(50));
            }
            Err(std::sync::mpsc::TryRecvError::Disconnected) => self.pending = None,
        }
    }

    /// Whether the image for the current key is on screen (tests wait for it).
    pub fn ready(&self) -> bool {
        self.pending.is_none() && self.texture.is_some() && self.error.is_none()
    }
}

/// The part of a `w`×`h` image to show: around the projected skeleton (a person is often
/// ~100 px of a 640 px frame) when `zoom`, else all of it; (min, max) in pixels with the
/// image's aspect ratio.
pub fn view_window(
    segments: &[(nalgebra::Vector2<f64>, nalgebra::Vector2<f64>)],
    w: f64,
    h: f64,
    zoom: bool,
) -> ([f64; 2], [f64; 2]) {
    let inside: Vec<&nalgebra::Vector2<f64>> = segments
        .iter()
        .flat_map(|(a, b)| [a, b])
        .filter(|p| p.x >= 0.0 && p.y >= 0.0 && p.x < w && p.y < h)
        .collect();
    if !zoom || inside.is_empty() {
        return ([0.0, 0.0], [w, h]);
    }
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in inside {
        lo = [lo[0].min(p.x), lo[1].min(p.y)];
        hi = [hi[0].max(p.x), hi[1].max(p.y)];
    }
    // Three times the skeleton's height, at least a quarter of the image, same aspect.
    let span_h = (3.0 * (hi[1] - lo[1]))
        .max(3.0 * (hi[0] - lo[0]) * h / w)
        .max(h / 4.0)
        .min(h);
    let span_w = span_h * w / h;
    let c = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
    let x0 = (c[0] - span_w / 2.0).clamp(0.0, w - span_w);
    let y0 = (c[1] - span_h / 2.0).clamp(0.0, h - span_h);
    ([x0, y0], [x0 + span_w, y0 + span_h])
}

#[allow(clippy::too_many_arguments)]
pub fn show(
    ui: &mut egui::Ui,
    r: &FitResult,
    session: &Path,
    frame: usize,
    mav: u16,
    img: &mut OverlayImage,
    max_w: f32,
    zoom: bool,
) {
    let Some(view) = r.view(frame, mav) else {
        ui.label(format!("mav{mav} has no image in this frame"));
        return;
    };
    img.want((session.to_path_buf(), mav, view.image_stamp_ns));
    img.poll(ui.ctx());
    if let Some(e) = &img.error {
        ui.colored_label(Color32::from_rgb(255, 90, 70), format!("image: {e}"));
    }
    let Some((tex, [w_px, h_px], shown_ns)) = &img.texture else {
        ui.label("loading the image…");
        return;
    };
    // Until the new image arrives the old one stays, without a skeleton that is not its own.
    let current = *shown_ns == view.image_stamp_ns;
    let current_segments = if current {
        r.overlay_segments(frame, mav).unwrap_or_default()
    } else {
        Vec::new()
    };
    let (w, h) = (*w_px as f64, *h_px as f64);
    let (lo, hi) = view_window(&current_segments, w, h, zoom);
    let scale = (max_w as f64 / (hi[0] - lo[0])).min(340.0 / (hi[1] - lo[1])).min(4.0);
    let size = egui::vec2(((hi[0] - lo[0]) * scale) as f32, ((hi[1] - lo[1]) * scale) as f32);
    // Exactly this size (a justified column would widen a painter and stretch the image).
    let (rect, _) = ui.allocate_exact_size(size, egui::Sense::hover());
    let painter = ui.painter_at(rect);
    painter.image(
        tex.id(),
        rect,
        egui::Rect::from_min_max(
            pos2((lo[0] / w) as f32, (lo[1] / h) as f32),
            pos2((hi[0] / w) as f32, (hi[1] / h) as f32),
        ),
        Color32::WHITE,
    );
    let [cr, cg, cb] = SKELETON_RGB;
    let stroke = Stroke::new(2.0, Color32::from_rgb(cr, cg, cb));
    let segments = current_segments;
    let to = |p: nalgebra::Vector2<f64>| {
        rect.left_top() + egui::vec2(((p.x - lo[0]) * scale) as f32, ((p.y - lo[1]) * scale) as f32)
    };
    let diagonal = (size.x.powi(2) + size.y.powi(2)).sqrt();
    for (a, b) in &segments {
        let (p, q) = (to(*a), to(*b));
        // A bone from a point beside the camera is not drawn across the image.
        if (p - q).length() < 2.0 * diagonal {
            painter.line_segment([p, q], stroke);
        }
    }
    if current {
        // Seconds from the session start, as the frame times.
        let f = &r.frames[frame];
        let image_s = f.time_s + (view.image_stamp_ns - f.stamp_ns) as f64 * 1e-9;
        ui.label(format!(
            "mav{mav} image at {image_s:.3} s: {} bones projected through its refined pose",
            segments.len()
        ));
    } else {
        ui.label("loading the image…");
    }
}

#[cfg(test)]
mod tests {
    use super::view_window;
    use nalgebra::Vector2;

    #[test]
    fn the_window_frames_the_skeleton_with_the_images_aspect() {
        let seg = [(Vector2::new(300.0, 200.0), Vector2::new(310.0, 260.0))];
        let (lo, hi) = view_window(&seg, 640.0, 480.0, true);
        let (w, h) = (hi[0] - lo[0], hi[1] - lo[1]);
        assert!((h - 180.0).abs() < 1e-9, "three skeleton heights: {lo:?} {hi:?}");
        assert!((w / h - 640.0 / 480.0).abs() < 1e-9);
        assert!(lo[0] <= 300.0 && hi[0] >= 310.0 && lo[1] <= 200.0 && hi[1] >= 260.0);
        // Near the border the window stays inside the image.
        let edge = [(Vector2::new(5.0, 470.0), Vector2::new(8.0, 478.0))];
        let (lo, hi) = view_window(&edge, 640.0, 480.0, true);
        assert!(lo[0] >= 0.0 && lo[1] >= 0.0 && hi[0] <= 640.0 + 1e-9 && hi[1] <= 480.0 + 1e-9);
        assert_eq!(view_window(&seg, 640.0, 480.0, false), ([0.0, 0.0], [640.0, 480.0]));
        assert_eq!(view_window(&[], 640.0, 480.0, true), ([0.0, 0.0], [640.0, 480.0]));
    }
}
