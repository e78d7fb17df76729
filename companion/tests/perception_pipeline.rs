//! The perception loop without the network: a person walking among 3 hovering MAVs, the true
//! boxes projected through each camera, the sim detector (noise, misses, false positives),
//! box → 3D projection, the CDT filter with teammates' measurements arriving 0.2 s late, and
//! the ROI fed back from the track. Also the detector worker's drop-stale queue.

use std::time::Duration;

use aircap_companion::cdt::{CdtFilter, CdtParams, Observer, PersonMeasurement};
use aircap_companion::perception::projection::{PersonModel, PoseUncertainty, box_to_point, point_to_roi};
use aircap_companion::perception::{
    CropRect, DetectionJob, DetectorWorker, RoiFeedback, RoiPolicy, SimDetector, SimDetectorParams,
};
use aircap_protocol::camera::Intrinsics;
use aircap_protocol::frames::{CameraMount, CameraPose, enu_from_frd_euler, heading_ned_rad};
use aircap_protocol::{CameraFrame, FrameTruth, ImageEncoding, MavId, PixelRect, Timestamp, TrackStatus};
use nalgebra::Vector3;

const T0_S: f64 = 1_765_000_000.0;

fn t(s: f64) -> Timestamp {
    Timestamp::from_secs_f64(T0_S + s)
}

fn feet_at(s: f64) -> Vector3<f64> {
    Vector3::new(3.0 * (0.2 * s).sin(), 1.2 * s.min(10.0) - 6.0, 0.0)
}

/// MAV i hovers at a fixed point 8 m out and 8 m up around the area, facing its centre.
fn camera(i: usize) -> CameraPose {
    let a = i as f64 * 2.0 * std::f64::consts::PI / 3.0;
    let p = Vector3::new(8.0 * a.cos(), 8.0 * a.sin(), 8.0);
    let yaw = heading_ned_rad(&-p);
    CameraMount::pitched(40f64.to_radians(), 0.0, [0.1, 0.0, 0.05]).camera_pose(&p, &enu_from_frd_euler(0.0, 0.0, yaw))
}

fn true_box(k: &Intrinsics, pose: &CameraPose, feet: &Vector3<f64>) -> Option<PixelRect> {
    let mut r = PixelRect {
        x_min_px: f64::INFINITY,
        y_min_px: f64::INFINITY,
        x_max_px: f64::NEG_INFINITY,
        y_max_px: f64::NEG_INFINITY,
    };
    // A 1.75 m tall, 0.5 m wide box-shaped person.
    for dz in [0.0, 1.75] {
        for (dx, dy) in [(-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25)] {
            let px = k.project_world(pose, &(feet + Vector3::new(dx, dy, dz)))?;
            r.x_min_px = r.x_min_px.min(px.x);
            r.y_min_px = r.y_min_px.min(px.y);
            r.x_max_px = r.x_max_px.max(px.x);
            r.y_max_px = r.y_max_px.max(px.y);
        }
    }
    Some(r)
}

/// Runs 30 s; per MAV the RMS and worst error after 8 s.
fn run_scenario(params: CdtParams) -> Vec<(f64, f64)> {
    let k = Intrinsics::from_hfov(1280, 720, 80f64.to_radians());
    let person = PersonModel::default();
    let uncertainty = PoseUncertainty::typical();
    let policy = RoiPolicy::default();
    let mut detectors: Vec<SimDetector> = (0..3)
        .map(|i| SimDetector::new(SimDetectorParams::default(), 10 + i))
        .collect();
    let mut filters: Vec<CdtFilter> = (0..3)
        .map(|i| CdtFilter::new(MavId(i), params.clone()).unwrap())
        .collect();
    let mut feedback: Vec<Option<RoiFeedback>> = vec![None; 3];
    // Teammates' measurements in flight: (deliver at, to, measurement).
    let mut in_flight: Vec<(f64, usize, PersonMeasurement)> = Vec::new();
    let mut worst = [0.0f64; 3];
    let mut sum2 = [0.0f64; 3];
    let mut n2 = 0usize;
    let mut cropped = 0;
    for step in 0..(30 * 30) {
        let now = step as f64 / 30.0;
        // Each camera's detector runs at ~5 Hz, staggered.
        for i in 0..3 {
            if step % 6 != i * 2 {
                continue;
            }
            let pose = camera(i);
            let truth = true_box(&k, &pose, &feet_at(now));
            let crop = policy.crop(k.width_px, k.height_px, t(now), feedback[i].as_ref(), 0);
            if crop != CropRect::full(k.width_px, k.height_px) {
                cropped += 1;
            }
            let boxes = detectors[i].detect_truth(truth.as_ref(), crop);
            let candidates: Vec<PersonMeasurement> = boxes
                .iter()
                .filter_map(|b| box_to_point(&k, &pose, &uncertainty, &person, b).ok())
                .map(|p| PersonMeasurement {
                    stamp: t(now),
                    position_enu_m: p.centre_enu_m,
                    cov_m2: p.cov_m2,
                })
                .collect();
            if candidates.is_empty() {
                continue;
            }
            filters[i].add_candidates(Observer::Own, candidates.clone());
            for j in (0..3).filter(|&j| j != i) {
                for c in &candidates {
                    in_flight.push((now + 0.2, j, *c));
                }
            }
        }
        in_flight.retain(|(at, to, m)| {
            if *at <= now {
                filters[*to].add_teammate(*m);
                false
            } else {
                true
            }
        });
        for i in 0..3 {
            filters[i].predict_to(t(now));
            let e = filters[i].estimate();
            if now > 8.0 {
                assert_eq!(e.status, TrackStatus::Tracking, "mav{i} at {now:.2}");
                let truth_centre = feet_at(now) + Vector3::new(0.0, 0.0, 0.875);
                let err = (Vector3::from(e.position_enu_m) - truth_centre).norm();
                worst[i] = worst[i].max(err);
                sum2[i] += err * err;
                if i == 0 {
                    n2 += 1;
                }
            }
            if let Some(s) = filters[i].state() {
                let cov = s.p.fixed_view::<3, 3>(0, 0).into_owned();
                feedback[i] = point_to_roi(&k, &camera(i), &person, &s.position(), &cov, 2.0).map(|r| RoiFeedback {
                    stamp: t(now),
                    rect: r.rect,
                });
            }
        }
    }
    assert!(cropped > 200, "the ROI feedback was used for only {cropped} frames");
    worst
        .iter()
        .zip(&sum2)
        .map(|(w, s2)| ((s2 / n2 as f64).sqrt(), *w))
        .collect()
}

