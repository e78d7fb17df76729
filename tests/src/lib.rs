//! Helpers for the workspace-level integration tests: locating the workspace's binaries and
//! running them as real child processes that are always cleaned up.

use std::path::{Path, PathBuf};
use std::process::{Child, Command};

/// The directory cargo put this test's binaries in (`target/<profile>`).
pub fn target_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("the test binary knows its own path");
    // target/<profile>/deps/<test-binary>
    exe.parent()
        .and_then(Path::parent)
        .map(Path::to_path_buf)
        .expect("test binary lives in target/<profile>/deps")
}

/// Path of a workspace binary, with a clear message when it was not built.
pub fn bin_path(name: &str) -> anyhow::Result<PathBuf> {
    let p = target_dir().join(name);
    if p.is_file() {
        Ok(p)
    } else {
        anyhow::bail!(
            "binary {name} not found at {} — run the tests with `cargo test --workspace` so every binary is built",
            p.display()
        )
    }
}

/// The workspace root (for scenario and config files).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ sits in the workspace root")
        .to_path_buf()
}

/// A child process that is killed when dropped, so a failing test never leaks daemons.
pub struct ChildGuard {
    pub name: String,
    pub child: Child,
}

impl ChildGuard {
    pub fn spawn(name: &str, cmd: &mut Command) -> anyhow::Result<Self> {
        let child = cmd.spawn().map_err(|e| anyhow::anyhow!("starting {name}: {e}"))?;
        Ok(ChildGuard {
            name: name.to_string(),
            child,
        })
    }

    /// Whether the process is still running.
    pub fn is_running(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
