//! The external input format (issue 12): OpenCV calibration + OpenPose-style keypoint files.
//! Write synthetic observations, read them back, fit both: identical; run the CLI on them and
//! read its `motion.bvh` back with a reader written here (hierarchy, channels, forward
//! kinematics) against its `joints.json`.

use aircap_body::BodyModel;
use aircap_body::keypoints::KeypointLayout;
use aircap_groundstation::external_files::{read_calibration, read_keypoints_dir, write_inputs};
use aircap_groundstation::fit::external::{
    CameraSetup, ExternalError, FitReport, FrameJoints, FrameParameters, parse_calibration, parse_openpose,
};
use aircap_groundstation::fit::prior::GaussianPosePrior;
use aircap_groundstation::fit::synthetic::{SyntheticConfig, generate};
use aircap_groundstation::fit::{FitConfig, FrameFitter, FrameObservation, Solver};
use aircap_protocol::Timestamp;
use nalgebra::{Rotation3, Vector3};

/// One BVH joint as read: name, parent, offset, channel names.
struct BvhJoint {
    name: String,
    parent: Option<usize>,
    offset: Vector3<f64>,
    channels: Vec<String>,
}

/// A minimal BVH reader (HIERARCHY with ROOT/JOINT/End Site, MOTION), independent of the
/// writer: joints in file order, frame time, one row of channel values per frame.
fn parse_bvh(text: &str) -> (Vec<BvhJoint>, f64, Vec<Vec<f64>>) {
    let mut joints: Vec<BvhJoint> = Vec::new();
    let mut stack: Vec<Option<usize>> = Vec::new(); // open blocks: Some(joint) or None (End Site)
    let mut lines = text.lines();
    assert_eq!(lines.next().map(str::trim), Some("HIERARCHY"));
    let mut pending_end = false;
    for line in lines.by_ref() {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.first().copied() {
            Some("ROOT") | Some("JOINT") => {
                let parent = stack.iter().rev().flatten().next().copied();
                assert!(w.len() == 2, "joint line: {line}");
                joints.push(BvhJoint {
                    name: w[1].to_string(),
                    parent,
                    offset: Vector3::zeros(),
                    channels: Vec::new(),
                });
            }
            Some("End") => pending_end = true,
            Some("{") => {
                stack.push(if pending_end { None } else { Some(joints.len() - 1) });
                pending_end = false;
            }
            Some("}") => {
                stack.pop().expect("balanced braces");
            }
            Some("OFFSET") => {
                let v: Vec<f64> = w[1..].iter().map(|x| x.parse().expect("offset number")).collect();
                assert_eq!(v.len(), 3, "{line}");
                if let Some(Some(j)) = stack.last() {
                    joints[*j].offset = Vector3::new(v[0], v[1], v[2]);
                }
            }
            Some("CHANNELS") => {
                let n: usize = w[1].parse().expect("channel count");
                assert_eq!(w.len(), n + 2, "{line}");
                let j = stack.last().copied().flatten().expect("channels inside a joint");
                joints[j].channels = w[2..].iter().map(|c| c.to_string()).collect();
            }
            Some("MOTION") => break,
            _ => panic!("unexpected BVH line: {line}"),
        }
    }
    assert!(stack.is_empty(), "unclosed blocks");
    let frames: usize = lines
        .next()
        .and_then(|l| l.strip_prefix("Frames:"))
        .expect("Frames:")
        .trim()
        .parse()
        .unwrap();
    let frame_time: f64 = lines
        .next()
        .and_then(|l| l.strip_prefix("Frame Time:"))
        .expect("Frame Time:")
        .trim()
        .parse()
        .unwrap();
    let rows: Vec<Vec<f64>> = lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            l.split_whitespace()
                .map(|x| x.parse().expect("motion number"))
                .collect()
        })
        .collect();
    assert_eq!(rows.len(), frames, "the Frames: count matches the motion rows");
    (joints, frame_time, rows)
}

/// Forward kinematics of one BVH frame: each joint's position (the file's frame).
fn bvh_positions(joints: &[BvhJoint], row: &[f64]) -> Vec<Vector3<f64>> {
    let mut k = 0;
    let mut glob: Vec<(Rotation3<f64>, Vector3<f64>)> = Vec::new();
    for j in joints {
        let mut r = Rotation3::identity();
        let mut pos = Vector3::zeros();
        for c in &j.channels {
            let v = row[k];
            k += 1;
            match c.as_str() {
                "Xposition" => pos.x = v,
                "Yposition" => pos.y = v,
                "Zposition" => pos.z = v,
                "Xrotation" => r *= Rotation3::from_axis_angle(&Vector3::x_axis(), v.to_radians()),
                "Yrotation" => r *= Rotation3::from_axis_angle(&Vector3::y_axis(), v.to_radians()),
                "Zrotation" => r *= Rotation3::from_axis_angle(&Vector3::z_axis(), v.to_radians()),
                other => panic!("unknown channel {other}"),
            }
        }
        glob.push(match j.parent {
            None => (r, pos + j.offset),
            Some(p) => (glob[p].0 * r, glob[p].1 + glob[p].0 * j.offset),
        });
    }
    assert_eq!(k, row.len(), "every channel value used");
    glob.into_iter().map(|(_, p)| p).collect()
}

