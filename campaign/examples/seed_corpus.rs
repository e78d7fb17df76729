//! Writes the seed corpora of the fuzz targets into `fuzz/corpus/<target>/` (committed; small):
//! `cargo run -p aircap-campaign --example seed_corpus`. Real inputs of each kind: wire
//! messages, MAVLink frames from a plausible autopilot, recordings (finished, killed, torn),
//! the example configs and the prepared detector descriptions.

use std::path::{Path, PathBuf};

use aircap_companion::autopilot::mav::{self, MavMessage};
use aircap_companion::recording::{Recorder, RecorderOptions};
use aircap_protocol::camera::Intrinsics;
use aircap_protocol::frames::{CameraMount, Quat};
use aircap_protocol::*;
use mavlink::{MavHeader, MavlinkVersion, Message};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn put(target: &str, name: &str, bytes: &[u8]) {
    let dir = root().join("fuzz/corpus").join(target);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join(name), bytes).unwrap();
}

fn wire() {
    let t = Timestamp::from_secs_f64(1_700_000_000.5);
    let vs = fixtures::vehicle_state(MavId(2), t, [3.0, -4.0, 8.0], Quat::IDENTITY);
    put("protocol_codec", "vehicle_state", &encode(&vs).unwrap());
    let cmds = [
        CommandKind::RecordStart {
            session: "field-day".into(),
        },
        CommandKind::Takeoff { altitude_m: 8.0 },
        CommandKind::Follow,
    ];
    for (k, kind) in cmds.into_iter().enumerate() {
        let c = OperatorCommand {
            request_id: k as u64 + 1,
            target: if k == 0 {
                CommandTarget::AllMavs
            } else {
                CommandTarget::Mav(MavId(1))
            },
            issued: t,
            kind,
        };
        put("protocol_codec", &format!("command_{k}"), &encode(&c).unwrap());
    }
    let ack = CommandAck {
        request_id: 7,
        mav: MavId(3),
        stamp: t,
        result: AckResult::Rejected {
            reason: "not flying".into(),
        },
    };
    put("protocol_codec", "ack_rejected", &encode(&ack).unwrap());
    let f = FormationSettings {
        radius_m: 8.0,
        altitude_above_person_m: 8.0,
        min_separation_m: 3.0,
        person_keepout_m: 4.0,
        max_horizontal_speed_mps: 3.0,
        max_vertical_speed_mps: 1.0,
    };
    put("protocol_codec", "formation", &encode(&f).unwrap());
    let cal = CameraCalibration {
        mav: MavId(1),
        camera: "cam0".into(),
        intrinsics: Intrinsics::from_hfov(640, 480, 1.2),
        mount: CameraMount::pitched(0.7, 0.0, [0.1, 0.0, 0.05]),
    };
    put("protocol_codec", "calibration", &encode(&cal).unwrap());
}

fn autopilot_messages() -> Vec<MavMessage> {
    vec![
        MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
            custom_mode: 4,
            mavtype: mav::MavType::MAV_TYPE_QUADROTOR,
            autopilot: mav::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode: mav::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                | mav::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
            system_status: mav::MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        }),
        MavMessage::GPS_RAW_INT(mav::GPS_RAW_INT_DATA {
            fix_type: mav::GpsFixType::GPS_FIX_TYPE_3D_FIX,
            lat: 473977420,
            lon: 85455940,
            alt: 496000,
            satellites_visible: 12,
            eph: 80,
            epv: 120,
            ..Default::default()
        }),
        MavMessage::ATTITUDE(mav::ATTITUDE_DATA {
            time_boot_ms: 1000,
            roll: 0.05,
            pitch: -0.02,
            yaw: 1.5,
            ..Default::default()
        }),
        MavMessage::GLOBAL_POSITION_INT(mav::GLOBAL_POSITION_INT_DATA {
            time_boot_ms: 1000,
            lat: 473977500,
            lon: 85456000,
            alt: 496000,
            relative_alt: 8000,
            vx: 120,
            vy: -40,
            vz: 0,
            hdg: 9000,
        }),
        MavMessage::LOCAL_POSITION_NED(mav::LOCAL_POSITION_NED_DATA {
            time_boot_ms: 1000,
            x: 1.0,
            y: 2.0,
            z: -8.0,
            ..Default::default()
        }),
        MavMessage::SYS_STATUS(mav::SYS_STATUS_DATA {
            voltage_battery: 15800,
            battery_remaining: 76,
            ..Default::default()
        }),
        MavMessage::COMMAND_ACK(mav::COMMAND_ACK_DATA {
            command: mav::MavCmd::MAV_CMD_NAV_TAKEOFF,
            result: mav::MavResult::MAV_RESULT_ACCEPTED,
        }),
    ]
}

