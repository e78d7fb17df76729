//! The after-the-flight tab in the real egui UI (egui_kittest): a recordings folder with a
//! fitted session (real MCAP recordings in the companion's format and the run files the
//! offline job writes, through its own types and writer) is listed; showing the run gives the
//! 3D view, the skeleton over a camera's recorded image and the evaluation plots; the
//! timeline changes the frame shown. Fitting a session runs a real child process whose
//! progress lines move the progress bar, and Cancel kills it. With the real `aircap-gs` the
//! job's own progress lines reach the GUI and its failure on an unfittable session is shown.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use aircap_body::frames::enu_from_body_model;
use aircap_body::{BodyModel, Shape};
use aircap_groundstation::gui::{GuiApp, GuiConfig};
use aircap_groundstation::offline::channels::topics;
use aircap_groundstation::offline::evaluation_out::{Evaluation, TrackSeries, VariantSeries};
use aircap_groundstation::offline::outputs::{CameraOut, FrameOut, write_json};
use aircap_protocol::camera::Intrinsics;
use aircap_protocol::fixtures::vehicle_state;
use aircap_protocol::frames::{CameraMount, Quat};
use aircap_protocol::{CameraCalibration, MavId, Timestamp};
use aircap_transport::ZenohEndpoints;
use base64::Engine;
use egui_kittest::Harness;
use egui_kittest::kittest::{NodeT, Queryable};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

const T0: i64 = 1_800_000_000_000_000_000;
const FRAMES: usize = 10;
const FRAME_DT_S: f64 = 0.5;
const MAVS: [u16; 2] = [1, 2];

fn intrinsics() -> Intrinsics {
    Intrinsics {
        width_px: 320,
        height_px: 240,
        fx_px: 250.0,
        fy_px: 250.0,
        cx_px: 160.0,
        cy_px: 120.0,
        distortion: [0.0; 5],
    }
}

fn stamp_ns(frame: usize) -> i64 {
    T0 + (frame as f64 * FRAME_DT_S * 1e9) as i64
}

/// Where the person stands in a frame (walking north) and where each MAV's camera is.
fn person_enu_m(frame: usize) -> Vector3<f64> {
    Vector3::new(0.0, frame as f64 * 0.4, 0.0)
}

fn camera_enu_m(mav: u16, frame: usize) -> Vector3<f64> {
    let a = mav as f64 * 2.0;
    person_enu_m(frame) + Vector3::new(10.0 * a.cos(), 10.0 * a.sin(), 6.0)
}

/// `enu_from_optical` looking from `eye` at `at` (optical x right, y down, z forward).
fn look_at(eye: Vector3<f64>, at: Vector3<f64>) -> UnitQuaternion<f64> {
    let f = (at - eye).normalize();
    let r = f.cross(&Vector3::z()).normalize();
    let d = f.cross(&r);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[r, d, f])))
}

/// A frame's image: a gradient whose blue channel encodes the frame.
fn jpeg(frame: usize) -> Vec<u8> {
    let i = intrinsics();
    let img = image::RgbImage::from_fn(i.width_px, i.height_px, |x, y| {
        image::Rgb([(x / 2) as u8, (y / 2) as u8, (frame * 20) as u8])
    });
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 85)
        .encode(img.as_raw(), i.width_px, i.height_px, image::ExtendedColorType::Rgb8)
        .unwrap();
    out
}

