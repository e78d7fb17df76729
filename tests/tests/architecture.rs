//! The invariants of ARCHITECTURE.md that a machine can check: pure cores import no I/O, no
//! async runtime and no clock; protocol depends on no other crate of ours; keys are spelled
//! only in protocol; the companion never depends on the simulator.

use std::path::{Path, PathBuf};

use aircap_tests::workspace_root;

/// Paths (files or directories) that hold pure cores.
const PURE_CORES: &[&str] = &[
    "protocol/src",
    "body/src",
    "companion/src/mission",
    "companion/src/safety",
    "companion/src/cdt",
    "companion/src/formation",
    "companion/src/control",
    "companion/src/autopilot/clock.rs",
    "companion/src/perception/projection.rs",
    "companion/src/perception/roi.rs",
    "companion/src/perception/loop_core.rs",
    "companion/src/camera/clock.rs",
    "companion/src/camera/yuyv.rs",
    "companion/src/camera/packing.rs",
    "companion/src/camera/v4l2/negotiate.rs",
    "groundstation/src/fit",
    "groundstation/src/tracking_eval.rs",
    "hil/src/world",
];

/// Files in a pure crate that are allowed to read files (loaders at the edge of the crate).
const LOADERS: &[&str] = &[
    "body/src/npz_read.rs",
    "body/src/npz_model.rs",
    "body/src/motion/npz.rs",
    "groundstation/src/fit/prior/vposer.rs",
    "groundstation/src/fit/prior/gaussian.rs",
    "hil/src/world/person/motion.rs",
];

const FORBIDDEN: &[(&str, &str)] = &[
    ("tokio::", "async runtime"),
    ("zenoh::", "network"),
    ("mavlink::", "autopilot link"),
    ("std::net", "sockets"),
    ("std::fs", "files"),
    ("File::open", "files"),
    ("SystemTime", "wall clock"),
    ("Instant::now", "clock"),
    ("thread_rng", "unseeded randomness"),
    ("rand::rng()", "unseeded randomness"),
];

fn rust_files(p: &Path, out: &mut Vec<PathBuf>) {
    if p.is_file() {
        if p.extension().is_some_and(|e| e == "rs") {
            out.push(p.to_path_buf());
        }
    } else if let Ok(dir) = std::fs::read_dir(p) {
        for e in dir.flatten() {
            rust_files(&e.path(), out);
        }
    }
}

/// Source text without `//` comments and without `#[cfg(test)]` modules' bodies is overkill
/// here: tests inside pure cores must obey the same rules, so only comments are stripped.
fn code_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.split("//").next().unwrap_or("")))
        .filter(|(_, l)| !l.trim().is_empty())
}

#[test]
fn pure_cores_do_no_io_and_read_no_clock() {
    let root = workspace_root();
    let mut violations = vec![];
    for core in PURE_CORES {
        let p = root.join(core);
        assert!(
            p.exists(),
            "{core} is listed as a pure core but does not exist: update this test and ARCHITECTURE.md"
        );
        let mut files = vec![];
        rust_files(&p, &mut files);
        for f in files {
            let rel = f.strip_prefix(&root).unwrap().to_string_lossy().to_string();
            if LOADERS.contains(&rel.as_str()) {
                continue;
            }
            let text = std::fs::read_to_string(&f).unwrap();
            for (n, line) in code_lines(&text) {
                for (pat, what) in FORBIDDEN {
                    if line.contains(pat) {
                        violations.push(format!("{rel}:{n}: `{pat}` ({what}) in a pure core"));
                    }
                }
            }
        }
    }
    assert!(violations.is_empty(), "\n{}", violations.join("\n"));
}

#[test]
fn protocol_depends_on_no_crate_of_ours() {
    let toml = std::fs::read_to_string(workspace_root().join("protocol/Cargo.toml")).unwrap();
    assert!(
        !toml.lines().any(|l| l.trim_start().starts_with("aircap-")),
        "protocol/Cargo.toml depends on one of our crates"
    );
}

#[test]
fn companion_never_depends_on_the_simulator() {
    let toml = std::fs::read_to_string(workspace_root().join("companion/Cargo.toml")).unwrap();
    let deps = toml.split("[dev-dependencies]").next().unwrap();
    assert!(
        !deps.contains("aircap-hil"),
        "companion depends on aircap-hil outside dev-dependencies"
    );
}

#[test]
fn zenoh_keys_are_spelled_only_in_protocol() {
    let root = workspace_root();
    let mut files = vec![];
    for dir in [
        "transport/src",
        "body/src",
        "companion/src",
        "groundstation/src",
        "hil/src",
    ] {
        rust_files(&root.join(dir), &mut files);
    }
    let mut violations = vec![];
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        for (n, line) in code_lines(&text) {
            if line.contains("\"aircap/") {
                violations.push(format!("{}:{n}", f.strip_prefix(&root).unwrap().display()));
            }
        }
    }
    assert!(
        violations.is_empty(),
        "key expressions spelled outside protocol::keys:\n{}",
        violations.join("\n")
    );
}
