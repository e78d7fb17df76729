//! MAVLink 2 signing on the companion↔autopilot link, real UDP on loopback: the companion's
//! `AutopilotLink` with `[autopilot.signing]` against an autopilot side that verifies with the
//! hil's verifier (`aircap_hil::mavlink::signing`). The link works (signed heartbeats in,
//! signed COMMAND_LONG out, signed ACK back); an unsigned and a wrongly signed COMMAND_LONG
//! injected from another socket are ignored by the autopilot side and counted.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use aircap_companion::autopilot::link::AutopilotLink;
use aircap_companion::autopilot::mav::{
    self, MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavState, MavType,
};
use aircap_companion::config::AutopilotConfig;
use aircap_companion::mavlink_signing::MavlinkSigningConfig;
use aircap_hil::mavlink::signing::{LinkSigning, SigningCounters};
use aircap_protocol::MavId;
use aircap_protocol::geodesy::{FleetOrigin, Geodetic};
use mavlink::{AsyncMavConnection, MAVLinkMessageRaw, MAVLinkV2MessageRaw, MavHeader};

const KEY: [u8; 32] = [0x5a; 32];
/// A marker in param7 of the injected commands, so we can tell them from the companion's.
const INJECTED: f32 = 4242.0;

fn ap_header() -> MavHeader {
    MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    }
}

#[derive(Default)]
struct Autopilot {
    counters: SigningCounters,
    commands: Vec<mav::COMMAND_LONG_DATA>,
}

async fn autopilot(port: u16, state: Arc<Mutex<Autopilot>>) {
    let conn = mavlink::connect_async::<MavMessage>(&format!("udpin:127.0.0.1:{port}"))
        .await
        .unwrap();
    let conn = Arc::new(conn);
    let signing = Arc::new(Mutex::new(LinkSigning::new(KEY, 0)));
    {
        let (conn, signing) = (conn.clone(), signing.clone());
        tokio::spawn(async move {
            let hb = MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
                custom_mode: 4,
                mavtype: MavType::MAV_TYPE_QUADROTOR,
                autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                system_status: MavState::MAV_STATE_STANDBY,
                mavlink_version: 3,
            });
            loop {
                let raw = signing.lock().unwrap().sign(ap_header(), &hb);
                let _ = conn.send_raw(&raw).await;
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        });
    }
    loop {
        let Ok(raw) = conn.recv_raw().await else { continue };
        let accepted = {
            let mut s = signing.lock().unwrap();
            let r = s.accept(&raw);
            state.lock().unwrap().counters = s.counters;
            r
        };
        if let Some((_, MavMessage::COMMAND_LONG(c))) = accepted {
            state.lock().unwrap().commands.push(c.clone());
            let ack = MavMessage::COMMAND_ACK(mav::COMMAND_ACK_DATA {
                command: c.command,
                result: MavResult::MAV_RESULT_ACCEPTED,
            });
            let raw = signing.lock().unwrap().sign(ap_header(), &ack);
            let _ = conn.send_raw(&raw).await;
        }
    }
}