/// One MAV's recording as the companion writes it: calibrations (latched at log time 0),
/// states at 10 Hz and one image per frame time.
fn write_recording(path: &Path, mav: u16) {
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .create(BufWriter::new(File::create(path).unwrap()))
        .unwrap();
    let mut channels: BTreeMap<&str, u16> = BTreeMap::new();
    for (topic, schema) in [
        (topics::STATE, "aircap.VehicleState"),
        (topics::IMAGE, "foxglove.CompressedImage"),
        (topics::CALIBRATION, "foxglove.CameraCalibration"),
        (topics::CAMERA_MOUNT, "aircap.CameraCalibration"),
    ] {
        let s = w.add_schema(schema, "jsonschema", b"{}").unwrap();
        channels.insert(topic, w.add_channel(s, topic, "json", &Default::default()).unwrap());
    }
    let mut seq = 0;
    let mut put = |w: &mut mcap::Writer<BufWriter<File>>, topic: &str, t: i64, data: &[u8]| {
        seq += 1;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: channels[topic],
                sequence: seq,
                log_time: t as u64,
                publish_time: t as u64,
            },
            data,
        )
        .unwrap();
    };
    let i = intrinsics();
    let fox = serde_json::json!({
        "timestamp": {"sec": T0 / 1_000_000_000, "nsec": 0}, "frame_id": "cam0",
        "width": i.width_px, "height": i.height_px, "distortion_model": "plumb_bob",
        "D": i.distortion, "K": [i.fx_px, 0.0, i.cx_px, 0.0, i.fy_px, i.cy_px, 0.0, 0.0, 1.0],
        "R": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], "P": vec![0.0_f64; 12],
    });
    put(&mut w, topics::CALIBRATION, 0, &serde_json::to_vec(&fox).unwrap());
    let c = CameraCalibration {
        mav: MavId(mav),
        camera: "cam0".into(),
        intrinsics: i,
        mount: CameraMount::pitched(30f64.to_radians(), 0.0, [0.1, 0.0, 0.0]),
    };
    put(&mut w, topics::CAMERA_MOUNT, 0, &serde_json::to_vec(&c).unwrap());
    let states = (FRAMES as f64 * FRAME_DT_S * 10.0) as usize;
    for k in 0..states {
        let t = T0 + k as i64 * 100_000_000;
        let p = camera_enu_m(mav, 0);
        let s = vehicle_state(MavId(mav), Timestamp::from_nanos(t), p.into(), Quat::IDENTITY);
        put(&mut w, topics::STATE, t, &serde_json::to_vec(&s).unwrap());
    }
    for f in 0..FRAMES {
        let t = stamp_ns(f);
        let body = serde_json::json!({
            "timestamp": {"sec": t / 1_000_000_000, "nsec": t % 1_000_000_000},
            "frame_id": "cam0", "format": "jpeg",
            "data": base64::engine::general_purpose::STANDARD.encode(jpeg(f)),
        });
        put(&mut w, topics::IMAGE, t, &serde_json::to_vec(&body).unwrap());
    }
    w.finish().unwrap();
}

/// The run folder `<session>/fit` as the offline job writes it: `fit.json` (its frame and
/// camera types) and `evaluation.json` (its evaluation type), through its JSON writer.
fn write_run(session: &Path) {
    let run = session.join("fit");
    std::fs::create_dir_all(&run).unwrap();
    let model = BodyModel::embedded_default();
    let e = enu_from_body_model();
    let rest = model.rest_joints(&Shape::zeros(model.num_shape()));
    let frames: Vec<FrameOut> = (0..FRAMES)
        .map(|f| {
            let joints: Vec<[f64; 3]> = rest.iter().map(|j| (e * j + person_enu_m(f)).into()).collect();
            let cameras = MAVS
                .iter()
                .enumerate()
                .map(|(ci, &mav)| {
                    let eye = camera_enu_m(mav, f);
                    let q = look_at(eye, person_enu_m(f) + Vector3::new(0.0, 0.0, 1.0));
                    CameraOut {
                        camera: ci,
                        mav,
                        image_stamp_ns: stamp_ns(f),
                        position_enu_m: eye.into(),
                        orientation_wxyz: [q.w, q.i, q.j, q.k],
                        correction_translation_m: [0.0; 3],
                        correction_rotation_rad: [0.0; 3],
                    }
                })
                .collect();
            FrameOut {
                stamp_ns: stamp_ns(f),
                time_s: f as f64 * FRAME_DT_S,
                root_translation_m: [0.0; 3],
                pose_axis_angle: vec![[0.0; 3]; model.num_joints()],
                shape: vec![0.0; model.num_shape()],
                joints_enu_m: joints,
                cameras,
                keypoints: 40,
                informative_views: 2,
                low_confidence: false,
                cost: 1.0,
            }
        })
        .collect();
    write_json(
        &run.join("fit.json"),
        &serde_json::json!({
            "session": session.display().to_string(),
            "variant": "step3 sequence",
            "session_start_ns": T0,
            "body_model": model.name(),
            "joint_names": model.joint_names(),
            "joint_parents": model.parents(),
            "mavs": MAVS,
            "intrinsics": [intrinsics(), intrinsics()],
            "frames": frames,
        }),
    )
    .unwrap();
    let t: Vec<f64> = (0..FRAMES).map(|f| f as f64 * FRAME_DT_S).collect();
    let ev = Evaluation {
        variants: vec![VariantSeries {
            name: "step3 sequence".into(),
            time_s: t.clone(),
            mpjpe_m: t.iter().map(|x| 0.15 + 0.01 * x).collect(),
            pa_mpjpe_m: t.iter().map(|_| 0.1).collect(),
            root_error_m: t.iter().map(|x| 0.4 - 0.02 * x).collect(),
        }],
        tracks: vec![
            TrackSeries {
                name: "step1_online".into(),
                time_s: t.clone(),
                error_m: t.iter().map(|_| 1.5).collect(),
            },
            TrackSeries {
                name: "step2_smoothed".into(),
                time_s: t.clone(),
                error_m: t.iter().map(|_| 0.6).collect(),
            },
        ],
    };
    write_json(&run.join("evaluation.json"), &ev).unwrap();
}

