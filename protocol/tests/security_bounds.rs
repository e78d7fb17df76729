//! Bounded inputs: a member that sends oversized collections or payloads gets a typed error
//! naming the field (or the size), never makes the receiver allocate without bound.

use aircap_protocol::codec::{
    DecodeError, HEADER_LEN, MAGIC, MessageKind, WIRE_VERSION, decode, encode, max_payload_bytes,
};
use aircap_protocol::frames::{Quat, WirePose};
use aircap_protocol::validate::caps;
use aircap_protocol::*;
use proptest::prelude::*;

/// Header + postcard body, bypassing `encode`'s validation (what a hostile sender can do).
fn raw<M: serde::Serialize>(kind: MessageKind, m: &M) -> Vec<u8> {
    let mut out = vec![MAGIC[0], MAGIC[1], WIRE_VERSION, kind as u8];
    out.extend(postcard::to_allocvec(m).unwrap());
    out
}

fn plan(n: usize) -> PlannedTrajectory {
    PlannedTrajectory {
        mav: MavId(1),
        stamp: Timestamp::from_secs_f64(1.0),
        dt_s: 0.1,
        points: vec![
            TrajectoryPoint {
                position_enu_m: [1.0, 2.0, 3.0],
                velocity_enu_mps: [0.0; 3]
            };
            n
        ],
    }
}

fn detections(n: usize) -> PersonDetections {
    let b = BoxDetection {
        rect: PixelRect {
            x_min_px: 1.0,
            y_min_px: 1.0,
            x_max_px: 5.0,
            y_max_px: 9.0,
        },
        score: 0.5,
        corner_var_px2: [1.0; 4],
    };
    PersonDetections {
        mav: MavId(2),
        image_stamp: Timestamp::from_secs_f64(1.0),
        image_seq: 1,
        image_width_px: 640,
        image_height_px: 480,
        roi: b.rect,
        detections: vec![b; n],
        camera_pose: WirePose {
            position_enu_m: [0.0; 3],
            orientation: Quat::IDENTITY,
        },
        detector: "test".into(),
    }
}

fn invalid_field(r: Result<impl std::fmt::Debug, DecodeError>) -> (String, String) {
    match r {
        Err(DecodeError::Invalid { source, .. }) => (source.field, source.reason),
        other => panic!("expected an Invalid error, got {other:?}"),
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn plans_up_to_the_cap_decode_and_longer_ones_are_refused_by_name(n in 0usize..(2 * caps::PLAN_POINTS)) {
        let p = plan(n);
        let bytes = raw(MessageKind::PlannedTrajectory, &p);
        if n <= caps::PLAN_POINTS {
            prop_assert_eq!(decode::<PlannedTrajectory>(&bytes).unwrap(), p.clone());
            prop_assert!(encode(&p).is_ok());
        } else {
            let (field, reason) = invalid_field(decode::<PlannedTrajectory>(&bytes));
            prop_assert_eq!(field, "points");
            prop_assert!(reason.contains(&caps::PLAN_POINTS.to_string()), "{}", reason);
            prop_assert!(encode(&p).is_err(), "the sender refuses too");
        }
    }

    #[test]
    fn boxes_per_detection_are_capped(n in 0usize..(3 * caps::DETECTIONS)) {
        let d = detections(n);
        let r = decode::<PersonDetections>(&raw(MessageKind::PersonDetections, &d));
        if n <= caps::DETECTIONS {
            prop_assert_eq!(r.unwrap(), d);
        } else {
            prop_assert_eq!(invalid_field(r).0, "detections");
        }
    }

    /// A length prefix that promises more elements than the payload holds: an error,
    /// decided from the bytes present (no allocation sized by the claim).
    #[test]
    fn huge_length_prefixes_are_errors(claim in (caps::PLAN_POINTS as u64 + 1)..u64::MAX / 2, tail in prop::collection::vec(any::<u8>(), 0..64)) {
        let mut bytes = raw(MessageKind::PlannedTrajectory, &plan(0));
        bytes.pop(); // the empty vec's length byte
        let mut v = claim;
        while v >= 0x80 { bytes.push((v as u8) | 0x80); v >>= 7; }
        bytes.push(v as u8);
        bytes.extend(tail);
        prop_assert!(decode::<PlannedTrajectory>(&bytes).is_err());
    }

    #[test]
    fn long_strings_are_refused_by_name(extra in 1usize..2000) {
        let mut d = detections(1);
        d.detector = "x".repeat(caps::NAME_BYTES + extra);
        prop_assert_eq!(invalid_field(decode::<PersonDetections>(&raw(MessageKind::PersonDetections, &d))).0, "detector");
    }
}

#[test]
fn heartbeat_alerts_and_their_text_are_capped() {
    let alert = Alert {
        severity: Severity::Info,
        code: "c".into(),
        text: "t".into(),
    };
    let mut hb = Heartbeat {
        node: "mav1".into(),
        role: NodeRole::Companion,
        mav: Some(MavId(1)),
        stamp: Timestamp::from_secs_f64(1.0),
        uptime_s: 1.0,
        mission: None,
        recording: false,
        alerts: vec![alert.clone(); caps::ALERTS + 1],
        recorder: None,
        health: None,
    };
    assert_eq!(
        invalid_field(decode::<Heartbeat>(&raw(MessageKind::Heartbeat, &hb))).0,
        "alerts"
    );
    hb.alerts = vec![Alert {
        text: "y".repeat(caps::ALERT_TEXT_BYTES + 1),
        ..alert
    }];
    assert_eq!(
        invalid_field(decode::<Heartbeat>(&raw(MessageKind::Heartbeat, &hb))).0,
        "alerts[0].text"
    );
}

#[test]
fn person_truth_collections_are_capped() {
    let t = PersonTruth {
        stamp: Timestamp::from_secs_f64(1.0),
        root_position_enu_m: [0.0; 3],
        root_orientation: Quat::IDENTITY,
        pose_axis_angle: vec![[0.0; 3]; 24],
        joints_enu_m: vec![[0.0; 3]; 24],
        shape: vec![0.0; caps::SHAPE_COEFFS + 1],
    };
    assert_eq!(
        invalid_field(decode::<PersonTruth>(&raw(MessageKind::PersonTruth, &t))).0,
        "shape"
    );
}

#[test]
fn oversized_payloads_are_refused_before_decoding() {
    let cap = max_payload_bytes(MessageKind::PlannedTrajectory);
    let mut bytes = raw(MessageKind::PlannedTrajectory, &plan(3));
    bytes.resize(cap + 1, 0);
    assert_eq!(
        decode::<PlannedTrajectory>(&bytes),
        Err(DecodeError::TooLarge {
            kind: MessageKind::PlannedTrajectory,
            got: cap + 1,
            cap
        })
    );
    let msg = decode::<PlannedTrajectory>(&bytes).unwrap_err().to_string();
    assert!(
        msg.contains("PlannedTrajectory") && msg.contains(&cap.to_string()),
        "{msg}"
    );
    assert!(max_payload_bytes(MessageKind::CameraFrame) > 640 * 480 * 3 + HEADER_LEN);
}

#[test]
fn oversized_images_are_refused_by_name() {
    let f = CameraFrame {
        mav: MavId(1),
        stamp: Timestamp::from_secs_f64(1.0),
        seq: 0,
        width_px: caps::IMAGE_SIDE_PX + 1,
        height_px: 1,
        encoding: ImageEncoding::Jpeg,
        data: vec![0; 8],
        truth: None,
    };
    assert_eq!(
        invalid_field(decode::<CameraFrame>(&raw(MessageKind::CameraFrame, &f))).0,
        "size"
    );
}
