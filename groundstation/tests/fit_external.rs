//! The external input format (issue 12): OpenCV calibration + OpenPose-style keypoint files.
//! Write synthetic observations, read them back, fit both: identical; run the CLI on them.

use aircap_body::BodyModel;
use aircap_body::keypoints::KeypointLayout;
use aircap_groundstation::external_files::{read_calibration, read_keypoints_dir, write_inputs};
use aircap_groundstation::fit::external::{
    CameraSetup, ExternalError, FitReport, FrameParameters, parse_calibration, parse_openpose,
};
use aircap_groundstation::fit::prior::GaussianPosePrior;
use aircap_groundstation::fit::synthetic::{SyntheticConfig, generate};
use aircap_groundstation::fit::{FitConfig, FrameFitter, FrameObservation, Solver};
use aircap_protocol::Timestamp;

/// Synthetic frames as an external user has them: one static calibration per camera, frames at
/// `k / fps`, every detection on its camera's static pose.
fn static_rig_frames(fps: f64) -> (Vec<CameraSetup>, Vec<FrameObservation>) {
    let m = BodyModel::embedded_default();
    let seq = generate(
        &m,
        &SyntheticConfig {
            num_frames: 4,
            seed: 3,
            detectors: vec![KeypointLayout::MediaPipe33, KeypointLayout::Body25],
            view_drop_probability: 0.1,
            ..Default::default()
        },
    );
    let cameras: Vec<CameraSetup> = seq.frames[0]
        .views
        .iter()
        .map(|v| CameraSetup {
            name: format!("cam{}", v.camera),
            intrinsics: v.intrinsics,
            pose: v.logged_pose,
            accuracy: v.accuracy,
        })
        .collect();
    let frames = seq
        .frames
        .iter()
        .enumerate()
        .map(|(k, f)| {
            let t = Timestamp::from_secs_f64(k as f64 / fps);
            FrameObservation {
                timestamp: t,
                views: f
                    .views
                    .iter()
                    .filter(|v| !v.detections.is_empty())
                    .map(|v| {
                        let mut v = v.clone();
                        v.timestamp = t;
                        v.logged_pose = cameras[v.camera].pose;
                        v
                    })
                    .collect(),
            }
        })
        .collect();
    (cameras, frames)
}

#[test]
fn write_read_fit_round_trip_and_cli() {
    let fps = 30.0;
    let (cameras, frames) = static_rig_frames(fps);
    let dir = tempfile::tempdir().expect("tempdir");
    let calib = dir.path().join("calibration.json");
    let kp = dir.path().join("keypoints");
    write_inputs(&calib, &kp, &cameras, &frames).expect("write");
    let cams_back = read_calibration(&calib).expect("read calibration");
    assert_eq!(cams_back.len(), cameras.len());
    for (a, b) in cams_back.iter().zip(&cameras) {
        assert_eq!(a.intrinsics, b.intrinsics);
        assert!((a.pose.position_enu_m - b.pose.position_enu_m).norm() < 1e-9);
        assert!(a.pose.enu_from_optical.angle_to(&b.pose.enu_from_optical) < 1e-9);
    }
    let back = read_keypoints_dir(&kp, &cams_back, fps).expect("read keypoints");
    assert_eq!(back.len(), frames.len());
    for (a, b) in back.iter().zip(&frames) {
        assert_eq!(a.timestamp, b.timestamp);
        assert_eq!(a.views.len(), b.views.len());
        for (va, vb) in a.views.iter().zip(&b.views) {
            assert_eq!(va.camera, vb.camera);
            // The reader orders a view's detectors by layout id.
            let mut want = vb.detections.clone();
            want.sort_by_key(|d| d.layout.id());
            assert_eq!(va.detections, want, "pixels and confidences survive JSON exactly");
        }
    }
    // Serde on the observation types: a frame survives JSON unchanged.
    let json = serde_json::to_string(&frames[0]).expect("serialise");
    let again: FrameObservation = serde_json::from_str(&json).expect("deserialise");
    assert_eq!(again, frames[0]);

    let m = BodyModel::embedded_default();
    let cache = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/cache");
    let (prior, _) = GaussianPosePrior::default_for_model(&m, &cache);
    let fitter = FrameFitter::new(
        &m,
        &prior,
        FitConfig::default(),
        cameras.len(),
        Solver::LevenbergMarquardt,
    );
    let fa = fitter.fit_sequence(&frames);
    let fb = fitter.fit_sequence(&back);
    for (a, b) in fa.iter().zip(&fb) {
        let d = (a.state.pose.root_translation_m - b.state.pose.root_translation_m).norm();
        assert!(d < 1e-6, "root differs by {d} m after the round trip");
        assert!(a.cost.is_finite());
    }

    let out = dir.path().join("out");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_aircap-fit-keypoints"))
        .arg("--calibration")
        .arg(&calib)
        .arg("--keypoints")
        .arg(&kp)
        .arg("--out")
        .arg(&out)
        .arg("--models-cache")
        .arg(&cache)
        .output()
        .expect("run the CLI");
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    let params: Vec<FrameParameters> =
        serde_json::from_str(&std::fs::read_to_string(out.join("parameters.json")).expect("parameters")).expect("json");
    assert_eq!(params.len(), frames.len());
    let report: FitReport =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("report")).expect("json");
    assert_eq!(report.frames, frames.len());
    assert!(report.median_reprojection_px.is_some_and(|px| px < 15.0), "{report:?}");
    let refined = read_calibration(&out.join("refined_calibration.json")).expect("refined calibration reads back");
    assert_eq!(refined.len(), cameras.len());
    assert!(out.join("joints.json").is_file());
}

#[test]
fn bad_inputs_give_typed_errors() {
    let bad_r = r#"{"cameras":[{"name":"a","width":640,"height":480,"K":[[500,0,320],[0,500,240],[0,0,1]],
        "dist":[0,0,0,0,0],"R":[[2,0,0],[0,1,0],[0,0,1]],"t":[0,0,0]}]}"#;
    assert!(matches!(
        parse_calibration(bad_r, "x"),
        Err(ExternalError::BadCalibration { .. })
    ));
    assert!(matches!(parse_calibration("{", "x"), Err(ExternalError::Json { .. })));
    let short = r#"{"people":[{"pose_keypoints_2d":[1,2,0.9]}]}"#;
    assert!(matches!(
        parse_openpose(short, KeypointLayout::Coco17, "f"),
        Err(ExternalError::KeypointCount { .. })
    ));
    assert_eq!(
        parse_openpose(r#"{"people":[]}"#, KeypointLayout::Coco17, "f").ok(),
        Some(None)
    );
}
