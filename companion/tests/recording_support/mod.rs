//! The independent MCAP reader (the Python `mcap` package) for the recording tests: a missing
//! python3 or package fails the test with the command that installs it.

use std::path::Path;
use std::process::Command;

/// Messages the Python reader yields in each default mode, and whether it found a summary.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PyCounts {
    /// `make_reader(f).iter_messages()` (a seekable file: `SeekingReader`).
    pub make_reader: u64,
    /// `NonSeekingReader(f).iter_messages()`.
    pub non_seeking: u64,
    /// Poses among `make_reader`'s messages.
    pub poses: u64,
    pub has_summary: bool,
}

const SCRIPT: &str = r#"
import json, sys
from mcap.reader import make_reader, NonSeekingReader
p = sys.argv[1]
out = {}
with open(p, "rb") as f:
    r = make_reader(f)
    n = 0; poses = 0
    for schema, channel, message in r.iter_messages():
        n += 1
        poses += channel.topic == "/vehicle/pose"
    out["make_reader"] = n; out["poses"] = poses
with open(p, "rb") as f:
    out["has_summary"] = make_reader(f).get_summary() is not None
with open(p, "rb") as f:
    out["non_seeking"] = sum(1 for _ in NonSeekingReader(f).iter_messages())
print(json.dumps(out))
"#;

pub fn python_counts(path: &Path) -> PyCounts {
    let out = Command::new("python3").arg("-c").arg(SCRIPT).arg(path).output();
    let out = match out {
        Ok(o) => o,
        Err(e) => panic!(
            "python3 is not runnable ({e}): install python3 and run scripts/setup.sh (it installs the `mcap` package)"
        ),
    };
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !stderr.contains("No module named 'mcap'"),
        "the Python `mcap` package is missing: pip install -r scripts/requirements-test.txt (scripts/setup.sh does)"
    );
    assert!(
        out.status.success(),
        "the independent reader failed on {} in its default mode:\n{stderr}",
        path.display()
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    PyCounts {
        make_reader: v["make_reader"].as_u64().unwrap(),
        non_seeking: v["non_seeking"].as_u64().unwrap(),
        poses: v["poses"].as_u64().unwrap(),
        has_summary: v["has_summary"].as_bool().unwrap(),
    }
}

/// `scripts/read_mcap.py FILE --json`, parsed.
pub fn read_mcap_py(path: &Path) -> serde_json::Value {
    let script = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../scripts/read_mcap.py"));
    let o = Command::new("python3")
        .arg(script)
        .arg(path)
        .arg("--json")
        .output()
        .unwrap_or_else(|e| panic!("python3 is not runnable ({e}): install python3 and run scripts/setup.sh"));
    assert!(
        o.status.success(),
        "read_mcap.py failed on {}: {}",
        path.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}
