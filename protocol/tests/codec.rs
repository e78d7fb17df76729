//! Codec properties: every message round-trips; arbitrary bytes never panic; every kind of
//! corruption gives its own typed error.

use aircap_protocol::camera::Intrinsics;
use aircap_protocol::codec::{DecodeError, HEADER_LEN, MessageKind, WIRE_VERSION, peek_kind};
use aircap_protocol::frames::{CameraMount, Quat, WirePose};
use aircap_protocol::geodesy::Geodetic;
use aircap_protocol::*;
use proptest::prelude::*;

fn f() -> impl Strategy<Value = f64> {
    -1e6f64..1e6
}
fn nn() -> impl Strategy<Value = f64> {
    0f64..1e4
}
fn v3() -> impl Strategy<Value = [f64; 3]> {
    [f(), f(), f()]
}
fn quat() -> impl Strategy<Value = Quat> {
    (-1f64..1.0, -1f64..1.0, -1f64..1.0, 0.1f64..1.0).prop_map(|(x, y, z, w)| {
        let n = (x * x + y * y + z * z + w * w).sqrt();
        Quat {
            w: w / n,
            x: x / n,
            y: y / n,
            z: z / n,
        }
    })
}
fn cov3() -> impl Strategy<Value = [[f64; 3]; 3]> {
    (nn(), nn(), nn(), f()).prop_map(|(a, b, c, o)| [[a, o, 0.0], [o, b, 0.0], [0.0, 0.0, c]])
}
fn stamp() -> impl Strategy<Value = Timestamp> {
    any::<i64>().prop_map(Timestamp)
}
fn mav() -> impl Strategy<Value = MavId> {
    any::<u16>().prop_map(MavId)
}
fn pose() -> impl Strategy<Value = WirePose> {
    (v3(), quat()).prop_map(|(p, q)| WirePose {
        position_enu_m: p,
        orientation: q,
    })
}
fn rect() -> impl Strategy<Value = PixelRect> {
    (0f64..2000.0, 0f64..2000.0, 0f64..500.0, 0f64..500.0).prop_map(|(x, y, w, h)| PixelRect {
        x_min_px: x,
        y_min_px: y,
        x_max_px: x + w,
        y_max_px: y + h,
    })
}
fn text() -> impl Strategy<Value = String> {
    "[a-zA-Z0-9 _.-]{0,40}"
}

fn vehicle_state() -> impl Strategy<Value = VehicleState> {
    (
        (
            mav(),
            stamp(),
            v3(),
            (-90f64..90.0, -180f64..180.0, -500f64..9000.0),
            v3(),
            quat(),
        ),
        (
            cov3(),
            cov3(),
            any::<bool>(),
            any::<u32>(),
            prop::option::of(0f64..1.0),
            0f64..60.0,
        ),
        (any::<u8>(), prop::option::of(nn()), any::<bool>(), nn(), any::<u64>()),
    )
        .prop_map(
            |((mav, stamp, p, (lat, lon, alt), v, q), (pc, vc, armed, cm, rem, volt), (sats, hacc, ok, sil, errs))| {
                VehicleState {
                    mav,
                    stamp,
                    position_enu_m: p,
                    geodetic: Geodetic::new(lat, lon, alt),
                    velocity_enu_mps: v,
                    attitude: q,
                    position_cov_m2: pc,
                    velocity_cov_m2ps2: vc,
                    autopilot: AutopilotStatus {
                        family: AutopilotFamily::Px4,
                        mode: FlightMode::Guided,
                        custom_mode: cm,
                        armed,
                    },
                    battery: BatteryStatus {
                        voltage_v: volt,
                        remaining_frac: rem,
                    },
                    gps: GpsStatus {
                        fix: GpsFix::RtkFixed,
                        satellites: sats,
                        h_acc_m: hacc,
                        v_acc_m: None,
                    },
                    link: LinkHealth {
                        autopilot_link_ok: ok,
                        autopilot_silence_s: sil,
                        mavlink_errors: errs,
                    },
                }
            },
        )
}

fn detections() -> impl Strategy<Value = PersonDetections> {
    let det = (rect(), 0f64..1.0, [nn(), nn(), nn(), nn()]).prop_map(|(rect, score, v)| BoxDetection {
        rect,
        score,
        corner_var_px2: v,
    });
    (
        mav(),
        stamp(),
        any::<u64>(),
        1u32..4000,
        1u32..4000,
        rect(),
        prop::collection::vec(det, 0..8),
        pose(),
        text(),
    )
        .prop_map(|(mav, s, seq, w, h, roi, d, pose, name)| PersonDetections {
            mav,
            image_stamp: s,
            image_seq: seq,
            image_width_px: w,
            image_height_px: h,
            roi,
            detections: d,
            camera_pose: pose,
            detector: name,
        })
}

