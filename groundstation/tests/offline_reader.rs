//! The session reader on real MCAP files in the companion's recording format: a whole file,
//! the same file truncated (as after a crash) — read to its last good chunk, the loss reported
//! with file and time —, garbage, an undecodable message (reported with channel and time) and
//! a recording without the camera mount (a typed error naming file and channel). No panics.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use aircap_groundstation::offline::OfflineError;
use aircap_groundstation::offline::channels::topics;
use aircap_groundstation::offline::range::TimeRange;
use aircap_groundstation::offline::session::{index_recording, index_session};
use aircap_protocol::camera::Intrinsics;
use aircap_protocol::fixtures::vehicle_state;
use aircap_protocol::frames::{CameraMount, Quat};
use aircap_protocol::{CameraCalibration, MavId, Timestamp};
use base64::Engine;

const T0: i64 = 1_700_000_000_000_000_000;

fn intrinsics() -> Intrinsics {
    Intrinsics {
        width_px: 64,
        height_px: 48,
        fx_px: 50.0,
        fy_px: 50.0,
        cx_px: 32.0,
        cy_px: 24.0,
        distortion: [0.0; 5],
    }
}

fn mount() -> CameraMount {
    CameraMount::pitched(45f64.to_radians(), 0.0, [0.1, 0.0, 0.0])
}

fn jpeg() -> Vec<u8> {
    let rgb = vec![128u8; 64 * 48 * 3];
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 80)
        .encode(&rgb, 64, 48, image::ExtendedColorType::Rgb8)
        .unwrap();
    out
}

/// `seconds` of a MAV recording: states at 50 Hz, images at 10 Hz, calibrations at the start;
/// chunks of ~32 kB so a truncation keeps most of them. `bad_state_at` writes one undecodable
/// state message at that index.
fn write_recording(path: &Path, mav: u16, seconds: usize, with_mount: bool, bad_state_at: Option<usize>) {
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(32 * 1024))
        .create(BufWriter::new(File::create(path).unwrap()))
        .unwrap();
    let mut channels: BTreeMap<&str, u16> = BTreeMap::new();
    let schemas = [
        (topics::STATE, "aircap.VehicleState"),
        (topics::IMAGE, "foxglove.CompressedImage"),
        (topics::CALIBRATION, "foxglove.CameraCalibration"),
        (topics::CAMERA_MOUNT, "aircap.CameraCalibration"),
    ];
    for (topic, schema) in schemas {
        let s = w.add_schema(schema, "jsonschema", b"{}").unwrap();
        channels.insert(topic, w.add_channel(s, topic, "json", &Default::default()).unwrap());
    }
    let mut seq = 0;
    let mut put = |w: &mut mcap::Writer<BufWriter<File>>, topic: &str, t: i64, data: &[u8]| {
        seq += 1;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: channels[topic],
                sequence: seq,
                log_time: t as u64,
                publish_time: t as u64,
            },
            data,
        )
        .unwrap();
    };
    let i = intrinsics();
    let fox = serde_json::json!({
        "timestamp": {"sec": T0 / 1_000_000_000, "nsec": 0}, "frame_id": "cam0",
        "width": i.width_px, "height": i.height_px, "distortion_model": "plumb_bob",
        "D": i.distortion, "K": [i.fx_px, 0.0, i.cx_px, 0.0, i.fy_px, i.cy_px, 0.0, 0.0, 1.0],
        "R": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], "P": vec![0.0_f64; 12],
    });
    // Log time 0, as the companion's recorder writes its latched calibrations.
    put(&mut w, topics::CALIBRATION, 0, &serde_json::to_vec(&fox).unwrap());
    if with_mount {
        let c = CameraCalibration {
            mav: MavId(mav),
            camera: "cam0".into(),
            intrinsics: i,
            mount: mount(),
        };
        put(&mut w, topics::CAMERA_MOUNT, 0, &serde_json::to_vec(&c).unwrap());
    }
    let img = base64::engine::general_purpose::STANDARD.encode(jpeg());
    for k in 0..seconds * 50 {
        let t = T0 + k as i64 * 20_000_000;
        let s = vehicle_state(
            MavId(mav),
            Timestamp::from_nanos(t),
            [k as f64 * 0.01, 0.0, 8.0],
            Quat::IDENTITY,
        );
        if bad_state_at == Some(k) {
            put(&mut w, topics::STATE, t, b"{\"mav\": 1, \"stamp\": \"not a time\"}");
        } else {
            put(&mut w, topics::STATE, t, &serde_json::to_vec(&s).unwrap());
        }
        if k % 5 == 0 {
            let body = serde_json::json!({
                "timestamp": {"sec": t / 1_000_000_000, "nsec": t % 1_000_000_000},
                "frame_id": "cam0", "data": img, "format": "jpeg",
            });
            put(&mut w, topics::IMAGE, t, &serde_json::to_vec(&body).unwrap());
        }
    }
    w.finish().unwrap();
}

