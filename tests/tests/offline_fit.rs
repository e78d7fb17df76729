//! The main job end to end, as real processes: `aircap-hil` (3 MAVs, 640×480 rendered cameras,
//! the walking person, `--truth-record`), three `aircap-companion`s from the example hil
//! configs with the real ONNX detector, recording from the ground up; `aircap-gcs` for record,
//! takeoff, follow, stop; then `aircap-gs fit` over the session folder. Asserted from its
//! `summary.json`: the fitted motion against the simulator's truth (MPJPE, PA-MPJPE, root
//! error under bounds, see docs/offline.md for the measurements behind them), Step 2's root
//! error below Step 1's, Step 3 with camera refinement not worse than without, the BVH, the GLB
//! (Khronos validator) and the data files written; a re-run hits the keypoint cache; the session
//! fitted as 3 shards through the shipped Slurm scripts and merged equals the single run. A
//! synthetic motion's GLB passes the validator with the model's exact counts.

mod companion_support;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use aircap_tests::{ChildGuard, bin_path, khronos_validate_gltf, workspace_root};
use aircap_transport::free_loopback_port;
use companion_support::{GcsCli, free_mavlink_base, hil_companion_config, spawn_companions};

/// Bounds (metres) on the main fit (sequence mode, Step 2 cameras refined, no ground term).
/// Measured on this 2-core machine under load (the hil rendered 3–7 frames/s per camera):
/// MPJPE 0.199 m, PA-MPJPE 0.106 m, root 0.387 m (docs/offline.md); the bounds leave room
/// for run-to-run spread (real-time processes, a different number of frames each run).
const MPJPE_BOUND_M: f64 = 0.30;
const PA_MPJPE_BOUND_M: f64 = 0.18;
const ROOT_BOUND_M: f64 = 0.8;
const CAPTURE_S: u64 = 20;

fn f(v: &serde_json::Value, path: &[&str]) -> f64 {
    let mut x = v;
    for k in path {
        x = &x[*k];
    }
    x.as_f64()
        .unwrap_or_else(|| panic!("summary.json has no number at {path:?}: {v:#}"))
}

