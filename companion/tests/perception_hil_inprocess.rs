//! The perception loop on the simulator, in-process and lock-step: hil's World with 3 MAVs
//! flying 8 m out / 8 m up around the walking person, frames rendered at 320×240, and per MAV
//! detector → projection → CDT ([`PerceptionCore`], the same core the task runs), with each
//! MAV's published detections handed to its teammates after the detector's latency. Every
//! MAV's estimate must stay near the true pelvis position after convergence, with the sim
//! detector and with the real SSD (whose recall/precision against the rendered truth boxes is
//! asserted as well).

use std::collections::VecDeque;
use std::path::Path;

use aircap_body::BodyModel;
use aircap_companion::camera::CapturedFrame;
use aircap_companion::perception::runtime::{default_models_dir, ort_library_path, require_prepared};
use aircap_companion::perception::task::{DEFAULT_MODEL_DESCRIPTION, DetectorChoice, PerceptionConfig, PerceptionCore};
use aircap_companion::perception::{
    CropRect, DetectorConfig, OnnxDetector, PersonDetector, RoiPolicy, SimDetector, SimDetectorParams,
};
use aircap_hil::render::{Scene, render};
use aircap_hil::scenario::Scenario;
use aircap_hil::world::vehicle::autopilot::{Command, CommandResult, YawTarget};
use aircap_hil::world::vehicle::modes::CopterMode;
use aircap_hil::world::{SetpointPosition, SetpointRequest, VectorFrame, World};
use aircap_protocol::frames::{Quat, enu_from_frd_euler, enu_to_ned};
use aircap_protocol::{ImageEncoding, PersonDetections, PixelRect, TrackStatus, VehicleState};
use nalgebra::{Vector2, Vector3};

const TAKEOFF_AT_S: f64 = 4.0;
const END_S: f64 = 36.0;
/// Errors are scored from here (airborne at 8 m, track converged).
const SCORE_FROM_S: f64 = 16.0;
/// Each MAV's detector takes a frame this often (≈ the real detector's rate here).
const DETECT_PERIOD_S: f64 = 0.2;
const DETECT_LATENCY_S: f64 = 0.15;
const STATE_PERIOD_S: f64 = 1.0 / 30.0;

#[derive(Debug, Default)]
struct Report {
    /// Per MAV: RMS and worst 3D error of the published estimate vs. the true pelvis.
    rms_m: Vec<f64>,
    max_m: Vec<f64>,
    tracking_fraction: Vec<f64>,
    frames_with_person: u64,
    frames_found: u64,
    boxes: u64,
    boxes_matching: u64,
}

fn iou(a: &PixelRect, b: &PixelRect) -> f64 {
    let w = (a.x_max_px.min(b.x_max_px) - a.x_min_px.max(b.x_min_px)).max(0.0);
    let h = (a.y_max_px.min(b.y_max_px) - a.y_min_px.max(b.y_min_px)).max(0.0);
    let inter = w * h;
    let union = a.width_px() * a.height_px() + b.width_px() * b.height_px() - inter;
    if union > 0.0 { inter / union } else { 0.0 }
}

fn vehicle_state(world: &World, i: usize) -> VehicleState {
    let r = world.report(i);
    let e = r.estimate;
    let attitude = Quat::from_rot(&enu_from_frd_euler(e.roll_rad, e.pitch_rad, e.yaw_rad));
    let mut s =
        aircap_protocol::fixtures::vehicle_state(world.mav_id(i), world.now(), e.position_enu_m.into(), attitude);
    s.geodetic = world.geodetic_of(&e.position_enu_m);
    s.velocity_enu_mps = e.velocity_enu_mps.into();
    s.autopilot.armed = r.armed;
    s.battery.voltage_v = r.battery_voltage_v;
    s.battery.remaining_frac = Some(r.battery_remaining_frac);
    s.gps.satellites = 14;
    s
}

/// Holds each MAV at its starting bearing from the person, 8 m out and 8 m up, facing it
/// (fixed geometry relative to the person, as the formation planner will).
fn fly_formation(world: &mut World, bearings: &[Vector2<f64>]) {
    let p = Vector3::from(world.person_truth().root_position_enu_m);
    for (i, bearing) in bearings.iter().enumerate() {
        let me = world.report(i).estimate.position_enu_m;
        let b = bearing * 8.0;
        let goal = Vector3::new(p.x + b.x, p.y + b.y, p.z - 1.0 + 8.0);
        let to_person = p - goal;
        let req = SetpointRequest {
            position: Some(SetpointPosition::OffsetNed(enu_to_ned(&(goal - me)))),
            velocity_mps: None,
            accel_mps2: None,
            vector_frame: VectorFrame::Ned,
            yaw: YawTarget::Heading(to_person.x.atan2(to_person.y)),
        };
        let _ = world.setpoint(i, &req);
    }
}

