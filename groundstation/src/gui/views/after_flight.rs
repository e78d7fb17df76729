//! After the flight: the recorded sessions, the offline job (`aircap-gs fit`) run as a child
//! process with its progress and a Cancel button, and a fitted run's results — the 3D view
//! with a timeline, the skeleton over a chosen camera's image, and the evaluation plots.

use std::path::{Path, PathBuf};

use egui::Color32;

use super::{camera_overlay, plots, scene3d};
use crate::gui::fit_child::{Ended, FitChild};
use crate::gui::model::fit_progress::FitProgress;
use crate::gui::model::fit_result::{FitResult, Timeline};
use crate::gui::model::orbit::OrbitCamera;
use crate::gui::results_loader::{SessionEntry, list_sessions, load_run};
use crate::offline::evaluation_out::{STEP1_ONLINE, STEP2_FORWARD, STEP2_SMOOTHED};

const ERROR: Color32 = Color32::from_rgb(255, 90, 70);

pub struct AfterFlight {
    dir: PathBuf,
    pub sessions: Vec<SessionEntry>,
    scan_error: Option<String>,
    job: Option<FitChild>,
    pub progress: FitProgress,
    /// How the last job ended (shown until the next one starts).
    ended: Option<String>,
    /// The run folder shown and its session folder.
    shown: Option<(PathBuf, PathBuf)>,
    pub result: Option<FitResult>,
    load_error: Option<String>,
    pub timeline: Timeline,
    orbit: OrbitCamera,
    overlay_mav: Option<u16>,
    /// Show the image around the skeleton rather than all of it.
    overlay_zoom: bool,
    pub overlay: camera_overlay::OverlayImage,
}

impl AfterFlight {
    pub fn new(dir: &Path) -> Self {
        let mut a = AfterFlight {
            dir: dir.to_path_buf(),
            sessions: vec![],
            scan_error: None,
            job: None,
            progress: FitProgress::default(),
            ended: None,
            shown: None,
            result: None,
            load_error: None,
            timeline: Timeline::default(),
            orbit: OrbitCamera::default(),
            overlay_mav: None,
            overlay_zoom: true,
            overlay: camera_overlay::OverlayImage::default(),
        };
        a.rescan();
        a
    }

    pub fn rescan(&mut self) {
        match list_sessions(&self.dir) {
            Ok(s) => {
                self.sessions = s;
                self.scan_error = None;
            }
            Err(e) => self.scan_error = Some(e),
        }
    }

    /// The running job's process id (tests check it is gone after Cancel).
    pub fn job_pid(&self) -> Option<u32> {
        self.job.as_ref().map(|j| j.pid())
    }

    /// Shows a run folder's results (`session` holds its recordings).
    pub fn open_run(&mut self, session: &Path, run: &Path) {
        match load_run(run) {
            Ok(r) => {
                let k = r.best_observed_frame();
                self.orbit.frame_points(&r.scene_points(k));
                self.overlay_mav = r.frames.get(k).and_then(|f| f.cameras.first()).map(|c| c.mav);
                self.timeline = Timeline { frame: k };
                self.result = Some(r);
                self.load_error = None;
            }
            Err(e) => {
                self.result = None;
                self.load_error = Some(e);
            }
        }
        self.shown = Some((run.to_path_buf(), session.to_path_buf()));
    }

    fn start(&mut self, program: &Path, session: &Path) {
        self.progress = FitProgress::default();
        self.ended = None;
        match FitChild::start(program, session) {
            Ok(c) => self.job = Some(c),
            Err(e) => self.ended = Some(format!("starting {} fit: {e}", program.display())),
        }
    }

    /// Moves the job's output into the progress and notices its end.
    fn pump_job(&mut self) {
        let Some(job) = &mut self.job else { return };
        for l in job.drain() {
            self.progress.feed(&l);
        }
        if let Some(status) = job.poll() {
            for l in job.drain() {
                self.progress.feed(&l);
            }
            let (session, out) = (job.session.clone(), job.out.clone());
            self.job = None;
            self.ended = Some(if status.success() {
                "finished".into()
            } else {
                format!("failed ({status})")
            });
            self.rescan();
            if status.success() {
                self.open_run(&session, &out);
            }
        }
    }