fn estimate() -> impl Strategy<Value = PersonEstimate> {
    (mav(), stamp(), v3(), v3(), prop::array::uniform6(nn()), v3(), stamp()).prop_map(|(m, s, p, v, d, o, l)| {
        let mut c = [[0.0; 6]; 6];
        for i in 0..6 {
            c[i][i] = d[i];
        }
        PersonEstimate {
            producer: m,
            stamp: s,
            status: TrackStatus::Coasting,
            position_enu_m: p,
            velocity_enu_mps: v,
            covariance: c,
            self_offset_enu_m: o,
            last_update: l,
        }
    })
}

fn formation() -> impl Strategy<Value = FormationSettings> {
    (
        0.1f64..50.0,
        0.1f64..50.0,
        0.1f64..10.0,
        0f64..10.0,
        0.1f64..20.0,
        0.1f64..5.0,
    )
        .prop_map(|(r, a, s, k, h, v)| FormationSettings {
            radius_m: r,
            altitude_above_person_m: a,
            min_separation_m: s,
            person_keepout_m: k,
            max_horizontal_speed_mps: h,
            max_vertical_speed_mps: v,
        })
}

fn command() -> impl Strategy<Value = OperatorCommand> {
    let kind = prop_oneof![
        "[a-z0-9_]{1,20}".prop_map(|s| CommandKind::RecordStart { session: s }),
        Just(CommandKind::RecordStop),
        (0.5f64..100.0).prop_map(|a| CommandKind::Takeoff { altitude_m: a }),
        Just(CommandKind::Follow),
        Just(CommandKind::Hold),
        Just(CommandKind::Land),
        Just(CommandKind::ReturnToLaunch),
        Just(CommandKind::Abort),
        formation().prop_map(CommandKind::SetFormation),
    ];
    let target = prop_oneof![Just(CommandTarget::AllMavs), mav().prop_map(CommandTarget::Mav)];
    (any::<u64>(), target, stamp(), kind).prop_map(|(id, target, issued, kind)| OperatorCommand {
        request_id: id,
        target,
        issued,
        kind,
    })
}

fn ack() -> impl Strategy<Value = CommandAck> {
    let result = prop_oneof![
        Just(AckResult::Accepted),
        Just(AckResult::Completed),
        text().prop_map(|r| AckResult::Rejected { reason: r }),
        text().prop_map(|r| AckResult::Failed { reason: r }),
    ];
    (any::<u64>(), mav(), stamp(), result).prop_map(|(id, mav, stamp, result)| CommandAck {
        request_id: id,
        mav,
        stamp,
        result,
    })
}

fn trajectory() -> impl Strategy<Value = PlannedTrajectory> {
    let pt = (v3(), v3()).prop_map(|(p, v)| TrajectoryPoint {
        position_enu_m: p,
        velocity_enu_mps: v,
    });
    (mav(), stamp(), 0.01f64..1.0, prop::collection::vec(pt, 0..20)).prop_map(|(mav, stamp, dt, points)| {
        PlannedTrajectory {
            mav,
            stamp,
            dt_s: dt,
            points,
        }
    })
}

fn frame() -> impl Strategy<Value = CameraFrame> {
    (
        mav(),
        stamp(),
        any::<u64>(),
        1u32..8,
        1u32..8,
        any::<u8>(),
        prop::option::of((prop::option::of(rect()), pose())),
    )
        .prop_map(|(mav, stamp, seq, w, h, fill, truth)| CameraFrame {
            mav,
            stamp,
            seq,
            width_px: w,
            height_px: h,
            encoding: ImageEncoding::Rgb8,
            data: vec![fill; (w * h * 3) as usize],
            truth: truth.map(|(b, p)| FrameTruth {
                person_box: b,
                joints_px: vec![Some([1.0, 2.0]), None],
                camera_pose: p,
            }),
        })
}

fn calibration() -> impl Strategy<Value = CameraCalibration> {
    (
        mav(),
        text(),
        1u32..4000,
        1u32..4000,
        1f64..5000.0,
        [f(), f(), f(), f(), f()],
        quat(),
        v3(),
    )
        .prop_map(|(mav, cam, w, h, fpx, d, q, t)| CameraCalibration {
            mav,
            camera: cam,
            intrinsics: Intrinsics {
                width_px: w,
                height_px: h,
                fx_px: fpx,
                fy_px: fpx,
                cx_px: w as f64 / 2.0,
                cy_px: h as f64 / 2.0,
                distortion: d,
            },
            mount: CameraMount {
                translation_frd_m: t,
                frd_from_optical: q,
            },
        })
}

