//! `aircap-hil` as a separate process publishes camera frames (RGB8 + truth), calibration,
//! vehicle truth and person truth over Zenoh on the keys `FleetKeys` builds; a subscriber on a
//! loopback-only session receives them as a companion would.

use std::process::{Command, Stdio};
use std::time::Duration;

use aircap_protocol::keys::{FleetKeys, Node, Topic};
use aircap_protocol::messages::{CameraCalibration, CameraFrame, ImageEncoding, MavId, PersonTruth, VehicleTruth};
use aircap_tests::{ChildGuard, bin_path, workspace_root};
use aircap_transport::{TypedSubscriber, ZenohEndpoints, free_loopback_port, open_session};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn camera_frames_and_truth_arrive_over_zenoh() {
    let zport = free_loopback_port();
    let base = 30000 + (std::process::id() % 2000) as u16 * 10;
    let mut cmd = Command::new(bin_path("aircap-hil").unwrap());
    cmd.current_dir(workspace_root())
        .args([
            "--speed",
            "1",
            "--duration",
            "60",
            "--zenoh-listen",
            &zport.to_string(),
            "--mavlink-base-port",
            &base.to_string(),
        ])
        .args(["--camera-size", "320x240"])
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    let _hil = ChildGuard::spawn("aircap-hil", &mut cmd).unwrap();
    let keys = FleetKeys::new("aircap").unwrap();
    let session = open_session(&ZenohEndpoints::loopback(free_loopback_port(), &[zport]))
        .await
        .unwrap();
    let mut frames = TypedSubscriber::<CameraFrame>::new(&session, keys.mav(MavId(2), Topic::Camera))
        .await
        .unwrap();
    let mut truth = TypedSubscriber::<VehicleTruth>::new(&session, keys.mav(MavId(2), Topic::VehicleTruth))
        .await
        .unwrap();
    let mut person = TypedSubscriber::<PersonTruth>::new(&session, keys.key(Node::Simulator, Topic::PersonTruth))
        .await
        .unwrap();
    let mut calib = TypedSubscriber::<CameraCalibration>::new(&session, keys.mav(MavId(2), Topic::Calibration))
        .await
        .unwrap();
    let mut got = Vec::new();
    // A guard against hanging, not a timing assertion.
    let _ = tokio::time::timeout(Duration::from_secs(45), async {
        while got.len() < 20 {
            match frames.recv().await {
                Some(r) => got.push(r.msg),
                None => break,
            }
        }
    })
    .await;
    assert!(got.len() >= 20, "received {} camera frames", got.len());
    for f in &got {
        assert_eq!(f.mav, MavId(2));
        assert_eq!((f.width_px, f.height_px, f.encoding), (320, 240, ImageEncoding::Rgb8));
        assert_eq!(f.data.len(), 320 * 240 * 3);
        let t = f.truth.as_ref().expect("hil frames carry truth");
        assert_eq!(t.joints_px.len(), 24);
    }
    assert!(
        got.windows(2).all(|w| w[1].seq > w[0].seq && w[1].stamp > w[0].stamp),
        "frames in order"
    );
    let v = tokio::time::timeout(Duration::from_secs(10), truth.recv())
        .await
        .ok()
        .flatten()
        .expect("vehicle truth");
    assert_eq!(v.msg.mav, MavId(2));
    let p = tokio::time::timeout(Duration::from_secs(10), person.recv())
        .await
        .ok()
        .flatten()
        .expect("person truth");
    assert_eq!(p.msg.joints_enu_m.len(), 24);
    let c = tokio::time::timeout(Duration::from_secs(10), calib.recv())
        .await
        .ok()
        .flatten()
        .expect("calibration");
    assert_eq!(c.msg.intrinsics.width_px, 320);
}