#[test]
fn a_whole_recording_is_indexed_with_its_calibration_poses_and_image_times() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("s_mav2.mcap");
    write_recording(&p, 2, 4, true, None);
    let (rec, skipped) = index_recording(&p, &TimeRange::ALL).unwrap();
    assert!(skipped.is_empty(), "{skipped:?}");
    assert_eq!(rec.mav, MavId(2));
    assert_eq!(rec.states.len(), 200);
    assert_eq!(rec.image_stamps.len(), 40);
    let c = rec.calibration().unwrap();
    assert_eq!(c.intrinsics, intrinsics());
    assert_eq!(c.mount, mount());
    // The span is the data's, not the latched calibrations' (log time 0).
    assert_eq!(
        rec.first.unwrap().as_nanos(),
        T0,
        "span starts at the first data message"
    );
}

#[test]
fn a_truncated_recording_reads_to_its_last_good_chunk_and_reports_the_rest() {
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("full_mav1.mcap");
    write_recording(&full, 1, 20, true, None);
    let bytes = std::fs::read(&full).unwrap();
    let cut = dir.path().join("cut_mav1.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).unwrap();
    let (rec, skipped) = index_recording(&cut, &TimeRange::ALL).unwrap();
    let (whole, _) = index_recording(&full, &TimeRange::ALL).unwrap();
    // Most of the file survives, not all of it.
    assert!(
        rec.states.len() > whole.states.len() / 3,
        "{} of {}",
        rec.states.len(),
        whole.states.len()
    );
    assert!(rec.states.len() < whole.states.len());
    assert_eq!(skipped.len(), 1, "{skipped:?}");
    let s = &skipped[0];
    assert_eq!(s.file, cut);
    assert_eq!(s.channel, None);
    // The report says after which time data is missing: the last good message's.
    assert_eq!(s.time, rec.last);
    let text = s.to_string();
    assert!(
        text.contains("cut_mav1.mcap") && text.contains("after the last good message"),
        "{text}"
    );
}

#[test]
fn garbage_and_undecodable_messages_are_reported_never_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk_mav3.mcap");
    std::fs::write(&junk, b"this is not an mcap file at all").unwrap();
    let (rec, skipped) = index_recording(&junk, &TimeRange::ALL).unwrap();
    assert!(rec.states.is_empty());
    assert_eq!(skipped.len(), 1);
    assert!(skipped[0].to_string().contains("junk_mav3.mcap"), "{}", skipped[0]);

    let bad = dir.path().join("bad_mav1.mcap");
    write_recording(&bad, 1, 2, true, Some(17));
    let (rec, skipped) = index_recording(&bad, &TimeRange::ALL).unwrap();
    assert_eq!(rec.states.len(), 99);
    assert_eq!(skipped.len(), 1, "{skipped:?}");
    assert_eq!(skipped[0].channel.as_deref(), Some(topics::STATE));
    assert_eq!(skipped[0].time, Some(Timestamp::from_nanos(T0 + 17 * 20_000_000)));
    assert!(skipped[0].reason.contains("JSON"), "{}", skipped[0].reason);
}

#[test]
fn a_recording_without_the_mount_is_a_typed_error_naming_file_and_channel() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("s_mav1.mcap");
    write_recording(&p, 1, 1, false, None);
    let (rec, _) = index_recording(&p, &TimeRange::ALL).unwrap();
    let e = rec.calibration().unwrap_err();
    assert!(matches!(e, OfflineError::MissingCalibration { mav: 1, .. }), "{e}");
    let text = e.to_string();
    assert!(
        text.contains("s_mav1.mcap") && text.contains(topics::CAMERA_MOUNT),
        "{text}"
    );
}

#[test]
fn a_folder_without_recordings_and_a_range_are_checked() {
    let dir = tempfile::tempdir().unwrap();
    let e = index_session(dir.path(), &TimeRange::ALL).unwrap_err();
    assert!(e.to_string().contains("no MAV recordings"), "{e}");
    let p = dir.path().join("s_mav1.mcap");
    write_recording(&p, 1, 4, true, None);
    let r: aircap_groundstation::offline::RelativeRange = "1..2".parse().unwrap();
    let range = r.resolve(Timestamp::from_nanos(T0));
    let idx = index_session(dir.path(), &range).unwrap();
    // Images at 10 Hz within [1 s, 2 s], both ends included.
    assert_eq!(idx.mavs[0].image_stamps.len(), 11);
}