fn injected(signing: Option<&LinkSigning>) -> Vec<u8> {
    let msg = MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
        target_system: 1,
        target_component: 1,
        command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        param1: 1.0,
        param7: INJECTED,
        ..Default::default()
    });
    let header = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    let raw = match signing {
        Some(s) => s.sign(header, &msg),
        None => {
            let mut r = MAVLinkV2MessageRaw::new();
            r.serialize_message(header, &msg);
            MAVLinkMessageRaw::V2(r)
        }
    };
    match raw {
        MAVLinkMessageRaw::V2(r) => r.raw_bytes().to_vec(),
        MAVLinkMessageRaw::V1(r) => r.raw_bytes().to_vec(),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn signed_link_works_and_unsigned_or_forged_commands_are_ignored_and_counted() {
    let dir = tempfile::tempdir().unwrap();
    let key_file = dir.path().join("mavlink.key");
    {
        use std::io::Write;
        use std::os::unix::fs::OpenOptionsExt;
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o600)
            .open(&key_file)
            .unwrap();
        writeln!(f, "{}", KEY.iter().map(|b| format!("{b:02x}")).collect::<String>()).unwrap();
    }
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let state = Arc::new(Mutex::new(Autopilot::default()));
    tokio::spawn(autopilot(port, state.clone()));

    let cfg = AutopilotConfig {
        endpoint: format!("udpout:127.0.0.1:{port}"),
        system_id: 1,
        autopilot_component_id: 1,
        component_id: 191,
        heartbeat_timeout_s: 1.0,
        command_timeout_s: 0.5,
        command_attempts: 3,
        arm_timeout_s: 5.0,
        arm_retry_interval_s: 0.2,
        setpoint_rate_hz: 20.0,
        position_rate_hz: 100.0,
        status_rate_hz: 5.0,
        signing: Some(MavlinkSigningConfig {
            key_file,
            link_id: 1,
            require_signed: true,
            timestamp_file: dir.path().join("mavlink-timestamp"),
            send_setup_signing: false,
        }),
    };
    let origin = FleetOrigin::new(Geodetic::new(47.4, 8.5, 488.0));
    let (link, _tasks) = AutopilotLink::start(cfg, MavId(1), origin).unwrap();
    for _ in 0..100 {
        if link.is_up() {
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert!(link.is_up(), "the companion accepts the autopilot's signed heartbeats");
    link.arm()
        .await
        .expect("a signed COMMAND_LONG is accepted and its signed ACK understood");
    {
        let s = state.lock().unwrap();
        assert!(s.counters.accepted > 0);
        assert_eq!(
            s.counters.unsigned, 0,
            "the companion signs everything: {:?}",
            s.counters
        );
        assert_eq!(s.counters.bad_signature, 0);
        assert!(
            s.commands
                .iter()
                .any(|c| c.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM)
        );
    }
    assert!(
        std::fs::read_to_string(dir.path().join("mavlink-timestamp"))
            .unwrap()
            .trim()
            .parse::<u64>()
            .unwrap()
            > 0,
        "the signing timestamp is persisted"
    );

    // Injection from another socket: unsigned, and signed with the wrong key.
    let before = state.lock().unwrap().counters;
    let attacker = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let wrong = LinkSigning::new([0x11; 32], 7);
    attacker.send_to(&injected(None), ("127.0.0.1", port)).await.unwrap();
    attacker
        .send_to(&injected(Some(&wrong)), ("127.0.0.1", port))
        .await
        .unwrap();
    for _ in 0..50 {
        let c = state.lock().unwrap().counters;
        if c.unsigned > before.unsigned && c.bad_signature > before.bad_signature {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let s = state.lock().unwrap();
    assert_eq!(s.counters.unsigned, before.unsigned + 1, "{:?}", s.counters);
    assert_eq!(s.counters.bad_signature, before.bad_signature + 1, "{:?}", s.counters);
    assert!(
        !s.commands.iter().any(|c| c.param7 == INJECTED),
        "an injected COMMAND_LONG was acted on"
    );
}

/// M5 (flight review): a MAVLink-signing set-up error (here: the clock is behind the
/// persisted signing timestamp, as after a clock step back) does not end the link for good:
/// it is reported (`setup_error`, the daemon's Critical `autopilot.link_setup` alert) and
/// retried with back-off; once the cause is gone the link comes up. Before: `supervise()`
/// returned and the companion never talked to its autopilot again.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_signing_setup_error_is_reported_and_retried_until_it_clears() {
    let dir = tempfile::tempdir().unwrap();
    let key_file = dir.path().join("mavlink.key");
    {
        use std::io::Write;
        use std::os::unix::fs::OpenOptionsExt;
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o600)
            .open(&key_file)
            .unwrap();
        writeln!(f, "{}", KEY.iter().map(|b| format!("{b:02x}")).collect::<String>()).unwrap();
    }
    let ts_file = dir.path().join("mavlink-timestamp");
    // Far ahead of the wall clock (10 µs ticks): the clock looks stepped back.
    std::fs::write(&ts_file, "100000000000000000\n").unwrap();
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let state = Arc::new(Mutex::new(Autopilot::default()));
    tokio::spawn(autopilot(port, state.clone()));
    let cfg = AutopilotConfig {
        endpoint: format!("udpout:127.0.0.1:{port}"),
        system_id: 1,
        autopilot_component_id: 1,
        component_id: 191,
        heartbeat_timeout_s: 1.0,
        command_timeout_s: 0.5,
        command_attempts: 3,
        arm_timeout_s: 5.0,
        arm_retry_interval_s: 0.2,
        setpoint_rate_hz: 20.0,
        position_rate_hz: 100.0,
        status_rate_hz: 5.0,
        signing: Some(MavlinkSigningConfig {
            key_file,
            link_id: 1,
            require_signed: true,
            timestamp_file: ts_file.clone(),
            send_setup_signing: false,
        }),
    };
    let origin = FleetOrigin::new(Geodetic::new(47.4, 8.5, 488.0));
    let (link, _tasks) = AutopilotLink::start(cfg, MavId(1), origin).unwrap();
    let mut reported = None;
    for _ in 0..50 {
        reported = link.setup_error();
        if reported.is_some() {
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let reported = reported.expect("the set-up error is reported");
    assert!(reported.contains("clock is behind"), "{reported}");
    tokio::time::sleep(Duration::from_millis(1500)).await;
    assert!(!link.is_up(), "no link while signing cannot be set up");
    // The cause goes (the operator fixed the clock / the file): the link comes up by itself.
    std::fs::write(&ts_file, "0\n").unwrap();
    for _ in 0..200 {
        if link.is_up() {
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert!(link.is_up(), "the link set-up was retried after the error cleared");
    assert_eq!(link.setup_error(), None);
}
