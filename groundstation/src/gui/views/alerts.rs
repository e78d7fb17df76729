//! The worst active alert (always visible at the top) and the log, newest first.

use aircap_protocol::Timestamp;

use super::style::{severity_color, severity_label};
use crate::gui::model::FleetModel;
use crate::gui::model::alerts::clock_label;

pub fn banner(ui: &mut egui::Ui, model: &FleetModel, now: Timestamp) {
    match model.alerts.worst(now) {
        Some(a) => {
            let text = format!("{} {} {}", severity_label(a.severity), clock_label(a.last_seen), a.text);
            egui::Frame::new()
                .fill(severity_color(a.severity).gamma_multiply(0.35))
                .inner_margin(4.0)
                .show(ui, |ui| {
                    ui.label(egui::RichText::new(text).strong().color(severity_color(a.severity)));
                });
        }
        None => {
            ui.label(egui::RichText::new("No active alerts").color(ui.visuals().weak_text_color()));
        }
    }
}

pub fn list(ui: &mut egui::Ui, model: &FleetModel, now: Timestamp) {
    ui.heading(format!("Alerts ({})", model.alerts.len()));
    for a in model.alerts.newest_first().take(100) {
        let mav = a.mav.map(|m| m.to_string()).unwrap_or_else(|| "fleet".into());
        let mut color = severity_color(a.severity);
        if !a.is_active(now) {
            color = color.gamma_multiply(0.6);
        }
        let repeat = if a.count > 1 {
            format!(" ×{}", a.count)
        } else {
            String::new()
        };
        ui.colored_label(
            color,
            format!(
                "{} {mav} {}: {}{repeat}",
                clock_label(a.first_seen),
                severity_label(a.severity),
                a.text
            ),
        );
    }
}
