//! The application: pumps the link into the model once per frame, derives alerts, resends
//! unanswered commands, and lays out the views. `frame` is all a test harness needs.

use std::sync::Arc;

use aircap_protocol::keys::FleetKeys;
use aircap_protocol::{CommandKind, CommandTarget, Timestamp};

use super::config::GuiConfig;
use super::link::{Link, LinkStatus};
use super::model::FleetModel;
use super::views;
use crate::operator::client::{fresh_request_id, wall_now};

pub type Clock = Arc<dyn Fn() -> Timestamp + Send + Sync>;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tab {
    Live,
    AfterFlight,
}

pub struct GuiApp {
    pub model: FleetModel,
    pub link: Option<Link>,
    pub fleet: FleetKeys,
    pub config: GuiConfig,
    pub tab: Tab,
    pub controls: views::commands::Controls,
    pub map: views::map::MapView,
    pub thumbnails: views::thumbnails::ThumbnailCache,
    pub after_flight: views::after_flight::AfterFlight,
    clock: Clock,
    screenshot_requested: bool,
    started: Option<Timestamp>,
}

impl GuiApp {
    pub fn new(config: GuiConfig, link: Option<Link>) -> anyhow::Result<Self> {
        let fleet = FleetKeys::new(&config.fleet)?;
        let mut model = FleetModel::default();
        model.geofence = config.geofence;
        let mut after_flight = views::after_flight::AfterFlight::new(&config.recordings_dir);
        let mut tab = Tab::Live;
        if let Some(run) = &config.show_run {
            after_flight.open_run(run.parent().unwrap_or(run), run);
            tab = Tab::AfterFlight;
        }
        Ok(GuiApp {
            model,
            link,
            fleet,
            tab,
            controls: views::commands::Controls::default(),
            map: views::map::MapView::default(),
            thumbnails: views::thumbnails::ThumbnailCache::default(),
            after_flight,
            config,
            clock: Arc::new(wall_now),
            screenshot_requested: false,
            started: None,
        })
    }

    /// Replace the wall clock (tests that step time).
    pub fn with_clock(mut self, clock: Clock) -> Self {
        self.clock = clock;
        self
    }

    pub fn now(&self) -> Timestamp {
        (self.clock)()
    }

    /// Take what the link received, derive alerts, resend unanswered commands.
    pub fn pump(&mut self, now: Timestamp) {
        if let Some(link) = &self.link {
            for m in link.drain() {
                self.model.apply(m, now);
            }
        }
        self.model.evaluate(now);
        for cmd in self.model.commands.due_resends(now) {
            if let Some(link) = &self.link {
                link.send(cmd);
            }
        }
    }

    /// Send a command now (after any confirmation): tracked for acks, then published.
    pub fn dispatch(&mut self, kind: CommandKind, target: CommandTarget, now: Timestamp) {
        if let CommandKind::SetFormation(f) = &kind {
            self.model.formation = *f;
        }
        let known = self.model.companions();
        match self
            .model
            .commands
            .issue(fresh_request_id(), kind, target, &known, now, self.config.ack_timeout_s)
        {
            Ok(cmd) => {
                self.controls.error = None;
                match &self.link {
                    Some(link) => link.send(cmd),
                    None => self.controls.error = Some("no link: command not sent".into()),
                }
            }
            Err(e) => self.controls.error = Some(e.to_string()),
        }
    }

    fn link_label(&self) -> String {
        match self.link.as_ref().map(|l| l.status()) {
            None => "no link".into(),
            Some(LinkStatus::Connecting) => "Zenoh: connecting".into(),
            Some(LinkStatus::Up) => "Zenoh: up".into(),
            Some(LinkStatus::Failed(e)) => {
                // Its start only: the top bar must keep room for the tabs.
                let first: String = e.chars().take(60).collect();
                format!(
                    "Zenoh: FAILED: {first}{}",
                    if e.chars().count() > 60 { "…" } else { "" }
                )
            }
        }
    }

    /// One frame of the whole window.
    pub fn frame(&mut self, ui: &mut egui::Ui) {
        let now = self.now();
        self.pump(now);
        let started = *self.started.get_or_insert(now);
        let link_label = self.link_label();

        egui::Panel::top("top")
            .frame(views::style::panel_frame(ui.style()))
            .show(ui, |ui| {
                ui.horizontal(|ui| {
                    ui.heading("AirCap ground station");
                    ui.label(format!("fleet {}", self.fleet.fleet()));
                    ui.label(link_label);
                    ui.separator();
                    ui.selectable_value(&mut self.tab, Tab::Live, "Live");
                    ui.selectable_value(&mut self.tab, Tab::AfterFlight, "After the flight");
                });
                views::alerts::banner(ui, &self.model, now);
            });

        match self.tab {
            Tab::Live => self.live(ui, now),
            Tab::AfterFlight => self.after_flight.show(ui, &self.config.fit_program),
        }

        if let Some(req) = views::commands::confirmation(ui.ctx(), &mut self.controls) {
            self.dispatch(req.0, req.1, now);
        }

        if let Some((path, after_s)) = self.config.screenshot.clone()
            && !self.screenshot_requested
            && now.seconds_since(started) >= after_s
        {
            self.screenshot_requested = true;
            let ctx = ui.ctx().clone();
            ui.ctx().request_screenshot(move |image| {
                match super::screenshot::save_png(&image, &path) {
                    Ok(()) => tracing::info!(path = %path.display(), "screenshot saved"),
                    Err(e) => tracing::error!("screenshot: {e:#}"),
                }
                ctx.send_viewport_cmd(egui::ViewportCommand::Close);
                ctx.request_repaint();
            });
        }
    }

    fn live(&mut self, ui: &mut egui::Ui, now: Timestamp) {
        egui::Panel::left("mavs")
            .default_size(330.0)
            .frame(views::style::panel_frame(ui.style()))
            .show(ui, |ui| {
                egui::ScrollArea::vertical().id_salt("mav_scroll").show(ui, |ui| {
                    views::mav_panel::show_all(ui, &self.model, now);
                });
            });
        egui::Panel::right("ops")
            .default_size(340.0)
            .frame(views::style::panel_frame(ui.style()))
            .show(ui, |ui| {
                egui::ScrollArea::vertical().id_salt("ops_scroll").show(ui, |ui| {
                    if let Some((kind, target)) = views::commands::show(ui, &self.model, &mut self.controls, now) {
                        self.dispatch(kind, target, now);
                    }
                    ui.separator();
                    views::alerts::list(ui, &self.model, now);
                });
            });
        egui::Panel::bottom("thumbs")
            .default_size(150.0)
            .frame(views::style::panel_frame(ui.style()))
            .show(ui, |ui| {
                self.thumbnails.show(ui, &self.model, now);
            });
        egui::CentralPanel::default()
            .frame(views::style::central_frame(ui.style()))
            .show(ui, |ui| {
                self.map.show(ui, &self.model, now);
            });
    }
}

impl eframe::App for GuiApp {
    fn clear_color(&self, visuals: &egui::Visuals) -> [f32; 4] {
        views::style::clear_color(visuals)
    }

    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.frame(ui);
        // Ages and timeouts change without messages arriving: redraw at least at 10 Hz.
        ui.ctx().request_repaint_after(std::time::Duration::from_millis(100));
    }
}