/// `<dir>/flight1` with two MAV recordings, fitted when `fitted`.
fn recordings(dir: &Path, fitted: bool) -> PathBuf {
    let s = dir.join("flight1");
    std::fs::create_dir_all(&s).unwrap();
    for m in MAVS {
        write_recording(&s.join(format!("flight1_mav{m}.mcap")), m);
    }
    if fitted {
        write_run(&s);
    }
    s
}

fn gui(recordings: &Path, fit_program: &Path) -> Harness<'static, GuiApp> {
    let mut config = GuiConfig::new("guiafter", ZenohEndpoints::loopback(0, &[]));
    config.recordings_dir = recordings.to_path_buf();
    config.fit_program = fit_program.to_path_buf();
    let app = GuiApp::new(config, None).unwrap();
    let mut h = Harness::builder()
        .with_size(egui::vec2(1500.0, 1100.0))
        .build_ui_state(|ui, app: &mut GuiApp| app.frame(ui), app);
    h.step();
    h.get_by_label("After the flight").click();
    h.step();
    h
}

fn wait_until(
    h: &mut Harness<'static, GuiApp>,
    what: &str,
    timeout_s: f64,
    ok: impl Fn(&Harness<'static, GuiApp>) -> bool,
) {
    let deadline = Instant::now() + Duration::from_secs_f64(timeout_s);
    loop {
        h.step();
        if ok(h) {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "timed out after {timeout_s} s waiting for: {what}"
        );
        std::thread::sleep(Duration::from_millis(30));
    }
}

fn has(h: &Harness<'static, GuiApp>, text: &str) -> bool {
    h.query_all_by_label_contains(text).next().is_some()
}

fn labels_containing(h: &Harness<'static, GuiApp>, text: &str) -> Vec<String> {
    h.query_all_by_label_contains(text)
        .filter_map(|n| n.accesskit_node().label())
        .collect()
}

#[test]
fn a_fitted_session_is_listed_and_shows_its_3d_view_overlay_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    recordings(dir.path(), true);
    let mut h = gui(dir.path(), Path::new("/nonexistent/aircap-gs"));
    assert!(has(&h, "flight1"), "the session is listed");
    assert!(
        has(&h, "2 recordings, 1 fitted run"),
        "{:?}",
        labels_containing(&h, "recordings")
    );
    assert!(has(&h, "Select a fitted run"), "nothing shown before selecting");

    h.get_by_label("Show flight1/fit").click();
    wait_until(&mut h, "the results", 5.0, |h| {
        has(h, "frame 1 of 10 at 0.00 s: 2 cameras")
    });
    assert!(has(&h, "3D: fitted skeleton and refined cameras"));
    let app = h.state();
    let r = app.after_flight.result.as_ref().expect("the run is loaded");
    assert_eq!(r.frames.len(), FRAMES);
    assert_eq!(r.bones(0).len(), 23, "the 24-joint skeleton has 23 bones");
    // The evaluation plots, with every point of each series.
    for t in [
        "MPJPE per frame",
        "Root error per frame",
        "Person track error: Step 1 vs Step 2",
        "step3 sequence (10 points)",
        "Step 1 (online) (10 points)",
        "Step 2 smoothed (10 points)",
    ] {
        assert!(has(&h, t), "shows {t:?}");
    }
    // The skeleton over mav1's recorded image of frame 1 (read from its MCAP).
    wait_until(&mut h, "mav1's image of frame 1", 10.0, |h| {
        has(h, "mav1 image at 0.000 s: 23 bones projected")
    });

    // The timeline: a step and the slider both change the frame, the image follows.
    h.get_by_label("Next frame").click();
    wait_until(&mut h, "frame 2", 2.0, |h| has(h, "frame 2 of 10 at 0.50 s"));
    wait_until(&mut h, "mav1's image of frame 2", 10.0, |h| {
        has(h, "mav1 image at 0.500 s: 23 bones projected")
    });
    h.get_by_role_and_label(egui::accesskit::Role::Slider, "timeline frame")
        .set_value_accesskit(7.0);
    wait_until(&mut h, "frame 8 from the slider", 2.0, |h| {
        has(h, "frame 8 of 10 at 3.50 s")
    });
    // Another camera.
    h.get_by_label("camera mav2").click();
    wait_until(&mut h, "mav2's image of frame 8", 10.0, |h| {
        has(h, "mav2 image at 3.500 s: 23 bones projected")
    });
    assert_eq!(h.state().after_flight.timeline.frame, 7);
}