#[test]
fn a_hil_capture_becomes_fitted_motion_close_to_the_truth() {
    let models = workspace_root().join("models/cache/manifest.json");
    assert!(
        models.is_file(),
        "models not prepared: run scripts/prepare-models.sh ({} missing)",
        models.display()
    );
    let dir = tempfile::tempdir().unwrap();
    let session = dir.path().join("session");
    std::fs::create_dir_all(&session).unwrap();
    let base = free_mavlink_base();
    let hub = free_loopback_port();
    let mut hil_cmd = Command::new(bin_path("aircap-hil").unwrap());
    hil_cmd
        .current_dir(workspace_root())
        .args(["--mavlink-base-port", &base.to_string()])
        .args(["--zenoh-listen", &hub.to_string()])
        .args(["--gps-fix-after-s", "1"])
        .arg("--truth-record")
        .arg(session.join("truth.mcap"))
        .env("RUST_LOG", "info,zenoh=warn")
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(dir.path().join("hil.log")).unwrap());
    let mut hil = ChildGuard::spawn("aircap-hil", &mut hil_cmd).unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let configs: Vec<_> = (1..=3u16)
        .map(|i| {
            hil_companion_config(
                dir.path(),
                i,
                base + 10 * (i - 1),
                free_loopback_port(),
                hub,
                &session,
                &[],
            )
        })
        .collect();
    let companions = spawn_companions(&configs);
    let cli = GcsCli::new(hub);
    let gcs = |args: &[&str]| cli.run(args);
    cli.wait_for_companions(3, Duration::from_secs(90));
    let (ok, text) = gcs(&["cmd", "record-start", "e2e"]);
    assert!(ok && text.matches("Completed").count() == 3, "record-start: {text}");
    let (ok, text) = gcs(&["cmd", "takeoff", "8", "--timeout-s", "90", "--wait", "completed"]);
    assert!(
        ok && text.matches("Completed").count() == 3,
        "takeoff: {text}\nhil log:\n{}",
        std::fs::read_to_string(dir.path().join("hil.log")).unwrap_or_default()
    );
    let (ok, text) = gcs(&["cmd", "follow"]);
    assert!(ok, "follow: {text}");
    std::thread::sleep(Duration::from_secs(CAPTURE_S));
    let (ok, text) = gcs(&["cmd", "record-stop"]);
    assert!(ok, "record-stop: {text}");
    drop(companions);
    // SIGINT: the simulator finishes its truth file.
    let _ = Command::new("kill").args(["-INT", &hil.pid().to_string()]).status();
    let t_stop = Instant::now();
    while hil.is_running() && t_stop.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(100));
    }
    let names: Vec<String> = std::fs::read_dir(&session)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    assert!(
        names.iter().filter(|n| n.starts_with("e2e_mav")).count() == 3,
        "{names:?}"
    );

    let run = |out: &Path| {
        let o = Command::new(bin_path("aircap-gs").unwrap())
            .current_dir(workspace_root())
            .args(["fit", "--quiet", "--session"])
            .arg(&session)
            .arg("--out")
            .arg(out)
            .stderr(Stdio::inherit())
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&o.stdout).to_string();
        eprintln!("{text}");
        assert!(o.status.success(), "aircap-gs fit failed:\n{text}");
        let s: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
        s
    };
    // For working on the fit without flying again: keep a copy of the session.
    if let Some(keep) = std::env::var_os("AIRCAP_OFFLINE_FIT_KEEP") {
        let keep = PathBuf::from(keep);
        std::fs::create_dir_all(&keep).unwrap();
        for name in &names {
            std::fs::copy(session.join(name), keep.join(name)).unwrap();
        }
        eprintln!("session kept in {}", keep.display());
    }
    let out = dir.path().join("fit");
    let s = run(&out);
    eprintln!("{}", std::fs::read_to_string(out.join("report.md")).unwrap());
    for file in [
        "report.md",
        "motion.bvh",
        "motion.glb",
        "result.mcap",
        "fit.npz",
        "fit.json",
        "summary.json",
        "evaluation.json",
    ] {
        let md = std::fs::metadata(out.join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert!(md.len() > 100, "{file} is {} bytes", md.len());
    }
    // Overlays: the fitted skeleton over the cameras' frames, valid PNGs.
    let overlays: Vec<PathBuf> = std::fs::read_dir(out.join("overlays"))
        .expect("overlays/ written")
        .map(|e| e.unwrap().path())
        .collect();
    assert!(overlays.len() >= 3, "{overlays:?}");
    for p in &overlays {
        let bytes = std::fs::read(p).unwrap();
        assert!(bytes.starts_with(b"\x89PNG"), "{} is not a PNG", p.display());
    }
    // The skinned body with the motion passes the Khronos validator, with every fitted frame a key.
    let glb = khronos_validate_gltf(&out.join("motion.glb")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(glb["info"]["animationCount"], 1, "{glb}");
    assert_eq!(glb["info"]["hasSkins"], true, "{glb}");
    let fit_json: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("fit.json")).unwrap()).unwrap();
    // The Foxglove result, read by the Python mcap package: a skeleton and a camera transform
    // message per fitted frame, on the recordings' clock.
    let o = Command::new("python3")
        .arg(workspace_root().join("scripts/read_mcap.py"))
        .arg(out.join("result.mcap"))
        .arg("--json")
        .output()
        .expect("python3 (scripts/setup.sh)");
    assert!(
        o.status.success(),
        "read_mcap.py: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let rm: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // serde_json writes a non-finite cost as null: those frames are not drawn.
    let fitted = fit_json["frames"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|fr| fr["cost"].is_number())
        .count() as f64;
    assert_eq!(rm["topics"]["/fit/skeleton"]["schema"], "foxglove.SceneUpdate", "{rm}");
    assert_eq!(f(&rm["topics"]["/fit/skeleton"], &["count"]), fitted, "{rm}");
    assert_eq!(f(&rm["topics"]["/tf"], &["count"]), fitted, "{rm}");
    assert!(
        f(&rm["topics"]["/fit/skeleton"], &["first_ns"]) > 1.0e18,
        "UNIX nanoseconds: {rm}"
    );
    // The recorded images of the fitted views, copied into the result in the refined frames.
    let images: f64 = rm["topics"]
        .as_object()
        .unwrap()
        .iter()
        .filter(|(t, _)| t.starts_with("/fit/camera") && t.ends_with("/image"))
        .map(|(t, v)| {
            assert_eq!(v["schema"], "foxglove.CompressedImage", "{t}: {v}");
            f(v, &["count"])
        })
        .sum();
    let views: f64 = s["mavs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| f(m, &["in_fitted_frames"]))
        .sum();
    assert!(
        images >= fitted && images <= views,
        "{images} images for {fitted} fitted frames with {views} views: {rm}"
    );
    // One overlay video per MAV: animated GIFs that decode, with every frame of the window.
    for m in s["mavs"].as_array().unwrap() {
        let p = out.join(format!("overlay_mav{}.gif", f(m, &["mav"])));
        let file = std::fs::File::open(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        let decoder = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(file)).unwrap();
        let n = image::AnimationDecoder::into_frames(decoder)
            .collect_frames()
            .unwrap()
            .len();
        assert!(n >= 5, "{}: {n} frames", p.display());
    }
    // Times are seconds since the session's start (not since 1970: calibrations are latched
    // at log time 0 and must not start the session).
    let t_first = f(&fit_json["frames"][0], &["time_s"]);
    assert!((0.0..120.0).contains(&t_first), "first fitted frame at {t_first} s");
    // Every MAV's images made it into the recordings and the fit.
    for m in s["mavs"].as_array().unwrap() {
        assert!(f(m, &["images"]) >= 20.0, "{m}");
        assert!(f(m, &["in_fitted_frames"]) >= 5.0, "{m}");
    }
    let v = s["variants"].as_array().unwrap();
    let main = &v[0];
    assert_eq!(main["name"], "step3 sequence");
    assert!(f(main, &["evaluated"]) >= 10.0, "{main}");
    assert!(f(main, &["mpjpe_m"]) < MPJPE_BOUND_M, "{main}");
    assert!(f(main, &["pa_mpjpe_m"]) < PA_MPJPE_BOUND_M, "{main}");
    assert!(f(main, &["root_mean_m"]) < ROOT_BOUND_M, "{main}");
    // Step 2 (offline, smoothed) beats Step 1 (online, as recorded).
    let (s1, s2) = (f(&s, &["step1_online", "mean_m"]), f(&s, &["step2_smoothed", "mean_m"]));
    assert!(s2 < s1, "Step 2 root error {s2} m is not below Step 1's {s1} m");
    // Camera refinement is not worse than the fit without it.
    let refined = v.iter().find(|x| x["name"] == "step3 per-frame").unwrap();
    let fixed = v.iter().find(|x| x["name"] == "no refinement").unwrap();
    // Within 1 cm: the per-frame fit with and without refinement measured 0.210 / 0.205 m.
    assert!(
        f(refined, &["mpjpe_m"]) <= f(fixed, &["mpjpe_m"]) + 0.01,
        "refined {refined} vs logged {fixed}"
    );
    // A re-run into another folder takes every keypoint from the cache, with the same result.
    let out2 = dir.path().join("fit2");
    let s2 = run(&out2);
    assert_eq!(f(&s2, &["keypoint_cache", "computed"]), 0.0, "{s2}");
    assert_eq!(s2["variants"][0]["mpjpe_m"], main["mpjpe_m"], "not deterministic");

    // The same session as a cluster job: the shipped Slurm array script run as its tasks would
    // be (SLURM_ARRAY_TASK_ID 1..3, separate processes, their own keypoint cache), then the
    // shipped merge script. The merge must equal the single run frame for frame.
    let cluster = dir.path().join("cluster");
    let gs_dir = bin_path("aircap-gs").unwrap().parent().unwrap().to_path_buf();
    let path = format!("{}:{}", gs_dir.display(), std::env::var("PATH").unwrap_or_default());
    // A shipped script over (session, cluster folder) with these variables: success, output.
    let script = |rel: &str, vars: &[(&str, String)]| {
        let mut c = Command::new("bash");
        c.arg(workspace_root().join(rel))
            .arg(&session)
            .arg(&cluster)
            .current_dir(workspace_root())
            .env("PATH", &path);
        for (k, v) in vars {
            c.env(k, v);
        }
        let o = c.output().unwrap();
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        (o.status.success(), text)
    };
    let shards = 3;
    // The detection pass, then the fit pass, as `deploy/slurm/submit.sh` chains them.
    for pass in ["detect", "fit"] {
        for k in 1..=shards {
            let (ok, text) = script(
                "deploy/slurm/fit-array.sbatch",
                &[
                    ("AIRCAP_PASS", pass.to_string()),
                    ("SLURM_ARRAY_TASK_ID", k.to_string()),
                    ("SLURM_ARRAY_TASK_COUNT", shards.to_string()),
                    ("SLURM_CPUS_PER_TASK", "2".to_string()),
                ],
            );
            eprintln!("{pass} shard {k}/{shards}: {text}");
            assert!(ok, "{pass} shard {k}/{shards} failed: {text}");
        }
    }
    let (ok, text) = script("deploy/merge.sh", &[]);
    eprintln!("merge: {text}");
    assert!(ok, "merge failed: {text}");
    let parts = std::fs::read_dir(cluster.join("parts"))
        .unwrap()
        .filter(|e| e.as_ref().unwrap().path().join("part.bin").is_file())
        .count();
    assert!(
        parts >= 2,
        "the session split into {parts} parts only: nothing was merged"
    );
    let merged: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cluster.join("fit/fit.json")).unwrap()).unwrap();
    let (a, b) = (
        fit_json["frames"].as_array().unwrap(),
        merged["frames"].as_array().unwrap(),
    );
    assert_eq!(a.len(), b.len(), "frames: single {} vs merged {}", a.len(), b.len());
    let mut worst = 0.0f64;
    for (x, y) in a.iter().zip(b) {
        assert_eq!(x["time_s"], y["time_s"], "frame times differ");
        assert_eq!(x["cost"].is_number(), y["cost"].is_number(), "at {}", x["time_s"]);
        let (jx, jy) = (
            x["joints_enu_m"].as_array().unwrap(),
            y["joints_enu_m"].as_array().unwrap(),
        );
        assert_eq!(jx.len(), jy.len());
        for (p, q) in jx.iter().zip(jy) {
            for i in 0..3 {
                worst = worst.max((p[i].as_f64().unwrap() - q[i].as_f64().unwrap()).abs());
            }
        }
    }
    eprintln!(
        "{parts} shards merged vs single run: {} frames, max joint difference {worst:e} m",
        a.len()
    );
    // Every frame is the same problem in both (whole blocks, the same Step 2, boxes and keypoints
    // at f32 precision whether computed or cached), so the joints agree to rounding; 1 µm is far
    // below the solver's own tolerance and allows for ONNX Runtime's float reductions.
    assert!(worst < 1e-6, "merged shards differ from the single run by {worst} m");
    let sm: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cluster.join("fit/summary.json")).unwrap()).unwrap();
    assert_eq!(f(&sm, &["merged_from"]), parts as f64, "{sm}");
    // The detection pass left nothing for the fit shards to detect.
    let detect = sm["stages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|x| x["stage"] == "detect")
        .unwrap();
    assert_eq!(f(detect, &["items"]), 0.0, "fit shards ran the detector: {detect}");
    for (x, y) in s["variants"]
        .as_array()
        .unwrap()
        .iter()
        .zip(sm["variants"].as_array().unwrap())
    {
        assert_eq!(x["name"], y["name"]);
        for k in ["mpjpe_m", "pa_mpjpe_m", "root_mean_m"] {
            let (p, q) = (f(x, &[k]), f(y, &[k]));
            assert!((p - q).abs() < 1e-6, "{}: {k} single {p} vs merged {q}", x["name"]);
        }
    }
    for file in [
        "report.md",
        "motion.bvh",
        "motion.glb",
        "result.mcap",
        "fit.npz",
        "evaluation.json",
    ] {
        assert!(cluster.join("fit").join(file).is_file(), "merge wrote no {file}");
    }
}