    pub fn show(&mut self, ui: &mut egui::Ui, fit_program: &Path) {
        self.pump_job();
        egui::Panel::left("sessions")
            .default_size(330.0)
            .frame(super::style::panel_frame(ui.style()))
            .show(ui, |ui| {
                egui::ScrollArea::vertical()
                    .id_salt("sessions_scroll")
                    .show(ui, |ui| self.sessions_panel(ui, fit_program));
            });
        egui::CentralPanel::default()
            .frame(super::style::central_frame(ui.style()))
            .show(ui, |ui| {
                egui::ScrollArea::vertical()
                    .id_salt("results_scroll")
                    .show(ui, |ui| self.results(ui));
            });
    }

    fn sessions_panel(&mut self, ui: &mut egui::Ui, fit_program: &Path) {
        ui.heading("Recorded sessions");
        ui.horizontal(|ui| {
            ui.label(format!("in {}", self.dir.display()));
            if ui.button("Rescan").clicked() {
                self.rescan();
            }
        });
        if let Some(e) = &self.scan_error {
            ui.colored_label(ERROR, e);
        }
        let running = self.job.is_some();
        let (mut start, mut open) = (None, None);
        for s in &self.sessions {
            ui.separator();
            ui.label(egui::RichText::new(&s.name).strong());
            ui.label(format!(
                "{} recordings, {} fitted run{}",
                s.recordings,
                s.runs.len(),
                if s.runs.len() == 1 { "" } else { "s" }
            ));
            ui.horizontal_wrapped(|ui| {
                if ui
                    .add_enabled(!running, egui::Button::new(format!("Fit {}", s.name)))
                    .clicked()
                {
                    start = Some(s.path.clone());
                }
                for run in &s.runs {
                    let name = run
                        .file_name()
                        .map(|n| n.to_string_lossy().into_owned())
                        .unwrap_or_default();
                    let shown = self.shown.as_ref().is_some_and(|(r, _)| r == run);
                    if ui.selectable_label(shown, format!("Show {}/{name}", s.name)).clicked() {
                        open = Some((s.path.clone(), run.clone()));
                    }
                }
            });
        }
        if self.sessions.is_empty() && self.scan_error.is_none() {
            ui.label("no session folders with recordings");
        }
        if let Some(s) = start {
            self.start(fit_program, &s);
        }
        if let Some((s, r)) = open {
            self.open_run(&s, &r);
        }

        ui.separator();
        if let Some(job) = &mut self.job {
            ui.label(format!("fitting {}", job.session.display()));
            ui.add(
                egui::ProgressBar::new(self.progress.fraction())
                    .text(format!("fit progress: {}", self.progress.label())),
            );
            if ui.button("Cancel").clicked() {
                if job.cancel() == Ended::Cancelled {
                    self.ended = Some("cancelled".into());
                }
                self.job = None;
            }
            ui.ctx().request_repaint_after(std::time::Duration::from_millis(200));
        }
        if let Some(e) = &self.ended {
            ui.label(format!("fit job: {e}"));
        }
        if self.job.is_some() || !self.progress.log.is_empty() {
            egui::ScrollArea::vertical()
                .id_salt("fit_log")
                .stick_to_bottom(true)
                .max_height(220.0)
                .show(ui, |ui| {
                    for l in self.progress.log.iter().rev().take(200).rev() {
                        ui.monospace(l);
                    }
                });
        }
    }

