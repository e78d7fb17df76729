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

pub fn show(
    ui: &mut egui::Ui,
    r: &FitResult,
    session: &Path,
    frame: usize,
    mav: u16,
    img: &mut OverlayImage,
    max_w: f32,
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
    let scale = (max_w / *w_px as f32).min(1.5);
    let size = egui::vec2(*w_px as f32 * scale, *h_px as f32 * scale);
    let (resp, painter) = ui.allocate_painter(size, egui::Sense::hover());
    let rect = resp.rect;
    painter.image(
        tex.id(),
        rect,
        egui::Rect::from_min_max(pos2(0.0, 0.0), pos2(1.0, 1.0)),
        Color32::WHITE,
    );
    let [cr, cg, cb] = SKELETON_RGB;
    let stroke = Stroke::new(2.0, Color32::from_rgb(cr, cg, cb));
    let segments = if current {
        r.overlay_segments(frame, mav).unwrap_or_default()
    } else {
        Vec::new()
    };
    let to = |p: nalgebra::Vector2<f64>| rect.left_top() + egui::vec2(p.x as f32 * scale, p.y as f32 * scale);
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