fn heartbeat() -> impl Strategy<Value = Heartbeat> {
    let alert = (text(), text()).prop_map(|(c, t)| Alert {
        severity: Severity::Warning,
        code: c,
        text: t,
    });
    (
        text(),
        prop::option::of(mav()),
        stamp(),
        nn(),
        any::<bool>(),
        prop::collection::vec(alert, 0..3),
        prop::option::of((any::<u64>(), any::<u64>(), prop::option::of(any::<u64>()))),
    )
        .prop_map(|(node, mav, stamp, up, rec, alerts, recorder)| Heartbeat {
            node,
            role: NodeRole::Companion,
            mav,
            stamp,
            uptime_s: up,
            mission: Some(MissionState::Following),
            recording: rec,
            alerts,
            recorder: recorder.map(|(r, d, f)| RecorderStatus {
                frames_recorded: r,
                frames_dropped: d,
                free_disk_bytes: f,
            }),
            // Reuses the recorder's draws: the codec only needs every field exercised.
            health: recorder.map(|(r, d, f)| HealthReport {
                window_s: 0.5,
                detector_hz: Some(up),
                data_age_s: f.map(|f| f as f64 * 1e-9),
                frames_captured: r,
                frames_recorded: r.saturating_sub(d),
                frames_recorder_dropped: d,
                frames_detector_skipped: d / 2,
                loop_overruns: d % 3,
            }),
        })
}

fn person_truth() -> impl Strategy<Value = PersonTruth> {
    (
        stamp(),
        v3(),
        quat(),
        prop::collection::vec(v3(), 24),
        prop::collection::vec(v3(), 24),
        prop::collection::vec(f(), 10),
    )
        .prop_map(|(s, r, q, p, j, b)| PersonTruth {
            stamp: s,
            root_position_enu_m: r,
            root_orientation: q,
            pose_axis_angle: p,
            joints_enu_m: j,
            shape: b,
        })
}

fn vehicle_truth() -> impl Strategy<Value = VehicleTruth> {
    (mav(), stamp(), v3(), v3(), quat()).prop_map(|(m, s, p, v, q)| VehicleTruth {
        mav: m,
        stamp: s,
        position_enu_m: p,
        velocity_enu_mps: v,
        attitude: q,
    })
}

fn sim_clock() -> impl Strategy<Value = SimClock> {
    (stamp(), 0.0..100.0f64, any::<bool>()).prop_map(|(s, r, p)| SimClock {
        sim_time: s,
        real_time_factor: r,
        paused: p,
    })
}

fn round_trip<M: WireMessage + PartialEq + std::fmt::Debug>(m: &M) {
    let bytes = encode(m).expect("valid message encodes");
    assert_eq!(peek_kind(&bytes).unwrap(), M::KIND);
    let back: M = decode(&bytes).expect("decodes");
    assert_eq!(&back, m);
    assert_eq!(decode_any(&bytes).unwrap().kind(), M::KIND);
    // Every strict prefix fails cleanly.
    for cut in [0, 1, HEADER_LEN, bytes.len().saturating_sub(1)] {
        if cut < bytes.len() {
            assert!(decode::<M>(&bytes[..cut]).is_err());
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]
    #[test] fn vehicle_state_round_trips(m in vehicle_state()) { round_trip(&m) }
    #[test] fn sim_clock_round_trips(m in sim_clock()) { round_trip(&m) }
    #[test] fn detections_round_trip(m in detections()) { round_trip(&m) }
    #[test] fn estimate_round_trips(m in estimate()) { round_trip(&m) }
    #[test] fn command_round_trips(m in command()) { round_trip(&m) }
    #[test] fn ack_round_trips(m in ack()) { round_trip(&m) }
    #[test] fn trajectory_round_trips(m in trajectory()) { round_trip(&m) }
    #[test] fn frame_round_trips(m in frame()) { round_trip(&m) }
    #[test] fn calibration_round_trips(m in calibration()) { round_trip(&m) }
    #[test] fn heartbeat_round_trips(m in heartbeat()) { round_trip(&m) }
    #[test] fn person_truth_round_trips(m in person_truth()) { round_trip(&m) }
    #[test] fn vehicle_truth_round_trips(m in vehicle_truth()) { round_trip(&m) }
    #[test] fn formation_round_trips(m in formation()) { round_trip(&m) }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        let _ = decode_any(&bytes);
        let _ = decode::<PersonDetections>(&bytes);
    }

    #[test]
    fn arbitrary_payload_after_a_valid_header_never_panics(kind in 1u8..=12, body in prop::collection::vec(any::<u8>(), 0..512)) {
        let mut bytes = vec![b'A', b'C', WIRE_VERSION, kind];
        bytes.extend(body);
        let _ = decode_any(&bytes);
    }

    #[test]
    fn flipped_bytes_never_panic(m in detections(), pos in any::<prop::sample::Index>(), val in any::<u8>()) {
        let mut bytes = encode(&m).unwrap();
        let i = pos.index(bytes.len());
        bytes[i] = val;
        let _ = decode_any(&bytes);
    }
}

