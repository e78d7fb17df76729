//! Commands to one or all MAVs, the confirmation of flight commands, and each command's
//! acknowledgements per MAV (or their absence after the timeout).

use aircap_protocol::{CommandKind, CommandTarget, FormationSettings, MavId, Timestamp};

use crate::gui::model::FleetModel;
use crate::gui::model::commands::{AckView, command_label, is_flight_command};

/// The operator's inputs for the command panel.
#[derive(Debug, Clone)]
pub struct Controls {
    /// `None` = all MAVs.
    pub target: Option<MavId>,
    pub takeoff_altitude_m: f64,
    pub formation: FormationSettings,
    pub session_name: String,
    /// A flight command waiting for the operator's confirmation.
    pub confirm: Option<(CommandKind, CommandTarget)>,
    pub error: Option<String>,
}

impl Default for Controls {
    fn default() -> Self {
        Controls {
            target: None,
            takeoff_altitude_m: 8.0,
            formation: FormationSettings::default(),
            session_name: String::new(),
            confirm: None,
            error: None,
        }
    }
}

pub fn target_label(t: CommandTarget) -> String {
    match t {
        CommandTarget::AllMavs => "all MAVs".into(),
        CommandTarget::Mav(m) => m.to_string(),
    }
}

/// A session name from the wall clock, when the operator left it empty.
fn default_session(now: Timestamp) -> String {
    let s = now.as_secs_f64().max(0.0) as u64;
    let day = s / 86_400;
    format!("session-{day}-{:02}{:02}{:02}", (s / 3600) % 24, (s / 60) % 60, s % 60)
}

/// Draw the panel; returns a command to send right away (record commands, or none: flight
/// commands go to `controls.confirm` first).
pub fn show(
    ui: &mut egui::Ui,
    model: &FleetModel,
    c: &mut Controls,
    now: Timestamp,
) -> Option<(CommandKind, CommandTarget)> {
    ui.heading("Commands");
    ui.horizontal_wrapped(|ui| {
        ui.label("Target:");
        ui.selectable_value(&mut c.target, None, "All MAVs");
        for m in model.companions() {
            ui.selectable_value(&mut c.target, Some(m), m.to_string());
        }
    });
    let target = c.target.map(CommandTarget::Mav).unwrap_or(CommandTarget::AllMavs);
    let mut asked: Option<CommandKind> = None;

    ui.horizontal(|ui| {
        if ui.button("Take off").clicked() {
            asked = Some(CommandKind::Takeoff {
                altitude_m: c.takeoff_altitude_m,
            });
        }
        ui.add(
            egui::DragValue::new(&mut c.takeoff_altitude_m)
                .range(2.0..=50.0)
                .speed(0.5)
                .suffix(" m"),
        );
    });
    ui.horizontal_wrapped(|ui| {
        for (label, kind) in [
            ("Follow", CommandKind::Follow),
            ("Hold", CommandKind::Hold),
            ("Land", CommandKind::Land),
            ("Return", CommandKind::ReturnToLaunch),
        ] {
            if ui.button(label).clicked() {
                asked = Some(kind);
            }
        }
        let abort = egui::Button::new(egui::RichText::new("ABORT").strong().color(egui::Color32::WHITE))
            .fill(egui::Color32::from_rgb(180, 30, 30));
        if ui.add(abort).clicked() {
            asked = Some(CommandKind::Abort);
        }
    });
    ui.collapsing("Formation", |ui| {
        let f = &mut c.formation;
        egui::Grid::new("formation_grid").num_columns(2).show(ui, |ui| {
            for (label, v, lo, hi) in [
                ("radius", &mut f.radius_m, 2.0, 50.0),
                ("altitude above person", &mut f.altitude_above_person_m, 2.0, 40.0),
                ("min separation", &mut f.min_separation_m, 1.0, 20.0),
            ] {
                ui.label(label);
                ui.add(egui::DragValue::new(v).range(lo..=hi).speed(0.2).suffix(" m"));
                ui.end_row();
            }
        });
        if ui.button("Apply formation").clicked() {
            asked = Some(CommandKind::SetFormation(*f));
        }
    });
    ui.horizontal(|ui| {
        ui.label("Session:");
        ui.add(
            egui::TextEdit::singleline(&mut c.session_name)
                .hint_text("auto")
                .desired_width(140.0),
        );
    });
    let mut now_send = None;
    ui.horizontal(|ui| {
        if ui.button("Record start").clicked() {
            if c.session_name.trim().is_empty() {
                c.session_name = default_session(now);
            }
            now_send = Some((
                CommandKind::RecordStart {
                    session: c.session_name.trim().to_string(),
                },
                target,
            ));
        }
        if ui.button("Record stop").clicked() {
            now_send = Some((CommandKind::RecordStop, target));
        }
    });
    if let Some(kind) = asked {
        if is_flight_command(&kind) {
            c.confirm = Some((kind, target));
        } else {
            now_send = Some((kind, target));
        }
    }
    if let Some(e) = &c.error {
        ui.colored_label(egui::Color32::from_rgb(255, 90, 70), e);
    }

    ui.separator();
    ui.heading("Acknowledgements");
    for cmd in model.commands.newest_first().take(8) {
        let age = now.seconds_since(cmd.sent).max(0.0);
        ui.label(
            egui::RichText::new(format!(
                "{} -> {} ({age:.0} s ago)",
                cmd.label,
                target_label(cmd.command.target)
            ))
            .strong(),
        );
        for (mav, v) in cmd.views(now) {
            let color = match &v {
                AckView::Accepted | AckView::Completed => egui::Color32::from_rgb(90, 200, 90),
                AckView::Waiting => ui.visuals().weak_text_color(),
                _ => egui::Color32::from_rgb(255, 90, 70),
            };
            ui.colored_label(color, format!("{mav}: {}", v.label()));
        }
    }
    now_send
}

/// The confirmation dialog of a pending flight command; returns it once confirmed.
pub fn confirmation(ctx: &egui::Context, c: &mut Controls) -> Option<(CommandKind, CommandTarget)> {
    let (kind, target) = c.confirm.clone()?;
    let mut decided: Option<bool> = None;
    egui::Modal::new(egui::Id::unique("confirm_flight_command")).show(ctx, |ui| {
        ui.heading("Confirm flight command");
        ui.label(format!("{} for {}?", command_label(&kind), target_label(target)));
        ui.horizontal(|ui| {
            if ui.button("Confirm").clicked() {
                decided = Some(true);
            }
            if ui.button("Cancel").clicked() {
                decided = Some(false);
            }
        });
    });
    match decided {
        Some(true) => {
            c.confirm = None;
            Some((kind, target))
        }
        Some(false) => {
            c.confirm = None;
            None
        }
        None => None,
    }
}
