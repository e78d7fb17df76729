//! The prepared models pass their verification (every converted ONNX model against its
//! original runtime, the SSD on a real photograph, the body model and the motion clips),
//! re-run here on the cache that the tests use. Fails, naming the fix, when the cache is
//! missing — CI prepares it first (scripts/test.sh → scripts/setup.sh).

use std::process::Command;

use aircap_tests::workspace_root;

#[test]
fn prepared_models_pass_verification() {
    let root = workspace_root();
    if !root.join("models/cache/manifest.json").is_file() {
        if std::env::var("AIRCAP_ALLOW_MISSING_MODELS").is_ok_and(|v| v == "1") {
            eprintln!("models not prepared; skipped because AIRCAP_ALLOW_MISSING_MODELS=1");
            return;
        }
        panic!("models/cache is not prepared: run scripts/prepare-models.sh");
    }
    let out = Command::new("bash")
        .arg(root.join("scripts/prepare-models.sh"))
        .arg("--verify")
        .current_dir(&root)
        .output()
        .expect("running scripts/prepare-models.sh --verify");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "verification failed:\n{text}");
    // The report names every converted model; a verification that checked nothing must not pass.
    let report =
        std::fs::read_to_string(root.join("models/cache/verification.json")).expect("verification.json written");
    let v: serde_json::Value = serde_json::from_str(&report).expect("verification.json is JSON");
    let s = v.to_string();
    for model in ["ssd_mobilenetv2_oidv4", "blazepose_detector", "blazepose_landmark_full"] {
        assert!(
            s.contains(model),
            "verification report does not mention {model}: {s:.400}"
        );
    }
}