fn sample_estimate() -> PersonEstimate {
    PersonEstimate {
        producer: MavId(1),
        stamp: Timestamp(5),
        status: TrackStatus::Tracking,
        position_enu_m: [1.0, 2.0, 0.0],
        velocity_enu_mps: [0.0; 3],
        covariance: [[0.0; 6]; 6],
        self_offset_enu_m: [0.0; 3],
        last_update: Timestamp(5),
    }
}

#[test]
fn typed_errors_for_each_corruption() {
    let bytes = encode(&sample_estimate()).unwrap();
    assert_eq!(
        decode::<PersonEstimate>(&bytes[..2]),
        Err(DecodeError::TooShort { got: 2 })
    );
    let mut b = bytes.clone();
    b[0] = b'X';
    assert!(matches!(
        decode::<PersonEstimate>(&b),
        Err(DecodeError::BadMagic { .. })
    ));
    let mut b = bytes.clone();
    b[2] = WIRE_VERSION + 1;
    assert_eq!(
        decode::<PersonEstimate>(&b),
        Err(DecodeError::UnsupportedVersion { got: WIRE_VERSION + 1 })
    );
    let mut b = bytes.clone();
    b[3] = 200;
    assert_eq!(decode::<PersonEstimate>(&b), Err(DecodeError::UnknownKind(200)));
    assert_eq!(
        decode::<VehicleTruth>(&bytes),
        Err(DecodeError::WrongKind {
            expected: MessageKind::VehicleTruth,
            got: MessageKind::PersonEstimate
        })
    );
    assert_eq!(
        decode::<PersonEstimate>(&bytes[..bytes.len() - 3]),
        Err(DecodeError::Truncated {
            kind: MessageKind::PersonEstimate
        })
    );
    let mut b = bytes.clone();
    b.push(0);
    assert_eq!(
        decode::<PersonEstimate>(&b),
        Err(DecodeError::TrailingBytes {
            kind: MessageKind::PersonEstimate,
            extra: 1
        })
    );
}

#[test]
fn a_sim_clock_with_a_negative_or_nan_rate_is_refused() {
    for rtf in [-1.0, f64::NAN] {
        let c = SimClock {
            sim_time: Timestamp::from_nanos(1),
            real_time_factor: rtf,
            paused: false,
        };
        let err = encode(&c).unwrap_err().to_string();
        assert!(err.contains("real_time_factor"), "{err}");
    }
}

#[test]
fn nan_is_refused_on_both_sides() {
    let mut e = sample_estimate();
    e.position_enu_m[1] = f64::NAN;
    let err = encode(&e).unwrap_err();
    assert!(err.to_string().contains("position_enu_m[1]"), "{err}");
    // A foreign encoder that lets NaN through is caught at decode, with the field named.
    let mut bytes = encode(&sample_estimate()).unwrap();
    let one = 2.0f64.to_le_bytes();
    let at = bytes.windows(8).position(|w| w == one).expect("2.0 is in the payload");
    bytes[at..at + 8].copy_from_slice(&f64::NAN.to_le_bytes());
    match decode::<PersonEstimate>(&bytes) {
        Err(DecodeError::Invalid { source, .. }) => assert_eq!(source.field, "position_enu_m[1]"),
        other => panic!("expected Invalid, got {other:?}"),
    }
}

#[test]
fn rgb_frame_with_wrong_length_is_invalid() {
    let f = CameraFrame {
        mav: MavId(1),
        stamp: Timestamp(0),
        seq: 0,
        width_px: 4,
        height_px: 4,
        encoding: ImageEncoding::Rgb8,
        data: vec![0; 47],
        truth: None,
    };
    assert!(encode(&f).is_err());
}

#[test]
fn detection_message_is_compact() {
    let d = PersonDetections {
        mav: MavId(1),
        image_stamp: Timestamp::from_secs_f64(1.765e9),
        image_seq: 1234,
        image_width_px: 1920,
        image_height_px: 1080,
        roi: PixelRect {
            x_min_px: 0.0,
            y_min_px: 0.0,
            x_max_px: 1920.0,
            y_max_px: 1080.0,
        },
        detections: vec![BoxDetection {
            rect: PixelRect {
                x_min_px: 900.0,
                y_min_px: 400.0,
                x_max_px: 960.0,
                y_max_px: 560.0,
            },
            score: 0.9,
            corner_var_px2: [4.0, 4.0, 4.0, 4.0],
        }],
        camera_pose: WirePose {
            position_enu_m: [0.0, -8.0, 8.0],
            orientation: Quat::IDENTITY,
        },
        detector: "ssd".into(),
    };
    let n = encode(&d).unwrap().len();
    assert!(n < 256, "{n} bytes");
}
