//! The offline job as a child process of the GUI: `PROGRAM fit --session S --out S/fit
//! --progress-lines`, its stdout and stderr read line by line on two threads, killed on
//! Cancel or when the window closes — with its whole process group, so that a wrapper script
//! given as `--fit-program` takes its children along. The thin shell under the
//! after-the-flight tab.

use std::io::{BufRead, BufReader, Read};
use std::os::unix::process::CommandExt;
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
            // Its own process group (id = its pid), to be killed as a whole.
            .process_group(0)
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

    /// Kills the job's process group and reaps the job.
    pub fn cancel(&mut self) -> Ended {
        kill_group(&mut self.child);
        Ended::Cancelled
    }
}

impl Drop for FitChild {
    fn drop(&mut self) {
        // A running offline job is ours: do not leave it behind when the window closes.
        if let Ok(None) = self.child.try_wait() {
            kill_group(&mut self.child);
        }
    }
}

/// SIGKILL to the child's process group (its pid: `process_group(0)`), then reap the child.
fn kill_group(child: &mut Child) {
    if let Ok(pgid) = i32::try_from(child.id()) {
        // SAFETY: kill(2) with a negative pid signals that process group; no memory involved.
        unsafe {
            libc::kill(-pgid, libc::SIGKILL);
        }
    }
    let _ = child.kill();
    let _ = child.wait();
}
