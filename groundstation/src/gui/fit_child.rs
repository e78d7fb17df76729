//! The offline job as a child process of the GUI: `PROGRAM fit --session S --out S/fit
//! --progress-lines`, its stdout and stderr read line by line on two threads, killed on
//! Cancel or when the window closes. The thin shell under the after-the-flight tab.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};

/// The run folder the GUI's fits write into (`<session>/fit`).
pub const RUN_DIR: &str = "fit";

pub struct FitChild {
    pub session: PathBuf,
    pub out: PathBuf,
    child: Child,
    lines: Arc<Mutex<Vec<String>>>,
}

/// How a job ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Ended {
    Exited(ExitStatus),
    Cancelled,
}

impl FitChild {
    pub fn start(program: &Path, session: &Path) -> std::io::Result<FitChild> {
        let out = session.join(RUN_DIR);
        let mut child = Command::new(program)
            .arg("fit")
            .arg("--session")
            .arg(session)
            .arg("--out")
            .arg(&out)
            .arg("--progress-lines")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()?;
        let lines = Arc::new(Mutex::new(Vec::new()));
        let pipes: [Option<Box<dyn Read + Send>>; 2] = [
            child.stdout.take().map(|p| Box::new(p) as Box<dyn Read + Send>),
            child.stderr.take().map(|p| Box::new(p) as Box<dyn Read + Send>),
        ];
        for pipe in pipes.into_iter().flatten() {
            let l = lines.clone();
            std::thread::spawn(move || {
                for line in BufReader::new(pipe).lines().map_while(Result::ok) {
                    if let Ok(mut v) = l.lock() {
                        v.push(line);
                    }
                }
            });
        }
        Ok(FitChild {
            session: session.to_path_buf(),
            out,
            child,
            lines,
        })
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// The lines printed since the last call.
    pub fn drain(&self) -> Vec<String> {
        self.lines
            .lock()
            .map(|mut v| std::mem::take(&mut *v))
            .unwrap_or_default()
    }

    /// `Some` once the process has exited.
    pub fn poll(&mut self) -> Option<ExitStatus> {
        self.child.try_wait().ok().flatten()
    }

    /// Kills the job and reaps it.
    pub fn cancel(&mut self) -> Ended {
        let _ = self.child.kill();
        let _ = self.child.wait();
        Ended::Cancelled
    }
}

impl Drop for FitChild {
    fn drop(&mut self) {
        // A running offline job is ours: do not leave it behind when the window closes.
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}
