//! End-to-end latency, image capture → shared estimate: `run_perception` with the real SSD,
//! fed a hil-rendered 640×480 frame (person 8 m out, camera 8 m up) at 10 Hz and own states at
//! 30 Hz (wall-clock stamps); a second Zenoh session on loopback receives the estimates. For
//! each estimate carrying a new `last_update` (= the capture time of the last image used),
//! latency = receive time − capture time. `cargo bench -p aircap-companion --bench perception_e2e`
//! (release). Needs the prepared models.

use std::path::Path;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use aircap_body::BodyModel;
use aircap_companion::camera::CapturedFrame;
use aircap_companion::perception::runtime::{default_models_dir, ort_library_path, require_prepared};
use aircap_companion::perception::task::{
    DEFAULT_MODEL_DESCRIPTION, DetectorChoice, PerceptionConfig, PerceptionInputs, run_perception,
};
use aircap_hil::render::{Scene, render};
use aircap_hil::scenario::Scenario;
use aircap_hil::world::World;
use aircap_protocol::frames::{CameraMount, Quat, enu_from_frd_euler};
use aircap_protocol::keys::{FleetKeys, Topic};
use aircap_protocol::{CameraCalibration, ImageEncoding, MavId, PersonEstimate, Timestamp, VehicleState};
use aircap_transport::{TypedSubscriber, ZenohEndpoints, free_loopback_port, open_session};
use nalgebra::Vector3;

const RUN_S: f64 = 20.0;

fn wall() -> Timestamp {
    let ns = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0);
    Timestamp::from_nanos(ns)
}

fn state(t: Timestamp, p: [f64; 3], q: Quat) -> VehicleState {
    aircap_protocol::fixtures::vehicle_state(MavId(1), t, p, q)
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let models = default_models_dir();
    let model = match require_prepared(&models.join(DEFAULT_MODEL_DESCRIPTION)) {
        Ok(Some(p)) => p,
        Ok(None) => return,
        Err(e) => panic!("{e}"),
    };
    if let Err(e) = require_prepared(&ort_library_path(&models)) {
        panic!("{e}");
    }
    // One rendered frame of the default scenario's person, seen from 8 m south and 8 m up.
    let mut scenario = Scenario::default_scenario();
    scenario.camera.width_px = 640;
    scenario.camera.height_px = 480;
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let world = World::new(&scenario, BodyModel::embedded_default(), &workspace).expect("world");
    let person = Vector3::from(world.person_truth().root_position_enu_m);
    let mav_p = [person.x, person.y - 8.0, person.z + 8.0];
    let q = Quat::from_rot(&enu_from_frd_euler(0.0, 0.0, 0.0));
    let mount = CameraMount::pitched(45f64.to_radians(), 0.0, [0.15, 0.0, 0.08]);
    let pose = mount.camera_pose(&Vector3::from(mav_p), &q.to_rot().expect("unit quaternion"));
    let posed = world.person().posed(0.0, world.now().as_nanos());
    let img = render(&Scene::new(world.terrain(), &posed), world.intrinsics(), &pose, 2);
    let calibration = CameraCalibration {
        mav: MavId(1),
        camera: "bench".into(),
        intrinsics: *world.intrinsics(),
        mount,
    };

    let keys = FleetKeys::new("e2ebench").expect("fleet");
    let (pa, pb) = (free_loopback_port(), free_loopback_port());
    let sa = open_session(&ZenohEndpoints::loopback(pa, &[]))
        .await
        .expect("session a");
    let sb = open_session(&ZenohEndpoints::loopback(pb, &[pa]))
        .await
        .expect("session b");
    let mut estimates = TypedSubscriber::<PersonEstimate>::new(&sb, keys.mav(MavId(1), Topic::Estimate))
        .await
        .expect("subscriber");
    tokio::time::sleep(Duration::from_millis(500)).await;

    let (frame_tx, frame_rx) = tokio::sync::mpsc::channel(8);
    let (state_tx, state_rx) = tokio::sync::broadcast::channel(64);
    let config = PerceptionConfig {
        detector: DetectorChoice::Onnx { model, threads: 1 },
        ..PerceptionConfig::default()
    };
    let task = tokio::spawn(run_perception(PerceptionInputs {
        session: sa.clone(),
        keys,
        mav: MavId(1),
        calibration,
        config,
        frames: frame_rx,
        states: state_rx,
        record: None,
        detector_runs: Default::default(),
    }));
    let feeder = tokio::spawn(async move {
        let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / 30.0));
        let start = wall();
        let mut k = 0u64;
        while wall().seconds_since(start) < RUN_S {
            tick.tick().await;
            let now = wall();
            let _ = state_tx.send(state(now, mav_p, q));
            if k.is_multiple_of(3) {
                let f = CapturedFrame {
                    stamp: now,
                    seq: k,
                    width_px: img.width_px,
                    height_px: img.height_px,
                    encoding: ImageEncoding::Rgb8,
                    data: img.rgb.clone(),
                    truth: None,
                };
                let _ = frame_tx.try_send(f);
            }
            k += 1;
        }
    });
    let mut latencies_ms = Vec::new();
    let mut last_update = Timestamp::ZERO;
    let mut received = 0u64;
    let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(RUN_S + 1.0);
    while let Ok(Some(r)) = tokio::time::timeout_at(deadline, estimates.recv()).await {
        received += 1;
        if r.msg.last_update > last_update {
            last_update = r.msg.last_update;
            latencies_ms.push(wall().seconds_since(last_update) * 1e3);
        }
    }
    let _ = feeder.await;
    let _ = tokio::time::timeout(Duration::from_secs(5), task).await;
    latencies_ms.sort_by(f64::total_cmp);
    if latencies_ms.is_empty() {
        panic!("no estimate with a measurement arrived ({received} estimates)");
    }
    println!(
        "capture → shared estimate over Zenoh loopback (real SSD, 640×480, frames 10 Hz, states 30 Hz, {RUN_S} s): \
         {} updates, {received} estimates ({:.1} Hz); latency ms: min {:.1} median {:.1} p90 {:.1} p99 {:.1} max {:.1}",
        latencies_ms.len(),
        received as f64 / RUN_S,
        latencies_ms[0],
        percentile(&latencies_ms, 0.5),
        percentile(&latencies_ms, 0.9),
        percentile(&latencies_ms, 0.99),
        latencies_ms[latencies_ms.len() - 1],
    );
}
