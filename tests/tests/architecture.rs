//! The invariants of ARCHITECTURE.md that a machine can check: pure cores import no I/O, no
//! async runtime and no clock; protocol depends on no other crate of ours; keys are spelled
//! only in protocol; the companion never depends on the simulator; the perception crate is a
//! library without network or async runtime, which the ground station uses instead of the
//! companion daemon.

use std::path::{Path, PathBuf};

use aircap_tests::workspace_root;

/// Paths (files or directories) that hold pure cores.
const PURE_CORES: &[&str] = &[
    "protocol/src",
    "body/src",
    "companion/src/mission",
    "companion/src/safety",
    "companion/src/formation",
    "companion/src/control",
    "companion/src/autopilot/clock.rs",
    "companion/src/perception/loop_core.rs",
    // The whole perception crate but its named shells (PERCEPTION_SHELLS) and loader.
    "perception/src",
    "companion/src/camera/clock.rs",
    "companion/src/camera/yuyv.rs",
    "companion/src/camera/packing.rs",
    "companion/src/camera/v4l2/negotiate.rs",
    "groundstation/src/fit",
    "groundstation/src/tracking_eval.rs",
    "groundstation/src/health_eval.rs",
    // The offline job's pure cores (its shells: mcap_stream, session, images, keypoint_cache,
    // outputs, report, job).
    "groundstation/src/offline/fleet_smoother.rs",
    "groundstation/src/offline/step2.rs",
    "groundstation/src/offline/step3.rs",
    "groundstation/src/offline/evaluate.rs",
    "groundstation/src/offline/bvh.rs",
    "groundstation/src/offline/range.rs",
    "groundstation/src/offline/blocks.rs",
    "groundstation/src/offline/part.rs",
    "groundstation/src/offline/frame_rate.rs",
    "groundstation/src/offline/poses.rs",
    "groundstation/src/offline/channels.rs",
    "groundstation/src/offline/overlay.rs",
    "groundstation/src/offline/evaluation_out.rs",
    // The GUI's model (fleet state, alerts, commands, orbit camera, fitted runs); its shells:
    // link, results_loader, fit_child, views.
    "groundstation/src/gui/model",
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
    // The one loader of model descriptions (reads the TOML; parsing is pure).
    "perception/src/description.rs",
];

/// The perception crate's ONNX Runtime shells: the only files there that may use `ort`
/// (sessions load model files, the runtime library is found on disk).
const PERCEPTION_SHELLS: &[&str] = &["perception/src/onnx_detector.rs", "perception/src/runtime.rs"];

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
            if LOADERS.contains(&rel.as_str()) || PERCEPTION_SHELLS.contains(&rel.as_str()) {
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

/// The `[dependencies]` section of a crate's manifest (without dev-dependencies).
fn runtime_dependencies(manifest: &str) -> String {
    let text = std::fs::read_to_string(workspace_root().join(manifest)).unwrap();
    let after = text
        .split_once("[dependencies]")
        .map(|(_, rest)| rest)
        .unwrap_or_else(|| panic!("{manifest} has no [dependencies]"));
    after.split("\n[").next().unwrap().to_string()
}

fn depends_on(deps: &str, name: &str) -> bool {
    deps.lines().map(str::trim_start).any(|l| {
        l.starts_with(&format!("{name}.")) || l.starts_with(&format!("{name} ")) || l.starts_with(&format!("{name}="))
    })
}

#[test]
fn perception_is_a_library_without_network_async_runtime_or_daemon() {
    let deps = runtime_dependencies("perception/Cargo.toml");
    for forbidden in [
        "tokio",
        "zenoh",
        "mavlink",
        "mcap",
        "aircap-transport",
        "aircap-companion",
        "aircap-groundstation",
        "aircap-hil",
    ] {
        assert!(
            !depends_on(&deps, forbidden),
            "perception/Cargo.toml depends on {forbidden}: the perception crate is shared by the companion and the ground station and must stay a library"
        );
    }
    // `ort` only in the named shells.
    let root = workspace_root();
    let mut files = vec![];
    rust_files(&root.join("perception/src"), &mut files);
    assert!(!files.is_empty(), "perception/src has no Rust files");
    let mut violations = vec![];
    for f in files {
        let rel = f.strip_prefix(&root).unwrap().to_string_lossy().to_string();
        if PERCEPTION_SHELLS.contains(&rel.as_str()) {
            continue;
        }
        let text = std::fs::read_to_string(&f).unwrap();
        for (n, line) in code_lines(&text) {
            if line.contains("ort::") {
                violations.push(format!("{rel}:{n}"));
            }
        }
    }
    assert!(
        violations.is_empty(),
        "ONNX Runtime used outside the perception shells {PERCEPTION_SHELLS:?}:\n{}",
        violations.join("\n")
    );
}

#[test]
fn groundstation_uses_perception_not_the_companion_daemon() {
    let deps = runtime_dependencies("groundstation/Cargo.toml");
    assert!(
        !depends_on(&deps, "aircap-companion"),
        "groundstation/Cargo.toml depends on aircap-companion: use aircap-perception"
    );
    assert!(
        depends_on(&deps, "aircap-perception"),
        "groundstation/Cargo.toml should depend on aircap-perception for its keypoint detectors"
    );
    let companion = runtime_dependencies("companion/Cargo.toml");
    assert!(
        depends_on(&companion, "aircap-perception"),
        "companion/Cargo.toml should depend on aircap-perception"
    );
}

#[test]
fn zenoh_keys_are_spelled_only_in_protocol() {
    let root = workspace_root();
    let mut files = vec![];
    for dir in [
        "transport/src",
        "body/src",
        "perception/src",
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
