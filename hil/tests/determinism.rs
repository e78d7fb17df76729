//! Same scenario and seed → byte-identical sensor streams; another seed → different streams.
//! Runs the lock-step world in-process with a scripted flight (arm, take off, fly, land) and a
//! GPS glitch, hashing every GPS fix, autopilot report, camera capture (true pose + person
//! joints), status text, and the rendered pixels of some frames.

use std::path::Path;

use aircap_body::BodyModel;
use aircap_hil::render::{Scene, render};
use aircap_hil::scenario::{FaultConfig, FaultKind, Scenario};
use aircap_hil::world::digest::SensorDigest;
use aircap_hil::world::vehicle::autopilot::{Command, YawTarget};
use aircap_hil::world::vehicle::modes::CopterMode;
use aircap_hil::world::{SetpointPosition, SetpointRequest, VectorFrame, World};
use nalgebra::Vector3;

fn run(seed: u64) -> (String, u64) {
    let mut s = Scenario::default_scenario();
    s.seed = seed;
    s.camera.width_px = 160;
    s.camera.height_px = 120;
    s.faults.push(FaultConfig {
        kind: FaultKind::GpsGlitch,
        mav: Some(2),
        start_s: 12.0,
        duration_s: 3.0,
        vector: [2.0, 0.0, 0.0],
        probability: 0.0,
    });
    let mut w = World::new(&s, BodyModel::embedded_default(), Path::new("/nonexistent")).unwrap();
    let mut d = SensorDigest::default();
    let mut rendered = 0;
    for step in 0..(30.0 / w.step_s()) as usize {
        let t = w.elapsed_s();
        if step == (4.0 / w.step_s()) as usize {
            for i in 0..w.num_mavs() {
                w.command(i, Command::SetMode(CopterMode::Guided));
                w.command(i, Command::Arm);
                w.command(i, Command::Takeoff { altitude_m: 8.0 });
            }
        }
        if step == (14.0 / w.step_s()) as usize {
            for i in 0..w.num_mavs() {
                let req = SetpointRequest {
                    position: Some(SetpointPosition::OffsetNed(Vector3::new(3.0, -2.0, 0.0))),
                    velocity_mps: None,
                    accel_mps2: None,
                    vector_frame: VectorFrame::Ned,
                    yaw: YawTarget::Heading(1.0),
                };
                w.setpoint(i, &req).unwrap();
            }
        }
        if step == (24.0 / w.step_s()) as usize {
            w.command(0, Command::Land);
        }
        let ev = w.step();
        d.events(&ev);
        if step % 4 == 0 {
            for i in 0..w.num_mavs() {
                d.report(&w.report(i));
            }
        }
        // Render a few frames: the pixels are a sensor stream too.
        if t > 20.0 && rendered < 6 {
            for c in &ev.captures {
                let r = render(
                    &Scene::new(w.terrain(), &c.posed_person()),
                    w.intrinsics(),
                    &c.camera_pose,
                    1,
                );
                d.bytes(&r.rgb);
                rendered += 1;
            }
        }
    }
    assert!(rendered >= 6);
    (d.hex(), d.items)
}

#[test]
fn same_seed_same_streams_other_seed_different() {
    let (a, n) = run(7);
    let (b, m) = run(7);
    assert_eq!(n, m);
    assert!(n > 10_000, "the digest covers many items ({n})");
    assert_eq!(a, b, "two runs with seed 7 must give identical sensor streams");
    let (c, _) = run(8);
    assert_ne!(a, c, "seed 8 must differ from seed 7");
}
