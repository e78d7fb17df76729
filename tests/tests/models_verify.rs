//! The prepared models pass their verification (every converted ONNX model against its
//! original runtime — LiteRT for the TFLite models, TF.js for MoveNet — the SSD on a real
//! photograph, the body model and the motion clips),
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
    let litert = v["onnx_vs_litert"].as_object().expect("onnx_vs_litert section");
    for model in [
        "ssd_mobilenetv2_oidv4",
        "blazepose_detector",
        "blazepose_landmark_full",
        "blazepose_landmark_lite",
        "blazepose_landmark_heavy",
    ] {
        assert!(
            litert.contains_key(&format!("{model}.onnx")),
            "verification report has no LiteRT comparison of {model} (a cache prepared before it was added: run scripts/prepare-models.sh): {s:.400}"
        );
    }
    // The second keypoint family, against TF.js on random and real images.
    let tfjs = &v["onnx_vs_tfjs"]["movenet_thunder.onnx"];
    assert!(
        tfjs.is_object(),
        "verification report has no TF.js comparison of movenet_thunder (run scripts/prepare-models.sh): {s:.400}"
    );
    let cases = tfjs["cases"].as_object().expect("per-input cases");
    assert!(
        cases.keys().any(|k| k.starts_with("random")) && cases.keys().any(|k| k.ends_with("_person_crop")),
        "MoveNet must be compared on random and real images: {cases:?}"
    );
    for (name, e) in tfjs["outputs"].as_object().expect("per-output errors") {
        let rel_l2 = e["rel_l2"].as_f64().expect("rel_l2");
        assert!(rel_l2 <= 1e-4, "MoveNet {name} rel_l2 {rel_l2} against TF.js");
    }
}