struct Mav {
    core: PerceptionCore,
    /// ROI crops in a row without a detection (the worker's rule).
    roi_misses: u32,
    next_detect_s: f64,
    next_state_s: f64,
    err2_sum: f64,
    err_max: f64,
    scored: u64,
    tracking: u64,
}

fn run(mut detectors: Vec<Box<dyn PersonDetector>>) -> Report {
    let mut scenario = Scenario::default_scenario();
    scenario.camera.width_px = 320;
    scenario.camera.height_px = 240;
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut world = World::new(&scenario, BodyModel::embedded_default(), &workspace).expect("default scenario");
    let n = world.num_mavs();
    assert_eq!(n, 3);
    let cfg = PerceptionConfig {
        detector: DetectorChoice::Sim {
            seed: 0,
            noise: SimDetectorParams::default(),
        },
        ..PerceptionConfig::default()
    };
    let policy = RoiPolicy::default();
    let mut mavs: Vec<Mav> = (0..n)
        .map(|i| {
            let mut core = PerceptionCore::new(world.mav_id(i), world.camera_calibration(i), &cfg).expect("params");
            for j in (0..n).filter(|j| *j != i) {
                core.set_teammate_calibration(world.camera_calibration(j));
            }
            Mav {
                core,
                roi_misses: 0,
                next_detect_s: 0.0,
                next_state_s: 0.0,
                err2_sum: 0.0,
                err_max: 0.0,
                scored: 0,
                tracking: 0,
            }
        })
        .collect();
    // Detections in flight: (release time, producer index, message).
    let mut in_flight: VecDeque<(f64, usize, PersonDetections)> = VecDeque::new();
    let mut report = Report::default();
    let mut bearings = Vec::new();
    let mut took_off = false;
    while world.elapsed_s() < END_S {
        let now_s = world.elapsed_s();
        if !took_off && now_s >= TAKEOFF_AT_S {
            for i in 0..n {
                for c in [
                    Command::SetMode(CopterMode::Guided),
                    Command::Arm,
                    Command::Takeoff { altitude_m: 8.0 },
                ] {
                    assert_eq!(
                        world.command(i, c),
                        CommandResult::Accepted,
                        "mav {i}: {:?}",
                        world.drain_texts(i)
                    );
                }
            }
            let p0 = Vector3::from(world.person_truth().root_position_enu_m);
            bearings = (0..n)
                .map(|i| (world.report(i).estimate.position_enu_m - p0).xy().normalize())
                .collect();
            took_off = true;
        }
        if took_off && world.report(0).estimate.position_enu_m.z > 6.0 {
            fly_formation(&mut world, &bearings);
        }
        let events = world.step();
        let now_s = world.elapsed_s();
        let truth = Vector3::from(world.person_truth().root_position_enu_m);
        // Detector results whose latency has passed: own filter, then the teammates'.
        while in_flight.front().is_some_and(|(t, _, _)| *t <= now_s) {
            let Some((_, from, msg)) = in_flight.pop_front() else {
                break;
            };
            let (published, _) = mavs[from].core.on_own_detections(msg);
            for (j, m) in mavs.iter_mut().enumerate() {
                if j != from {
                    m.core.on_teammate_detections(&published, None);
                }
            }
        }
        // Own states at 30 Hz: estimate and ROI.
        for (i, m) in mavs.iter_mut().enumerate() {
            if now_s < m.next_state_s || !world.report(i).position_valid {
                continue;
            }
            m.next_state_s = now_s + STATE_PERIOD_S;
            let Some(out) = m.core.on_state(&vehicle_state(&world, i)) else {
                continue;
            };
            if now_s >= SCORE_FROM_S {
                m.scored += 1;
                if out.estimate.status == TrackStatus::Tracking {
                    m.tracking += 1;
                }
                let e = (Vector3::from(out.estimate.position_enu_m) - truth).norm();
                m.err2_sum += e * e;
                m.err_max = m.err_max.max(e);
            }
        }
        for c in events.captures {
            let i = c.mav_index;
            if !took_off || now_s < mavs[i].next_detect_s {
                continue;
            }
            mavs[i].next_detect_s = now_s + DETECT_PERIOD_S;
            let r = render(
                &Scene::new(world.terrain(), &c.posed_person()),
                world.intrinsics(),
                &c.camera_pose,
                2,
            );
            let frame = CapturedFrame {
                stamp: c.stamp,
                seq: c.seq,
                width_px: r.width_px,
                height_px: r.height_px,
                encoding: ImageEncoding::Rgb8,
                data: r.rgb,
                truth: Some(r.truth.clone()),
            };
            let Ok(job) = mavs[i].core.job_for(frame) else { continue };
            let crop = policy.crop(
                job.frame.width_px,
                job.frame.height_px,
                job.frame.stamp,
                job.roi.as_ref(),
                mavs[i].roi_misses,
            );
            let n_detectors = detectors.len();
            let detector = &mut detectors[i % n_detectors];
            let boxes = detector.detect(&job.frame, crop).expect("detector runs");
            let full = crop == CropRect::full(job.frame.width_px, job.frame.height_px);
            mavs[i].roi_misses = if boxes.is_empty() && !full {
                mavs[i].roi_misses + 1
            } else {
                0
            };
            if now_s >= SCORE_FROM_S {
                // Scored only where the person is reasonably large in the image.
                if let Some(tb) = r.truth.person_box.filter(|b| b.height_px() >= 16.0) {
                    report.frames_with_person += 1;
                    if boxes.iter().any(|b| iou(&b.rect, &tb) >= 0.3) {
                        report.frames_found += 1;
                    }
                }
                report.boxes += boxes.len() as u64;
                report.boxes_matching += boxes
                    .iter()
                    .filter(|b| r.truth.person_box.is_some_and(|tb| iou(&b.rect, &tb) >= 0.3))
                    .count() as u64;
            }
            let msg = PersonDetections {
                mav: world.mav_id(i),
                image_stamp: job.frame.stamp,
                image_seq: job.frame.seq,
                image_width_px: job.frame.width_px,
                image_height_px: job.frame.height_px,
                roi: crop.as_pixel_rect(),
                detections: boxes,
                camera_pose: job.camera_pose.to_wire(),
                detector: detector.name().to_string(),
            };
            in_flight.push_back((now_s + DETECT_LATENCY_S, i, msg));
        }
    }
    for m in &mavs {
        let k = m.scored.max(1) as f64;
        report.rms_m.push((m.err2_sum / k).sqrt());
        report.max_m.push(m.err_max);
        report.tracking_fraction.push(m.tracking as f64 / k);
    }
    report
}