#[test]
fn three_mavs_with_the_sim_detector_track_the_walking_person() {
    // GPS is exact here, so the self-offset state has nothing true to find: with the original's
    // offset prior it absorbs the projection's systematic range error (a looking-down camera
    // sees the near top and far bottom edges of a 0.5 m-deep person, so boxes are taller than
    // the height model) and the track is worse than with the offset pinned.
    for (label, params, rms_max, worst_max) in [
        ("original offset prior", CdtParams::default(), 1.2, 2.0),
        (
            "offset pinned",
            CdtParams {
                initial_offset_var_m2: [1e-4; 3],
                offset_noise_m2ps: 1e-6,
                ..CdtParams::default()
            },
            0.4,
            1.0,
        ),
    ] {
        for (i, (rms, worst)) in run_scenario(params).into_iter().enumerate() {
            eprintln!("{label}, mav{i}: error after 8 s: rms {rms:.2} m, worst {worst:.2} m");
            assert!(
                rms < rms_max && worst < worst_max,
                "{label}, mav{i}: rms {rms:.2} m, worst {worst:.2} m"
            );
        }
    }
}

fn frame(seq: u64) -> CameraFrame {
    CameraFrame {
        mav: MavId(0),
        stamp: Timestamp::from_millis(seq as i64 * 33),
        seq,
        width_px: 64,
        height_px: 48,
        encoding: ImageEncoding::Rgb8,
        data: vec![0; 64 * 48 * 3],
        truth: Some(FrameTruth {
            person_box: Some(PixelRect {
                x_min_px: 20.0,
                y_min_px: 5.0,
                x_max_px: 30.0,
                y_max_px: 40.0,
            }),
            joints_px: vec![],
            camera_pose: camera(0).to_wire(),
        }),
    }
}

#[test]
fn worker_drops_stale_frames_and_reports_detections() {
    // 100 ms per frame: frames offered faster than that replace each other.
    let params = SimDetectorParams {
        latency_mean_s: 0.1,
        latency_sigma_s: 0.0,
        miss_probability: 0.0,
        false_positive_rate: 0.0,
        ..SimDetectorParams::default()
    };
    let (worker, mut rx) = DetectorWorker::spawn(MavId(0), Box::new(SimDetector::new(params, 1)), RoiPolicy::default());
    for seq in 0..5 {
        worker.submit(DetectionJob {
            frame: frame(seq),
            camera_pose: camera(0),
            roi: None,
        });
    }
    let mut got = Vec::new();
    while got.len() < 2 {
        match rx.blocking_recv() {
            Some(d) => got.push(d),
            None => panic!("worker stopped"),
        }
        if worker.stats().processed + worker.stats().dropped_stale == 5 && got.len() as u64 == worker.stats().processed
        {
            break;
        }
    }
    let stats = worker.stats();
    assert_eq!(stats.submitted, 5);
    assert!(stats.dropped_stale >= 3, "{stats:?}");
    assert_eq!(stats.processed + stats.dropped_stale, 5, "{stats:?}");
    // The freshest frame is always the last processed.
    assert_eq!(got.last().unwrap().image_seq, 4);
    let d = &got[0];
    assert_eq!(d.detector, "sim");
    assert_eq!(d.detections.len(), 1);
    assert_eq!(d.roi, CropRect::full(64, 48).as_pixel_rect());
    assert!(aircap_protocol::validate::Validate::validate(d).is_ok());
    assert!(stats.last_latency_s > 0.05);
    // A frame without truth makes the sim detector fail: counted, the thread lives on.
    let mut no_truth = frame(9);
    no_truth.truth = None;
    worker.submit(DetectionJob {
        frame: no_truth,
        camera_pose: camera(0),
        roi: None,
    });
    std::thread::sleep(Duration::from_millis(50));
    worker.submit(DetectionJob {
        frame: frame(10),
        camera_pose: camera(0),
        roi: None,
    });
    let next = rx.blocking_recv().expect("worker still runs");
    assert_eq!(next.image_seq, 10);
    assert_eq!(worker.stats().failed, 1);
}
