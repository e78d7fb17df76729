//! The perception task (`run_perception`) as the daemon runs it, over real Zenoh on loopback
//! (scouting off): synthetic frames with truth boxes of a standing person and own states at
//! 30 Hz go in; on a second session we must see MAV 1's detections and a tracking estimate
//! near the person, no vehicle state (the daemon publishes that), and the record sink must
//! get detections, estimates and ROIs. Closing the inputs ends the task with `Ok`.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use aircap_companion::camera::CapturedFrame;
use aircap_companion::perception::SimDetectorParams;
use aircap_companion::perception::task::{
    DetectorChoice, PerceptionConfig, PerceptionInputs, RecordItem, run_perception,
};
use aircap_companion::recording::topics;
use aircap_protocol::camera::Intrinsics;
use aircap_protocol::frames::{CameraMount, Quat, enu_from_frd_euler};
use aircap_protocol::keys::{FleetKeys, Topic};
use aircap_protocol::{
    CameraCalibration, FrameTruth, ImageEncoding, MavId, PersonDetections, PersonEstimate, PixelRect, Timestamp,
    TrackStatus, VehicleState,
};
use aircap_transport::{TypedSubscriber, ZenohEndpoints, free_loopback_port, open_session};
use nalgebra::Vector3;

const W: u32 = 320;
const H: u32 = 240;

fn calibration() -> CameraCalibration {
    CameraCalibration {
        mav: MavId(1),
        camera: "cam0".into(),
        intrinsics: Intrinsics::from_hfov(W, H, 70f64.to_radians()),
        mount: CameraMount::pitched(45f64.to_radians(), 0.0, [0.15, 0.0, 0.08]),
    }
}

/// MAV 1 hovers 8 m south of the person, 8 m up, facing north.
const MAV_ENU_M: [f64; 3] = [0.0, -8.0, 8.0];

fn attitude() -> Quat {
    Quat::from_rot(&enu_from_frd_euler(0.0, 0.0, 0.0))
}

fn state(t: Timestamp) -> VehicleState {
    aircap_protocol::fixtures::vehicle_state(MavId(1), t, MAV_ENU_M, attitude())
}

/// The true box of a 1.7 m tall, 0.5 m wide, 0.3 m deep block person standing at the origin,
/// facing the camera (8 m south, 8 m up): the box spans its far top and near bottom edges.
fn truth_box() -> PixelRect {
    let c = calibration();
    let pose = c
        .mount
        .camera_pose(&Vector3::from(MAV_ENU_M), &attitude().to_rot().unwrap());
    let mut r = PixelRect {
        x_min_px: f64::INFINITY,
        y_min_px: f64::INFINITY,
        x_max_px: f64::NEG_INFINITY,
        y_max_px: f64::NEG_INFINITY,
    };
    for dz in [0.0, 1.7] {
        for (dx, dy) in [(-0.25, -0.15), (0.25, -0.15), (-0.25, 0.15), (0.25, 0.15)] {
            let px = c.intrinsics.project_world(&pose, &Vector3::new(dx, dy, dz)).unwrap();
            r.x_min_px = r.x_min_px.min(px.x);
            r.y_min_px = r.y_min_px.min(px.y);
            r.x_max_px = r.x_max_px.max(px.x);
            r.y_max_px = r.y_max_px.max(px.y);
        }
    }
    r
}

