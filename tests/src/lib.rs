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

/// The Khronos glTF validator (npm `gltf-validator`, installed into scripts/node-tools by
/// scripts/setup.sh) on one .glb/.gltf file: its JSON report, or why it could not run / what
/// it found wrong. Fails (never skips) when node or the package is missing.
pub fn khronos_validate_gltf(path: &Path) -> Result<serde_json::Value, String> {
    let tools = workspace_root().join("scripts/node-tools");
    if !tools.join("node_modules/gltf-validator").is_dir() {
        return Err(format!(
            "the glTF validator is not installed in {}: run scripts/setup.sh",
            tools.display()
        ));
    }
    let out = Command::new("node")
        .arg(tools.join("validate_gltf.mjs"))
        .arg(path)
        .output()
        .map_err(|e| format!("node must be installed (scripts/setup.sh): {e}"))?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    let report: serde_json::Value = serde_json::from_str(stdout.trim()).map_err(|e| {
        format!(
            "validator output is not JSON ({e}):\n{stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        )
    })?;
    let issues = &report["issues"];
    if !out.status.success() || issues["numErrors"] != 0 || issues["numWarnings"] != 0 {
        return Err(format!("{}: the glTF validator reports {issues:#}", path.display()));
    }
    Ok(report)
}