/// A stand-in for `aircap-gs` that prints progress lines as the real job does (a real
/// process; its arguments and pid are written beside it).
fn fake_fit_program(dir: &Path) -> PathBuf {
    let p = dir.join("fake-aircap-gs.sh");
    let script = format!(
        "#!/bin/sh\necho \"$@\" > '{args}'\necho $$ > '{pid}'\nsleep 300 &\necho $! > '{grandchild}'\n\
         echo 'aircap-gs fit: starting'\n\
         echo 'progress index 0/1' >&2\ni=0\nwhile [ $i -lt 100000 ]; do\n  \
         echo \"progress detect $i/400\" >&2\n  i=$((i+1))\n  sleep 0.05\ndone\n",
        args = dir.join("args.txt").display(),
        pid = dir.join("pid.txt").display(),
        grandchild = dir.join("grandchild.txt").display()
    );
    std::fs::write(&p, script).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
    p
}

/// A process that exists and is not a zombie waiting to be reaped.
fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .is_ok_and(|s| s.rsplit(')').next().and_then(|r| r.split_whitespace().next()) != Some("Z"))
}

#[test]
fn fitting_shows_the_jobs_progress_and_cancel_stops_the_child() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("recordings");
    let session = recordings(&rec, false);
    let program = fake_fit_program(dir.path());
    let mut h = gui(&rec, &program);
    assert!(has(&h, "2 recordings, 0 fitted runs"));
    h.get_by_label("Fit flight1").click();
    wait_until(&mut h, "progress from the child", 10.0, |h| {
        has(h, "fit progress: stage 2/8: detect")
    });
    let pid = h.state().after_flight.job_pid().expect("a job runs");
    assert!(alive(pid));
    let first = h.state().after_flight.progress.latest.clone().unwrap();
    wait_until(&mut h, "the bar moving on", 10.0, |h| {
        h.state()
            .after_flight
            .progress
            .latest
            .as_ref()
            .is_some_and(|p| p.pos > first.pos)
    });
    assert!(h.state().after_flight.progress.fraction() > 1.0 / 8.0);
    assert!(has(&h, "aircap-gs fit: starting"), "the job's other output is shown");
    let args = std::fs::read_to_string(dir.path().join("args.txt")).unwrap();
    assert_eq!(
        args.trim(),
        format!(
            "fit --session {} --out {} --progress-lines",
            session.display(),
            session.join("fit").display()
        )
    );
    let script_pid: u32 = std::fs::read_to_string(dir.path().join("pid.txt"))
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    assert_eq!(script_pid, pid);

    h.get_by_label("Cancel").click();
    wait_until(&mut h, "cancelled", 5.0, |h| has(h, "fit job: cancelled"));
    assert!(h.state().after_flight.job_pid().is_none());
    assert!(!alive(pid), "the child process {pid} is gone after Cancel");
    // …with what it started (its process group).
    let grandchild: u32 = std::fs::read_to_string(dir.path().join("grandchild.txt"))
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    let t0 = Instant::now();
    while alive(grandchild) && t0.elapsed() < Duration::from_secs(3) {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(!alive(grandchild), "the job's own child {grandchild} is gone too");
}