fn frame(t: Timestamp, seq: u64, person_box: PixelRect) -> CapturedFrame {
    CapturedFrame {
        stamp: t,
        seq,
        width_px: W,
        height_px: H,
        encoding: ImageEncoding::Rgb8,
        data: vec![90; (W * H * 3) as usize],
        truth: Some(FrameTruth {
            person_box: Some(person_box),
            joints_px: vec![],
            camera_pose: calibration()
                .mount
                .camera_pose(&Vector3::from(MAV_ENU_M), &attitude().to_rot().unwrap())
                .to_wire(),
        }),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_task_publishes_detections_and_a_tracking_estimate_and_records_them() {
    let keys = FleetKeys::new("perceptiontask").unwrap();
    let (pa, pb) = (free_loopback_port(), free_loopback_port());
    let sa = open_session(&ZenohEndpoints::loopback(pa, &[]))
        .await
        .expect("session a");
    let sb = open_session(&ZenohEndpoints::loopback(pb, &[pa]))
        .await
        .expect("session b");
    let mut estimates = TypedSubscriber::<PersonEstimate>::new(&sb, keys.mav(MavId(1), Topic::Estimate))
        .await
        .unwrap();
    let mut detections = TypedSubscriber::<PersonDetections>::new(&sb, keys.mav(MavId(1), Topic::Detections))
        .await
        .unwrap();
    let states_seen = TypedSubscriber::<VehicleState>::new(&sb, keys.mav(MavId(1), Topic::State))
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(500)).await; // let the sessions connect

    let recorded: Arc<Mutex<Vec<RecordItem>>> = Arc::default();
    let sink = recorded.clone();
    let (frame_tx, frame_rx) = tokio::sync::mpsc::channel(8);
    let (state_tx, state_rx) = tokio::sync::broadcast::channel(64);
    let config = PerceptionConfig {
        detector: DetectorChoice::Sim {
            seed: 3,
            noise: SimDetectorParams {
                latency_mean_s: 0.0,
                latency_sigma_s: 0.0,
                false_positive_rate: 0.0,
                ..SimDetectorParams::default()
            },
        },
        ..PerceptionConfig::default()
    };
    let detector_runs = Arc::new(AtomicU64::new(0));
    let task = tokio::spawn(run_perception(PerceptionInputs {
        session: sa.clone(),
        keys: keys.clone(),
        mav: MavId(1),
        calibration: calibration(),
        config,
        frames: frame_rx,
        states: state_rx,
        record: Some(Box::new(move |item| sink.lock().unwrap().push(item))),
        detector_runs: detector_runs.clone(),
    }));
    tokio::time::sleep(Duration::from_millis(300)).await; // TeamLink declares its keys

    let t0 = Timestamp::from_secs_f64(1_765_000_000.0);
    let person_box = truth_box();
    for k in 0..240u64 {
        let t = t0.plus_secs(k as f64 / 30.0);
        state_tx.send(state(t)).expect("the task listens");
        if k % 6 == 3 {
            frame_tx
                .send(frame(t, k, person_box))
                .await
                .expect("the task takes frames");
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }

    let guard = Duration::from_secs(10);
    let d = tokio::time::timeout(guard, detections.recv())
        .await
        .expect("detections arrive")
        .unwrap();
    assert_eq!(d.msg.mav, MavId(1));
    assert_eq!((d.msg.image_width_px, d.msg.image_height_px), (W, H));
    // The latest estimate: tracking, near the person's centre (0, 0, 0.85).
    let mut last = None;
    while let Some(e) = estimates.try_recv() {
        last = Some(e.msg);
    }
    let e = last.expect("estimates were published");
    assert_eq!(e.producer, MavId(1));
    assert_eq!(e.status, TrackStatus::Tracking, "{e:?}");
    let err = (Vector3::from(e.position_enu_m) - Vector3::new(0.0, 0.0, 0.85)).norm();
    assert!(err < 0.7, "estimate {:?} is {err:.2} m off", e.position_enu_m);
    assert_eq!(
        states_seen.received(),
        0,
        "perception must not publish the vehicle state"
    );

    drop(frame_tx);
    drop(state_tx);
    let result = tokio::time::timeout(guard, task)
        .await
        .expect("the task ends")
        .expect("no panic");
    assert!(result.is_ok(), "{result:?}");
    // The daemon's detector-rate health counts every finished detector run.
    assert!(detector_runs.load(Ordering::Relaxed) >= 1, "no detector run counted");
    let rec = recorded.lock().unwrap();
    for topic in [topics::DETECTIONS, topics::ESTIMATE, topics::ROI] {
        assert!(rec.iter().any(|r| r.topic == topic), "nothing recorded on {topic}");
    }
}