    fn results(&mut self, ui: &mut egui::Ui) {
        if let Some(e) = &self.load_error {
            ui.colored_label(ERROR, e);
        }
        let (Some(r), Some((_, session))) = (&self.result, &self.shown) else {
            ui.label("Select a fitted run to see its results.");
            return;
        };
        let n = r.frames.len();
        if n == 0 {
            ui.label(format!("{}: no fitted frames", r.run));
            return;
        }
        ui.heading(format!("Results: {}", r.run));
        // The timeline: scrubber and steps.
        ui.horizontal(|ui| {
            if ui.button("Previous frame").clicked() {
                self.timeline.step(-1, n);
            }
            let mut k = self.timeline.frame.min(n - 1);
            ui.add(egui::Slider::new(&mut k, 0..=n - 1).text("timeline frame"));
            self.timeline.frame = k;
            if ui.button("Next frame").clicked() {
                self.timeline.step(1, n);
            }
        });
        let k = self.timeline.frame.min(n - 1);
        let f = &r.frames[k];
        ui.label(format!(
            "frame {} of {n} at {:.2} s: {} cameras, {} keypoints{}",
            k + 1,
            f.time_s,
            f.cameras.len(),
            f.keypoints,
            if f.low_confidence { ", low confidence" } else { "" }
        ));
        let width = ui.available_width();
        ui.columns(2, |cols| {
            cols[0].label(egui::RichText::new("3D: fitted skeleton and refined cameras").strong());
            scene3d::show(&mut cols[0], r, k, &mut self.orbit, 340.0);
            cols[1].horizontal_wrapped(|ui| {
                ui.label(egui::RichText::new("Skeleton over camera").strong());
                for m in &r.mavs {
                    let sel = self.overlay_mav == Some(*m);
                    if ui.selectable_label(sel, format!("camera mav{m}")).clicked() {
                        self.overlay_mav = Some(*m);
                    }
                }
                ui.checkbox(&mut self.overlay_zoom, "zoom to the person");
            });
            if let Some(m) = self.overlay_mav {
                let w = width / 2.0 - 10.0;
                camera_overlay::show(&mut cols[1], r, session, k, m, &mut self.overlay, w, self.overlay_zoom);
            }
        });
        ui.separator();
        match &r.evaluation {
            None => {
                ui.label("no evaluation.json in this run (no reference, or an older run)");
            }
            Some(ev) if ev.variants.is_empty() && ev.tracks.is_empty() => {
                ui.label("evaluation: no reference in this session");
            }
            Some(ev) => {
                let t = Some(f.time_s);
                let mpjpe: Vec<plots::Series> = ev
                    .variants
                    .iter()
                    .enumerate()
                    .map(|(i, v)| plots::Series {
                        name: &v.name,
                        time_s: &v.time_s,
                        value_m: &v.mpjpe_m,
                        color: plots::PALETTE[i % plots::PALETTE.len()],
                    })
                    .collect();
                plots::line_plot(ui, "MPJPE per frame", &mpjpe, t, 105.0);
                let root: Vec<plots::Series> = ev
                    .variants
                    .iter()
                    .enumerate()
                    .map(|(i, v)| plots::Series {
                        name: &v.name,
                        time_s: &v.time_s,
                        value_m: &v.root_error_m,
                        color: plots::PALETTE[i % plots::PALETTE.len()],
                    })
                    .collect();
                plots::line_plot(ui, "Root error per frame", &root, t, 105.0);
                let tracks: Vec<plots::Series> = ev
                    .tracks
                    .iter()
                    .map(|tr| plots::Series {
                        name: match tr.name.as_str() {
                            STEP1_ONLINE => "Step 1 (online)",
                            STEP2_FORWARD => "Step 2 forward",
                            STEP2_SMOOTHED => "Step 2 smoothed",
                            other => other,
                        },
                        time_s: &tr.time_s,
                        value_m: &tr.error_m,
                        color: match tr.name.as_str() {
                            STEP1_ONLINE => plots::PALETTE[0],
                            STEP2_FORWARD => plots::PALETTE[3],
                            _ => plots::PALETTE[2],
                        },
                    })
                    .collect();
                plots::line_plot(ui, "Person track error: Step 1 vs Step 2", &tracks, t, 105.0);
            }
        }
    }
}
