//! The vehicle pose history interpolated at camera capture times: positions linear, attitude
//! spherical-linear (the short way round), the camera pose through the mount, and every
//! lookup outside the kept window a typed error.

use aircap_companion::camera::pose_history::PoseLookupError;
use aircap_companion::camera::{PoseHistory, PoseSample};
use aircap_protocol::Timestamp;
use aircap_protocol::frames::{CameraMount, enu_from_frd_euler, frd_euler_from_enu};
use nalgebra::Vector3;

/// Stamps near today's epoch, built in integer nanoseconds (an f64 of 1.7e9 s would round).
fn t(s: f64) -> Timestamp {
    Timestamp::from_nanos(1_700_000_000_000_000_000 + (s * 1e9).round() as i64)
}

fn sample(s: f64, p: [f64; 3], yaw_deg: f64) -> PoseSample {
    PoseSample {
        stamp: t(s),
        position_enu_m: Vector3::from(p),
        enu_from_frd: enu_from_frd_euler(0.0, 0.0, yaw_deg.to_radians()),
    }
}

fn yaw_deg(s: &PoseSample) -> f64 {
    frd_euler_from_enu(&s.enu_from_frd).2.to_degrees()
}

#[test]
fn interpolates_position_and_yaw_between_samples() {
    let mut h = PoseHistory::new(5.0, 0.05);
    h.push(sample(0.0, [0.0, 0.0, 8.0], 10.0));
    h.push(sample(0.01, [1.0, -2.0, 9.0], 30.0));
    let m = h.at(t(0.0025)).unwrap();
    assert!(
        (m.position_enu_m - Vector3::new(0.25, -0.5, 8.25)).norm() < 1e-6,
        "{}",
        m.position_enu_m
    );
    assert!((yaw_deg(&m) - 15.0).abs() < 1e-3, "{}", yaw_deg(&m));
    assert_eq!(m.stamp, t(0.0025));
    // Exactly on a sample: that sample.
    let a = h.at(t(0.0)).unwrap();
    assert!((a.position_enu_m - Vector3::new(0.0, 0.0, 8.0)).norm() < 1e-12);
}

#[test]
fn yaw_interpolates_the_short_way_across_north_south_wrap() {
    let mut h = PoseHistory::new(5.0, 0.05);
    // 170° → −170° (= 190°): halfway is 180°, not 0°.
    h.push(sample(0.0, [0.0; 3], 170.0));
    h.push(sample(1.0, [0.0; 3], -170.0));
    let y = yaw_deg(&h.at(t(0.5)).unwrap());
    assert!((y.abs() - 180.0).abs() < 1e-3, "halfway yaw {y}°");
    let y = yaw_deg(&h.at(t(0.25)).unwrap());
    assert!((y - 175.0).abs() < 1e-3, "quarter yaw {y}°");
}

#[test]
fn out_of_order_and_duplicate_samples_are_sorted_in() {
    let mut h = PoseHistory::new(5.0, 0.05);
    h.push(sample(0.02, [2.0, 0.0, 0.0], 0.0));
    h.push(sample(0.0, [0.0, 0.0, 0.0], 0.0));
    h.push(sample(0.01, [9.0, 0.0, 0.0], 0.0));
    h.push(sample(0.01, [1.0, 0.0, 0.0], 0.0)); // replaces the duplicate stamp
    assert_eq!(h.len(), 3);
    let m = h.at(t(0.015)).unwrap();
    assert!((m.position_enu_m.x - 1.5).abs() < 1e-6, "{}", m.position_enu_m.x);
}

#[test]
fn lookups_outside_the_window_are_typed_errors() {
    let mut h = PoseHistory::new(1.0, 0.05);
    assert!(matches!(h.at(t(0.0)), Err(PoseLookupError::Empty)));
    for k in 0..=300 {
        h.push(sample(k as f64 * 0.01, [k as f64, 0.0, 0.0], 0.0));
    }
    // Only the last second is kept (3.0 − 1.0 = 2.0 s onward).
    assert!(h.len() <= 102, "{}", h.len());
    assert!(matches!(h.at(t(1.5)), Err(PoseLookupError::TooOld { by_s, .. }) if by_s > 0.4));
    assert!(h.at(t(2.5)).is_ok());
    // A little past the newest sample: held; beyond the limit: refused.
    let held = h.at(t(3.03)).unwrap();
    assert!((held.position_enu_m.x - 300.0).abs() < 1e-9);
    assert!(matches!(h.at(t(3.2)), Err(PoseLookupError::TooNew { by_s, .. }) if (by_s - 0.2).abs() < 1e-6));
}

#[test]
fn camera_pose_goes_through_the_mount() {
    let mut h = PoseHistory::new(5.0, 0.05);
    // Facing east (NED yaw 90°), then moving 1 m east over 0.1 s.
    h.push(sample(0.0, [0.0, 0.0, 8.0], 90.0));
    h.push(sample(0.1, [1.0, 0.0, 8.0], 90.0));
    let mount = CameraMount::pitched(45f64.to_radians(), 0.0, [0.2, 0.0, 0.0]);
    let cam = h.camera_pose_at(t(0.05), &mount).unwrap();
    // The camera sits 0.2 m ahead (east) of the vehicle's interpolated 0.5 m east.
    assert!(
        (cam.position_enu_m - Vector3::new(0.7, 0.0, 8.0)).norm() < 1e-6,
        "{}",
        cam.position_enu_m
    );
    // Its optical axis (+z optical) looks east and 45° down.
    let axis = cam.enu_from_optical * Vector3::z();
    let want = Vector3::new(1.0, 0.0, -1.0).normalize();
    assert!((axis - want).norm() < 1e-6, "{axis}");
}