fn mavlink() {
    let msgs = autopilot_messages();
    let mut stream = Vec::new();
    for (k, m) in msgs.iter().enumerate() {
        let h = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: k as u8,
        };
        mavlink::write_versioned_msg(&mut stream, MavlinkVersion::V2, h, m).unwrap();
    }
    put("mavlink_frames", "autopilot_v2", &stream);
    let mut v1 = Vec::new();
    for m in &msgs[..3] {
        mavlink::write_versioned_msg(&mut v1, MavlinkVersion::V1, MavHeader::default(), m).unwrap();
    }
    put("mavlink_frames", "autopilot_v1", &v1);
    // The structured target: selector byte (index into its id table), length, payload.
    const HANDLED: [u32; 10] = [0, 1, 24, 30, 32, 33, 49, 77, 147, 253];
    let mut structured = Vec::new();
    for m in &msgs {
        let id = m.message_id();
        let sel = HANDLED.iter().position(|&h| h == id).unwrap() as u8;
        let mut payload = [0u8; 255];
        let n = m.ser(MavlinkVersion::V2, &mut payload);
        structured.push(sel);
        structured.push(n as u8);
        structured.extend_from_slice(&payload[..n]);
    }
    put("mavlink_messages", "autopilot_sequence", &structured);
}

fn recordings() {
    let dir = tempfile_dir();
    let path = dir.join("seed_mav1.mcap");
    let rec = Recorder::start(&path, &RecorderOptions::default(), None).unwrap();
    let t0 = Timestamp::from_secs_f64(1_700_000_000.0);
    for k in 0..20 {
        rec.record_vehicle_state(&fixtures::vehicle_state(
            MavId(1),
            t0.plus_secs(k as f64 * 0.1),
            [1.0, 2.0, 8.0],
            Quat::IDENTITY,
        ));
    }
    rec.stop().unwrap();
    let finished = std::fs::read(&path).unwrap();
    put("mcap_read", "finished", &finished);
    // A killed recorder's file: everything before the summary plus the provisional trailer.
    let mut data_end = 8;
    while finished[data_end] != 0x0f {
        data_end += 9 + u64::from_le_bytes(finished[data_end + 1..data_end + 9].try_into().unwrap()) as usize;
    }
    let mut killed = finished[..data_end].to_vec();
    killed.extend_from_slice(&aircap_companion::recording::commit_file::provisional_trailer());
    put("mcap_read", "killed", &killed);
    put("mcap_read", "torn", &finished[..data_end / 2]);
    std::fs::remove_dir_all(&dir).unwrap();
}

fn tempfile_dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("aircap-seed-corpus-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn texts() {
    for f in std::fs::read_dir(root().join("companion/config")).unwrap() {
        let p = f.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            put(
                "companion_config",
                p.file_name().unwrap().to_str().unwrap(),
                &std::fs::read(&p).unwrap(),
            );
        }
    }
    let det = root().join("models/cache/detectors");
    for f in
        std::fs::read_dir(&det).unwrap_or_else(|e| panic!("{}: {e} (run scripts/prepare-models.sh)", det.display()))
    {
        let p = f.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            put(
                "model_description",
                p.file_name().unwrap().to_str().unwrap(),
                &std::fs::read(&p).unwrap(),
            );
        }
    }
}

fn main() {
    wire();
    mavlink();
    recordings();
    texts();
    println!("seed corpora written under {}", root().join("fuzz/corpus").display());
}