fn assert_tracks(r: &Report, rms_bound_m: f64, max_bound_m: f64) {
    for (i, ((rms, max), tracking)) in r.rms_m.iter().zip(&r.max_m).zip(&r.tracking_fraction).enumerate() {
        assert!(
            *tracking > 0.9,
            "mav index {i}: tracking only {tracking:.2} of the time"
        );
        assert!(
            *rms < rms_bound_m,
            "mav index {i}: RMS error {rms:.2} m ≥ {rms_bound_m} m"
        );
        assert!(
            *max < max_bound_m,
            "mav index {i}: worst error {max:.2} m ≥ {max_bound_m} m"
        );
    }
}

#[test]
fn three_mavs_track_the_walking_person_with_the_sim_detector() {
    let detectors: Vec<Box<dyn PersonDetector>> = (0..3)
        .map(|i| Box::new(SimDetector::new(SimDetectorParams::default(), 11 + i)) as Box<dyn PersonDetector>)
        .collect();
    let r = run(detectors);
    eprintln!("sim detector: {r:?}");
    assert_tracks(&r, 1.0, 2.0);
}

#[test]
fn three_mavs_track_the_walking_person_with_the_real_detector() {
    let models = default_models_dir();
    let Some(model) = require_prepared(&models.join(DEFAULT_MODEL_DESCRIPTION)).unwrap() else {
        return;
    };
    let Some(lib) = require_prepared(&ort_library_path(&models)).unwrap() else {
        return;
    };
    let detector = OnnxDetector::load(&model, &lib, DetectorConfig::default()).expect("the SSD loads");
    let r = run(vec![Box::new(detector)]);
    let recall = r.frames_found as f64 / r.frames_with_person.max(1) as f64;
    let precision = r.boxes_matching as f64 / r.boxes.max(1) as f64;
    eprintln!("real detector: recall {recall:.3} precision {precision:.3} {r:?}");
    assert!(
        r.frames_with_person > 100,
        "too few scored frames: {}",
        r.frames_with_person
    );
    assert!(recall > 0.9, "recall {recall:.3}");
    assert!(precision > 0.9, "precision {precision:.3}");
    assert_tracks(&r, 1.0, 2.0);
}