/// The GLB writer on a synthetic motion (irregular frame times, every joint moving, a large
/// rotation), checked by the Khronos validator: no errors, no warnings, and the counts it reports
/// are the model's own. (The skinning maths is checked against the model's LBS by the unit test
/// `offline::glb::tests`.)
#[test]
fn a_synthetic_motions_glb_passes_the_khronos_validator() {
    use aircap_body::motion::{MotionClip, Playback};
    use aircap_body::{BodyModel, Shape};
    use aircap_groundstation::offline::bvh::TimedPose;
    use aircap_groundstation::offline::glb::write_glb;
    let model = BodyModel::embedded_default();
    let clip = MotionClip::procedural_walk(1.2);
    let mut poses = Vec::new();
    let mut t = 0.0;
    while t < 3.0 {
        let mut pose = clip.sample(t, Playback::Loop);
        pose.root_translation_m.x += 0.5 * t;
        poses.push(TimedPose { time_s: 2.0 + t, pose });
        t += 0.025 + 0.03 * (t * 5.0).sin().abs();
    }
    let (bytes, stats) = write_glb(&model, &Shape(vec![0.4; model.num_shape()]), &poses).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("motion.glb");
    std::fs::write(&path, &bytes).unwrap();
    let r = khronos_validate_gltf(&path).unwrap_or_else(|e| panic!("{e}"));
    eprintln!("{}", r["info"]);
    let info = &r["info"];
    assert_eq!(info["totalVertexCount"], model.num_vertices(), "{info}");
    assert_eq!(info["totalTriangleCount"], model.faces().len(), "{info}");
    assert_eq!(info["animationCount"], 1, "{info}");
    assert_eq!(info["hasSkins"], true, "{info}");
    assert_eq!(info["hasDefaultScene"], true, "{info}");
    assert!(info["maxInfluences"].as_u64().unwrap() <= 4, "{info}");
    assert_eq!(stats.keyframes, poses.len());
    assert_eq!(stats.joints, model.num_joints());
}