#[test]
fn the_real_job_reports_its_stages_and_its_failure_on_an_unfittable_session() {
    // The session's images show no person: the real job runs index and the detector (ONNX
    // Runtime on every image), then fails with its typed error — which the tab shows.
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("recordings");
    recordings(&rec, false);
    let program = PathBuf::from(env!("CARGO_BIN_EXE_aircap-gs"));
    let mut h = gui(&rec, &program);
    h.get_by_label("Fit flight1").click();
    wait_until(&mut h, "the job's end", 120.0, |h| has(h, "fit job: failed"));
    let seen = h.state().after_flight.progress.stages_seen.clone();
    assert!(
        seen.starts_with(&["index".to_string(), "detect".to_string()]),
        "the real job's progress lines: {seen:?}, log {:?}",
        h.state().after_flight.progress.log
    );
    let log: Vec<String> = h.state().after_flight.progress.log.iter().cloned().collect();
    assert!(
        log.iter().any(|l| l.starts_with("aircap-gs fit:")),
        "the job's error is shown: {log:?}"
    );
    assert!(has(&h, "aircap-gs fit:"), "{log:?}");
}

#[test]
fn a_finished_fit_opens_its_run() {
    // A stand-in job that reports its stages, writes its run into `--out` (the offline job's
    // files, prepared through its writers) and exits 0: the tab lists and shows the new run.
    let dir = tempfile::tempdir().unwrap();
    let prepared = dir.path().join("prepared");
    std::fs::create_dir_all(&prepared).unwrap();
    write_run(&prepared);
    let rec = dir.path().join("recordings");
    let session = recordings(&rec, false);
    let program = dir.path().join("finishing-aircap-gs.sh");
    std::fs::write(
        &program,
        format!(
            "#!/bin/sh\n[ \"$1 $2 $4 $6\" = 'fit --session --out --progress-lines' ] || exit 3\n\
             for s in index detect smooth keypoints fit write overlays evaluate; do\n  \
             echo \"progress $s 1/1\" >&2\ndone\nmkdir -p \"$5\" && cp '{}'/* \"$5\"/\necho 'aircap-gs fit: done'\n",
            prepared.join("fit").display()
        ),
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&program, std::fs::Permissions::from_mode(0o755)).unwrap();
    let mut h = gui(&rec, &program);
    assert!(has(&h, "2 recordings, 0 fitted runs"));
    h.get_by_label("Fit flight1").click();
    wait_until(&mut h, "the job's end", 20.0, |h| has(h, "fit job: finished"));
    assert_eq!(
        h.state().after_flight.progress.stages_seen,
        [
            "index",
            "detect",
            "smooth",
            "keypoints",
            "fit",
            "write",
            "overlays",
            "evaluate"
        ]
    );
    assert!(has(&h, "2 recordings, 1 fitted run"), "the new run is listed");
    wait_until(&mut h, "the new run shown", 5.0, |h| {
        has(h, "frame 1 of 10 at 0.00 s: 2 cameras")
    });
    assert!(has(&h, &format!("Results: {}", session.join("fit").display())));
    assert!(has(&h, "MPJPE per frame"));
}
