//! The camera thumbnail strip: each MAV's newest low-rate JPEG with the detector's ROI
//! (yellow) and detection boxes (green) drawn over it; its age, greyed when stale.

use std::collections::BTreeMap;

use aircap_protocol::{MavId, Thumbnail, Timestamp};
use egui::{Color32, Stroke, pos2, vec2};

use super::style::mav_color;
use crate::gui::model::FleetModel;

/// Decoded textures, replaced when a MAV's thumbnail changes (decoding is ≈ 1 ms at 2 Hz).
#[derive(Default)]
pub struct ThumbnailCache {
    textures: BTreeMap<MavId, (u64, Result<egui::TextureHandle, String>)>,
}

pub fn decode(th: &Thumbnail) -> Result<egui::ColorImage, String> {
    let img = image::load_from_memory_with_format(&th.jpeg, image::ImageFormat::Jpeg)
        .map_err(|e| format!("{} thumbnail {}: {e}", th.mav, th.seq))?
        .to_rgba8();
    Ok(egui::ColorImage::from_rgba_unmultiplied(
        [img.width() as usize, img.height() as usize],
        img.as_raw(),
    ))
}

impl ThumbnailCache {
    fn texture(&mut self, ctx: &egui::Context, th: &Thumbnail) -> &Result<egui::TextureHandle, String> {
        let stale = self.textures.get(&th.mav).is_none_or(|(seq, _)| *seq != th.seq);
        if stale {
            let tex =
                decode(th).map(|img| ctx.load_texture(format!("thumb-{}", th.mav), img, egui::TextureOptions::LINEAR));
            self.textures.insert(th.mav, (th.seq, tex));
        }
        &self.textures[&th.mav].1
    }

    pub fn show(&mut self, ui: &mut egui::Ui, model: &FleetModel, now: Timestamp) {
        ui.horizontal(|ui| {
            let mut any = false;
            for t in model.mavs.values() {
                let Some(th) = &t.thumbnail else { continue };
                any = true;
                let age = now.seconds_since(th.received).max(0.0);
                let stale = age > model.limits.perception_stale_s;
                ui.vertical(|ui| {
                    let title = format!("{} camera {age:.1} s", t.mav);
                    ui.label(egui::RichText::new(title).color(if stale {
                        super::style::STALE
                    } else {
                        mav_color(t.mav)
                    }));
                    let h = (ui.available_height() - 4.0).clamp(60.0, 240.0);
                    let th = &th.value;
                    let w = h * th.width_px as f32 / th.height_px.max(1) as f32;
                    match self.texture(ui.ctx(), th) {
                        Ok(tex) => {
                            let tint = if stale { Color32::from_gray(110) } else { Color32::WHITE };
                            let resp = ui.add(egui::Image::new((tex.id(), vec2(w, h))).tint(tint));
                            let r = resp.rect;
                            let sx = r.width() / th.source_width_px as f32;
                            let sy = r.height() / th.source_height_px as f32;
                            let to_rect = |p: &aircap_protocol::PixelRect| {
                                egui::Rect::from_min_max(
                                    pos2(r.left() + p.x_min_px as f32 * sx, r.top() + p.y_min_px as f32 * sy),
                                    pos2(r.left() + p.x_max_px as f32 * sx, r.top() + p.y_max_px as f32 * sy),
                                )
                            };
                            let painter = ui.painter().with_clip_rect(r);
                            if let Some(roi) = &th.roi {
                                painter.rect_stroke(
                                    to_rect(roi),
                                    0.0,
                                    Stroke::new(1.0, Color32::YELLOW),
                                    egui::StrokeKind::Middle,
                                );
                            }
                            for d in &th.detections {
                                painter.rect_stroke(
                                    to_rect(&d.rect),
                                    0.0,
                                    Stroke::new(2.0, Color32::GREEN),
                                    egui::StrokeKind::Middle,
                                );
                            }
                        }
                        Err(e) => {
                            ui.colored_label(Color32::from_rgb(255, 90, 70), e.as_str());
                        }
                    }
                });
            }
            if !any {
                ui.label("No camera thumbnails yet");
            }
        });
    }
}
