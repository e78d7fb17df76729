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