/// Synthetic frames as an external user has them: one static calibration per camera, frames at
/// `k / fps`, every detection on its camera's static pose.
fn static_rig_frames(fps: f64) -> (Vec<CameraSetup>, Vec<FrameObservation>) {
    let m = BodyModel::embedded_default();
    let seq = generate(
        &m,
        &SyntheticConfig {
            // 5 frames at 30 fps: 4/30 s spans 3.9999999999999996 frame times in f64, which
            // once dropped the BVH's last frame.
            num_frames: 5,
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
    let bad_fps = std::process::Command::new(env!("CARGO_BIN_EXE_aircap-fit-keypoints"))
        .args(["--bvh-fps", "0", "--calibration"])
        .arg(&calib)
        .arg("--keypoints")
        .arg(&kp)
        .arg("--out")
        .arg(dir.path().join("bad"))
        .output()
        .expect("run the CLI");
    assert!(!bad_fps.status.success(), "--bvh-fps 0 must be refused");
    assert!(
        String::from_utf8_lossy(&bad_fps.stderr).contains("--bvh-fps"),
        "the error names the option: {}",
        String::from_utf8_lossy(&bad_fps.stderr)
    );
    let params: Vec<FrameParameters> =
        serde_json::from_str(&std::fs::read_to_string(out.join("parameters.json")).expect("parameters")).expect("json");
    assert_eq!(params.len(), frames.len());
    let report: FitReport =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("report")).expect("json");
    assert_eq!(report.frames, frames.len());
    assert!(report.median_reprojection_px.is_some_and(|px| px < 15.0), "{report:?}");
    let refined = read_calibration(&out.join("refined_calibration.json")).expect("refined calibration reads back");
    assert_eq!(refined.len(), cameras.len());
    // motion.bvh: the model's joints, one row per fitted frame (all fitted here, at 1/fps), every
    // value finite; its forward kinematics = the body model's joints of parameters.json's poses
    // with the last frame's shape (the BVH has one skeleton), to the file's 6-decimal rounding,
    // and within the per-frame shape differences of joints.json.
    let joints: Vec<FrameJoints> =
        serde_json::from_str(&std::fs::read_to_string(out.join("joints.json")).expect("joints")).expect("json");
    let (bvh, frame_time, rows) = parse_bvh(&std::fs::read_to_string(out.join("motion.bvh")).expect("motion.bvh"));
    let names: Vec<&str> = bvh.iter().map(|j| j.name.as_str()).collect();
    let model_names: Vec<String> = m
        .joint_names()
        .iter()
        .map(|n| n.replace(char::is_whitespace, "_"))
        .collect();
    assert_eq!(names.len(), m.num_joints());
    for n in &model_names {
        assert!(names.contains(&n.as_str()), "joint {n} missing from the BVH: {names:?}");
    }
    assert!((frame_time - 1.0 / fps).abs() < 1e-6, "frame time {frame_time}");
    assert!(params.iter().all(|p| p.cost.is_some()), "every synthetic frame fits");
    assert_eq!(rows.len(), frames.len(), "one BVH frame per fitted frame");
    assert_eq!(report.bvh_frames, rows.len());
    assert_eq!(report.bvh_start_s, Some(0.0));
    assert!(rows.iter().flatten().all(|v| v.is_finite()), "finite BVH values");
    let enu_from_body = aircap_body::frames::enu_from_body_model();
    let bvh_shape = aircap_body::Shape(params.last().unwrap().shape.clone());
    let (mut worst, mut worst_json) = (0.0_f64, 0.0_f64);
    for ((row, fj), p) in rows.iter().zip(&joints).zip(&params) {
        let pos = bvh_positions(&bvh, row);
        let pose = aircap_body::BodyPose {
            root_translation_m: Vector3::from(p.root_translation_m),
            joint_axis_angle: p.joint_axis_angle_rad.iter().map(|w| Vector3::from(*w)).collect(),
        };
        let want = m.joints(&pose, &bvh_shape);
        for (j, name) in model_names.iter().enumerate() {
            let b = names.iter().position(|n| n == name).unwrap();
            worst = worst.max((pos[b] - want[j]).abs().max());
            worst_json = worst_json.max((enu_from_body * pos[b] - Vector3::from(fj.joints_world_m[j])).norm());
        }
    }
    eprintln!(
        "BVH: {} frames × {} joints, worst joint vs the model {worst:.1e} m, vs joints.json {worst_json:.3} m",
        rows.len(),
        bvh.len()
    );
    assert!(worst < 1e-4, "BVH forward kinematics off the body model by {worst} m");
    // Per-frame mode fits β per frame (2.7 cm joint differences seen): the last frame matches.
    assert!(
        worst_json < 0.05,
        "BVH joints off joints.json by {worst_json} m (more than shape differences)"
    );
    let last = bvh_positions(&bvh, rows.last().unwrap());
    let fj = joints.last().unwrap();
    for (j, name) in model_names.iter().enumerate() {
        let b = names.iter().position(|n| n == name).unwrap();
        let d = (enu_from_body * last[b] - Vector3::from(fj.joints_world_m[j])).norm();
        assert!(d < 1e-4, "last BVH frame off joints.json at {name} by {d} m");
    }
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
