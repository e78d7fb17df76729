//! After the flight: the recorded sessions, and the offline job (`aircap-gs fit <session>`)
//! run as a child process with its output as progress and a cancel button.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};

pub struct AfterFlight {
    dir: PathBuf,
    sessions: Vec<PathBuf>,
    scan_error: Option<String>,
    job: Option<Job>,
}

struct Job {
    session: PathBuf,
    child: Child,
    lines: Arc<Mutex<Vec<String>>>,
    finished: Option<String>,
}

/// Session directories under `dir` (each holds the MAVs' MCAP files), newest name last.
pub fn list_sessions(dir: &Path) -> Result<Vec<PathBuf>, String> {
    let rd = std::fs::read_dir(dir).map_err(|e| format!("reading {}: {e}", dir.display()))?;
    let mut out: Vec<PathBuf> = rd
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .collect();
    out.sort();
    Ok(out)
}

impl AfterFlight {
    pub fn new(dir: &Path) -> Self {
        let mut a = AfterFlight {
            dir: dir.to_path_buf(),
            sessions: vec![],
            scan_error: None,
            job: None,
        };
        a.rescan();
        a
    }

    fn rescan(&mut self) {
        match list_sessions(&self.dir) {
            Ok(s) => {
                self.sessions = s;
                self.scan_error = None;
            }
            Err(e) => self.scan_error = Some(e),
        }
    }

    fn start(&mut self, program: &Path, session: &Path) {
        let lines = Arc::new(Mutex::new(Vec::new()));
        let spawned = Command::new(program)
            .arg("fit")
            .arg(session)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn();
        match spawned {
            Ok(mut child) => {
                for pipe in [
                    child
                        .stdout
                        .take()
                        .map(|p| Box::new(p) as Box<dyn std::io::Read + Send>),
                    child
                        .stderr
                        .take()
                        .map(|p| Box::new(p) as Box<dyn std::io::Read + Send>),
                ]
                .into_iter()
                .flatten()
                {
                    let l = lines.clone();
                    std::thread::spawn(move || {
                        for line in BufReader::new(pipe).lines().map_while(Result::ok) {
                            if let Ok(mut v) = l.lock() {
                                v.push(line);
                            }
                        }
                    });
                }
                self.job = Some(Job {
                    session: session.to_path_buf(),
                    child,
                    lines,
                    finished: None,
                });
            }
            Err(e) => {
                self.job = None;
                self.scan_error = Some(format!("starting {} fit: {e}", program.display()));
            }
        }
    }

    pub fn show(&mut self, ui: &mut egui::Ui, fit_program: &Path) {
        ui.heading("Recorded sessions");
        ui.horizontal(|ui| {
            ui.label(format!("in {}", self.dir.display()));
            if ui.button("Rescan").clicked() {
                self.rescan();
            }
        });
        if let Some(e) = &self.scan_error {
            ui.colored_label(egui::Color32::from_rgb(255, 90, 70), e);
        }
        let running = self.job.as_ref().is_some_and(|j| j.finished.is_none());
        let mut start = None;
        for s in &self.sessions {
            ui.horizontal(|ui| {
                ui.label(
                    s.file_name()
                        .map(|n| n.to_string_lossy().to_string())
                        .unwrap_or_default(),
                );
                if ui.add_enabled(!running, egui::Button::new("Fit")).clicked() {
                    start = Some(s.clone());
                }
            });
        }
        if let Some(s) = start {
            self.start(fit_program, &s);
        }
        if let Some(job) = &mut self.job {
            ui.separator();
            if job.finished.is_none()
                && let Ok(Some(status)) = job.child.try_wait()
            {
                job.finished = Some(format!("finished: {status}"));
            }
            ui.label(format!(
                "fit {}: {}",
                job.session.display(),
                job.finished.as_deref().unwrap_or("running…")
            ));
            if job.finished.is_none() {
                ui.ctx().request_repaint_after(std::time::Duration::from_millis(200));
                if ui.button("Cancel").clicked() {
                    let _ = job.child.kill();
                    let _ = job.child.wait();
                    job.finished = Some("cancelled".into());
                }
            }
            let lines = job.lines.lock().map(|v| v.clone()).unwrap_or_default();
            egui::ScrollArea::vertical()
                .stick_to_bottom(true)
                .max_height(300.0)
                .show(ui, |ui| {
                    for l in lines.iter().rev().take(200).rev() {
                        ui.monospace(l);
                    }
                });
        }
    }
}

impl Drop for AfterFlight {
    fn drop(&mut self) {
        // A running offline job is ours: do not leave it behind when the window closes.
        if let Some(job) = &mut self.job
            && job.finished.is_none()
        {
            let _ = job.child.kill();
            let _ = job.child.wait();
        }
    }
}
