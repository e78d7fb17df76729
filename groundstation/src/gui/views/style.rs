//! Colours shared by the views (one place, so the map and the panels agree).

use aircap_protocol::{MavId, Severity};
use egui::Color32;

/// A distinct colour per MAV (cycled).
pub fn mav_color(mav: MavId) -> Color32 {
    const P: [Color32; 8] = [
        Color32::from_rgb(66, 135, 245),
        Color32::from_rgb(245, 130, 48),
        Color32::from_rgb(60, 180, 75),
        Color32::from_rgb(240, 50, 230),
        Color32::from_rgb(70, 240, 240),
        Color32::from_rgb(255, 225, 25),
        Color32::from_rgb(170, 110, 40),
        Color32::from_rgb(145, 30, 180),
    ];
    P[(mav.0 as usize).wrapping_sub(1) % P.len()]
}

pub fn severity_color(s: Severity) -> Color32 {
    match s {
        Severity::Info => Color32::from_rgb(120, 170, 255),
        Severity::Warning => Color32::from_rgb(255, 190, 40),
        Severity::Critical => Color32::from_rgb(255, 70, 60),
    }
}

pub fn severity_label(s: Severity) -> &'static str {
    match s {
        Severity::Info => "INFO",
        Severity::Warning => "WARNING",
        Severity::Critical => "CRITICAL",
    }
}

pub const STALE: Color32 = Color32::from_gray(120);
pub const PERSON: Color32 = Color32::from_rgb(255, 80, 80);

/// Panels paint no background of their own: the window is cleared to the panel colour
/// instead ([`clear_color`]). With software rendering (Mesa llvmpipe) the frame is bound by
/// the pixels the fragment shader runs on, and a full-window background is one more pass over
/// every pixel.
pub fn panel_frame(style: &egui::Style) -> egui::Frame {
    egui::Frame::side_top_panel(style).fill(Color32::TRANSPARENT)
}

/// The central panel's frame, transparent for the same reason as [`panel_frame`].
pub fn central_frame(style: &egui::Style) -> egui::Frame {
    egui::Frame::central_panel(style).fill(Color32::TRANSPARENT)
}

/// The colour the window is cleared to each frame (what the panels would have painted), in
/// gamma space as eframe expects.
pub fn clear_color(visuals: &egui::Visuals) -> [f32; 4] {
    visuals.panel_fill.to_normalized_gamma_f32()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn panels_leave_their_background_to_the_clear_colour() {
        let style = egui::Style::default();
        assert_eq!(panel_frame(&style).fill, Color32::TRANSPARENT);
        assert_eq!(central_frame(&style).fill, Color32::TRANSPARENT);
        // The margins stay those of egui's own panel frames.
        assert_eq!(
            panel_frame(&style).inner_margin,
            egui::Frame::side_top_panel(&style).inner_margin
        );
        let c = clear_color(&style.visuals);
        let f = style.visuals.panel_fill.to_normalized_gamma_f32();
        assert_eq!(c, f);
        assert!(c[3] == 1.0, "an opaque clear colour: {c:?}");
    }
}
