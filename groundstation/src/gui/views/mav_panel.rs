//! One panel per MAV: link and data age, autopilot, battery, GPS, mission, perception rates,
//! recording. Rows whose data is stale are greyed and carry their age.

use aircap_protocol::frames::frd_euler_from_enu;
use aircap_protocol::{AutopilotFamily, Timestamp};

use super::style::{STALE, mav_color};
use crate::gui::model::{FleetModel, Freshness, MavTrack};

pub fn show_all(ui: &mut egui::Ui, model: &FleetModel, now: Timestamp) {
    ui.heading("MAVs");
    if model.mavs.is_empty() {
        ui.label("No MAV heard yet");
    }
    for t in model.mavs.values().filter(|t| t.is_companion()) {
        egui::Frame::group(ui.style()).show(ui, |ui| {
            ui.set_min_width(ui.available_width());
            show(ui, model, t, now);
        });
    }
}

/// A row of the panel; a stale one is grey and says so (also to screen readers and tests).
fn row(ui: &mut egui::Ui, fresh: bool, text: String) {
    if fresh {
        ui.label(text);
    } else {
        ui.label(egui::RichText::new(format!("{text} (stale)")).color(STALE));
    }
}

pub fn show(ui: &mut egui::Ui, model: &FleetModel, t: &MavTrack, now: Timestamp) {
    let l = &model.limits;
    let link = t.link_freshness(now, l);
    let state_f = t.state_freshness(now, l);
    let hb_f = t.heartbeat_freshness(now, l);
    let link_word = match link {
        Freshness::Fresh { .. } if state_f.is_fresh() => "ok",
        Freshness::Fresh { .. } => "stale",
        Freshness::Stale { .. } => "LOST",
        Freshness::Missing => "none",
    };
    ui.horizontal(|ui| {
        ui.label(
            egui::RichText::new(t.mav.to_string())
                .strong()
                .size(16.0)
                .color(mav_color(t.mav)),
        );
        let c = match link_word {
            "ok" => egui::Color32::from_rgb(90, 200, 90),
            "stale" => egui::Color32::from_rgb(255, 190, 40),
            _ => egui::Color32::from_rgb(255, 70, 60),
        };
        ui.colored_label(c, format!("{} link: {link_word}", t.mav));
    });
    row(
        ui,
        state_f.is_fresh(),
        format!("{} state age: {}", t.mav, state_f.label()),
    );
    row(
        ui,
        hb_f.is_fresh(),
        format!("{} heartbeat age: {}", t.mav, hb_f.label()),
    );

    if let Some(s) = &t.state {
        let s = &s.value;
        let fresh = state_f.is_fresh();
        let family = match s.autopilot.family {
            AutopilotFamily::ArduPilot => "ArduPilot",
            AutopilotFamily::Px4 => "PX4",
            AutopilotFamily::Other => "other autopilot",
        };
        row(
            ui,
            fresh,
            format!(
                "{} autopilot: {family} {:?}, {}",
                t.mav,
                s.autopilot.mode,
                if s.autopilot.armed { "ARMED" } else { "disarmed" }
            ),
        );
        let ap_link = if s.link.autopilot_link_ok {
            "autopilot link ok".to_string()
        } else {
            format!("autopilot link LOST ({:.1} s)", s.link.autopilot_silence_s)
        };
        row(
            ui,
            fresh,
            format!("{ap_link}, {} MAVLink errors", s.link.mavlink_errors),
        );
        let pct = s
            .battery
            .remaining_frac
            .map(|f| format!(", {:.0} %", f * 100.0))
            .unwrap_or_default();
        row(
            ui,
            fresh,
            format!("{} battery: {:.1} V{pct}", t.mav, s.battery.voltage_v),
        );
        let acc = |a: Option<f64>| a.map(|v| format!("{v:.1} m")).unwrap_or_else(|| "?".into());
        row(
            ui,
            fresh,
            format!(
                "{} GPS: {:?}, {} sats, ±{} h, ±{} v",
                t.mav,
                s.gps.fix,
                s.gps.satellites,
                acc(s.gps.h_acc_m),
                acc(s.gps.v_acc_m)
            ),
        );
        let p = s.position_enu_m;
        let v = s.velocity_enu_mps;
        let yaw_deg = s
            .attitude
            .to_rot()
            .map(|r| frd_euler_from_enu(&r).2.to_degrees().rem_euclid(360.0))
            .unwrap_or(f64::NAN);
        row(
            ui,
            fresh,
            format!(
                "ENU [{:.1}, {:.1}, {:.1}] m, {:.1} m/s, heading {yaw_deg:.0}°",
                p[0],
                p[1],
                p[2],
                v[0].hypot(v[1])
            ),
        );
    } else {
        row(ui, false, format!("{}: no vehicle state yet", t.mav));
    }

    if let Some(h) = &t.heartbeat {
        let h = &h.value;
        let fresh = hb_f.is_fresh();
        let mission = h.mission.map(|m| format!("{m:?}")).unwrap_or_else(|| "?".into());
        row(ui, fresh, format!("{} mission: {mission}", t.mav));
        let rec = if h.recording { "RECORDING" } else { "off" };
        let text = match &h.recorder {
            Some(r) => format!(
                "{} recording: {rec}, {} frames recorded, {} dropped, {} free",
                t.mav,
                r.frames_recorded,
                r.frames_dropped,
                r.free_disk_bytes.map_or_else(|| "? disk".to_string(), disk_label)
            ),
            None => format!("{} recording: {rec}", t.mav),
        };
        row(ui, fresh, text);
    }
    let det_fresh = t
        .detections
        .as_ref()
        .is_some_and(|d| now.seconds_since(d.received) <= l.perception_stale_s);
    let status = t
        .estimate
        .as_ref()
        .map(|e| format!("{:?}", e.value.status))
        .unwrap_or_else(|| "no estimate".into());
    let boxes = t.detections.as_ref().map(|d| d.value.detections.len()).unwrap_or(0);
    row(
        ui,
        det_fresh,
        format!(
            "{} perception: {:.1} det/s ({boxes} boxes), {:.1} est/s, {status}",
            t.mav,
            t.detection_rate_hz(now),
            t.estimate_rate_hz(now)
        ),
    );
}

/// Free disk in GB (MB below 1 GB), as the operator reads it.
pub fn disk_label(bytes: u64) -> String {
    const GB: f64 = 1e9;
    let b = bytes as f64;
    if b >= GB {
        format!("{:.1} GB", b / GB)
    } else {
        format!("{:.0} MB", b / 1e6)
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn disk_labels() {
        assert_eq!(super::disk_label(12_345_000_000), "12.3 GB");
        assert_eq!(super::disk_label(250_000_000), "250 MB");
        assert_eq!(super::disk_label(0), "0 MB");
    }
}
