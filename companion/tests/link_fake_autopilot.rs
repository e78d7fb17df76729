//! The autopilot link against a tiny in-test ArduPilot-like peer over loopback UDP, built
//! with the `mavlink` crate: stream requests, fleet-frame state from GLOBAL_POSITION_INT
//! (not LOCAL_POSITION_NED), arming retries, ACK timeouts and refusals, setpoints in the
//! vehicle's local frame, malformed frames, heartbeat loss and reconnect.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use aircap_companion::autopilot::command::{Command, CommandError};
use aircap_companion::autopilot::link::AutopilotLink;
use aircap_companion::autopilot::mav::{
    self, MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavState, MavType,
};
use aircap_companion::config::AutopilotConfig;
use aircap_companion::safety::Setpoint;
use aircap_protocol::geodesy::{FleetOrigin, Geodetic};
use aircap_protocol::{AutopilotFamily, MavId};
use mavlink::{MavHeader, MavlinkReader};
use nalgebra::Vector3;
use tokio::net::UdpSocket;

#[derive(Default)]
struct Seen {
    intervals_us: HashMap<u32, f32>,
    commands: Vec<(MavCmd, u8)>,
    setpoints: Vec<mav::SET_POSITION_TARGET_LOCAL_NED_DATA>,
    companion_heartbeats: u32,
    arm_refusals_left: u32,
    heartbeats_on: bool,
}

const ORIGIN: (f64, f64, f64) = (47.397742, 8.545594, 488.0);
/// The vehicle, fleet ENU.
const VEHICLE_ENU: [f64; 3] = [10.0, 20.0, 5.0];
/// The vehicle's own EKF origin, fleet ENU (differs from the fleet origin).
const EKF_ORIGIN_ENU: [f64; 3] = [4.0, 3.0, 0.0];

fn encode(msg: &MavMessage) -> Vec<u8> {
    let mut buf = Vec::new();
    mavlink::write_v2_msg(
        &mut buf,
        MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 0,
        },
        msg,
    )
    .unwrap();
    buf
}

/// CRC-16/MCRF4XX as MAVLink uses it.
fn crc_x25(bytes: &[u8]) -> u16 {
    let mut crc: u16 = 0xFFFF;
    for &b in bytes {
        let mut tmp = b ^ (crc & 0xff) as u8;
        tmp ^= tmp << 4;
        crc = (crc >> 8) ^ ((tmp as u16) << 8) ^ ((tmp as u16) << 3) ^ ((tmp as u16) >> 4);
    }
    crc
}

fn undecodable_heartbeat() -> Vec<u8> {
    let hb = MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
        mavlink_version: 3,
        ..Default::default()
    });
    let mut f = encode(&hb);
    let n = f.len();
    f[10 + 4] = 250; // MAV_TYPE 250 does not exist
    let mut body = f[1..n - 2].to_vec();
    body.push(50); // HEARTBEAT's CRC_EXTRA
    let crc = crc_x25(&body);
    f[n - 2..].copy_from_slice(&crc.to_le_bytes());
    f
}

async fn fake_autopilot(sock: Arc<UdpSocket>, seen: Arc<Mutex<Seen>>) {
    let origin = FleetOrigin::new(Geodetic::new(ORIGIN.0, ORIGIN.1, ORIGIN.2));
    let peer: Arc<Mutex<Option<std::net::SocketAddr>>> = Arc::new(Mutex::new(None));
    // Sender: heartbeat at 10 Hz, positions at 50 Hz once requested.
    {
        let (sock, seen, peer) = (sock.clone(), seen.clone(), peer.clone());
        tokio::spawn(async move {
            let g = origin.enu_to_geodetic(&Vector3::from(VEHICLE_ENU));
            let mut t_ms = 0u32;
            let mut tick = tokio::time::interval(Duration::from_millis(20));
            loop {
                tick.tick().await;
                t_ms += 20;
                let Some(to) = *peer.lock().unwrap() else { continue };
                let (hb_on, streaming) = {
                    let s = seen.lock().unwrap();
                    (s.heartbeats_on, s.intervals_us.contains_key(&33))
                };
                let mut out = Vec::new();
                if hb_on && t_ms.is_multiple_of(100) {
                    out.push(MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
                        custom_mode: 4,
                        mavtype: MavType::MAV_TYPE_QUADROTOR,
                        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                        system_status: MavState::MAV_STATE_STANDBY,
                        mavlink_version: 3,
                    }));
                }
                if hb_on && streaming {
                    out.push(MavMessage::GLOBAL_POSITION_INT(mav::GLOBAL_POSITION_INT_DATA {
                        time_boot_ms: t_ms,
                        lat: (g.lat_deg * 1e7).round() as i32,
                        lon: (g.lon_deg * 1e7).round() as i32,
                        alt: (g.alt_m * 1e3).round() as i32,
                        relative_alt: 5000,
                        vx: 100,
                        vy: -50,
                        vz: 0,
                        hdg: 9000,
                    }));
                    // Local NED from the vehicle's own EKF origin.
                    let rel = Vector3::from(VEHICLE_ENU) - Vector3::from(EKF_ORIGIN_ENU);
                    out.push(MavMessage::LOCAL_POSITION_NED(mav::LOCAL_POSITION_NED_DATA {
                        time_boot_ms: t_ms,
                        x: rel.y as f32,
                        y: rel.x as f32,
                        z: -rel.z as f32,
                        vx: 1.0,
                        vy: -0.5,
                        vz: 0.0,
                    }));
                    out.push(MavMessage::ATTITUDE(mav::ATTITUDE_DATA {
                        time_boot_ms: t_ms,
                        yaw: 1.0,
                        ..Default::default()
                    }));
                }
                for m in out {
                    let _ = sock.send_to(&encode(&m), to).await;
                }
                if t_ms.is_multiple_of(500) {
                    // Bad-CRC bytes (the mavlink crate skips these itself) and a well-framed
                    // HEARTBEAT whose MAV_TYPE is out of range (undecodable: must be counted).
                    let _ = sock
                        .send_to(
                            &[0xFD, 9, 0, 0, 0, 1, 1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 0xAA, 0xBB],
                            to,
                        )
                        .await;
                    let _ = sock.send_to(&undecodable_heartbeat(), to).await;
                }
            }
        });
    }
    let mut buf = vec![0u8; 4096];
    loop {
        let Ok((n, from)) = sock.recv_from(&mut buf).await else {
            return;
        };
        *peer.lock().unwrap() = Some(from);
        let mut r = MavlinkReader::new(&buf[..n]);
        while let Ok((_h, msg)) = r.read_any_message::<MavMessage>() {
            let reply = {
                let mut s = seen.lock().unwrap();
                match msg {
                    MavMessage::HEARTBEAT(h) if h.mavtype == MavType::MAV_TYPE_ONBOARD_CONTROLLER => {
                        s.companion_heartbeats += 1;
                        None
                    }
                    MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) => {
                        s.setpoints.push(sp);
                        None
                    }
                    MavMessage::COMMAND_LONG(c) => {
                        s.commands.push((c.command, c.confirmation));
                        let result = match c.command {
                            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                                s.intervals_us.insert(c.param1 as u32, c.param2);
                                Some(MavResult::MAV_RESULT_ACCEPTED)
                            }
                            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM if s.arm_refusals_left > 0 => {
                                s.arm_refusals_left -= 1;
                                Some(MavResult::MAV_RESULT_FAILED) // "PreArm: GPS not ready"
                            }
                            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => Some(MavResult::MAV_RESULT_ACCEPTED),
                            MavCmd::MAV_CMD_NAV_TAKEOFF => Some(MavResult::MAV_RESULT_DENIED),
                            MavCmd::MAV_CMD_NAV_LAND => None, // silently ignored
                            _ => Some(MavResult::MAV_RESULT_UNSUPPORTED),
                        };
                        result.map(|result| {
                            MavMessage::COMMAND_ACK(mav::COMMAND_ACK_DATA {
                                command: c.command,
                                result,
                            })
                        })
                    }
                    _ => None,
                }
            };
            if let Some(m) = reply {
                let _ = sock.send_to(&encode(&m), from).await;
            }
        }
    }
}

async fn wait_for(what: &str, mut f: impl FnMut() -> bool) {
    // A liveness bound, not a speed assertion: generous for a loaded 2-core machine.
    for _ in 0..400 {
        if f() {
            return;
        }
        tokio::time::sleep(Duration::from_millis(25)).await;
    }
    panic!("timed out waiting for {what}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn link_against_a_fake_ardupilot() {
    let sock = Arc::new(UdpSocket::bind("127.0.0.1:0").await.unwrap());
    let port = sock.local_addr().unwrap().port();
    let seen = Arc::new(Mutex::new(Seen {
        arm_refusals_left: 2,
        heartbeats_on: true,
        ..Default::default()
    }));
    tokio::spawn(fake_autopilot(sock, seen.clone()));

    let cfg = AutopilotConfig {
        endpoint: format!("udpout:127.0.0.1:{port}"),
        system_id: 1,
        autopilot_component_id: 1,
        component_id: 191,
        heartbeat_timeout_s: 0.6,
        command_timeout_s: 0.3,
        command_attempts: 3,
        arm_timeout_s: 10.0,
        arm_retry_interval_s: 0.1,
        setpoint_rate_hz: 20.0,
        position_rate_hz: 100.0,
        status_rate_hz: 5.0,
        signing: None,
    };
    let origin = FleetOrigin::new(Geodetic::new(ORIGIN.0, ORIGIN.1, ORIGIN.2));
    let (link, _tasks) = AutopilotLink::start(cfg, MavId(1), origin).unwrap();

    wait_for("link up", || link.is_up()).await;
    assert_eq!(link.family(), Some(AutopilotFamily::ArduPilot));
    wait_for("stream requests", || seen.lock().unwrap().intervals_us.len() >= 6).await;
    {
        let s = seen.lock().unwrap();
        assert_eq!(
            s.intervals_us.get(&33),
            Some(&10_000.0),
            "GLOBAL_POSITION_INT at 100 Hz"
        );
        assert_eq!(s.intervals_us.get(&30), Some(&10_000.0), "ATTITUDE at 100 Hz");
        assert_eq!(s.intervals_us.get(&24), Some(&200_000.0), "GPS_RAW_INT at 5 Hz");
    }
    let mut state = link.state();
    wait_for("a vehicle state", || state.borrow_and_update().is_some()).await;
    let s = state.borrow().clone().unwrap();
    for (got, want) in s.position_enu_m.iter().zip(VEHICLE_ENU) {
        assert!((got - want).abs() < 0.05, "fleet-frame position {:?}", s.position_enu_m);
    }
    assert!(
        (s.velocity_enu_mps[0] - -0.5).abs() < 1e-9 && (s.velocity_enu_mps[1] - 1.0).abs() < 1e-9,
        "NED cm/s → ENU m/s"
    );
    assert!(s.autopilot.mode == aircap_protocol::FlightMode::Guided);

    // Arming refused twice (GPS) then accepted: retried, succeeds.
    link.arm().await.unwrap();
    let arms = seen
        .lock()
        .unwrap()
        .commands
        .iter()
        .filter(|c| c.0 == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM)
        .count();
    assert_eq!(arms, 3);

    // A refusal carries the MAV_RESULT; silence exhausts the bounded retries.
    let e = link.command(Command::Takeoff { altitude_m: 8.0 }).await.unwrap_err();
    assert_eq!(
        e,
        CommandError::Refused {
            command: MavCmd::MAV_CMD_NAV_TAKEOFF,
            result: MavResult::MAV_RESULT_DENIED,
            after_retry: false,
        }
    );
    let e = link.command(Command::Land).await.unwrap_err();
    assert_eq!(
        e,
        CommandError::NoAck {
            command: MavCmd::MAV_CMD_NAV_LAND,
            attempts: 3
        }
    );
    let lands: Vec<u8> = seen
        .lock()
        .unwrap()
        .commands
        .iter()
        .filter(|c| c.0 == MavCmd::MAV_CMD_NAV_LAND)
        .map(|c| c.1)
        .collect();
    assert_eq!(lands, vec![0, 1, 2], "confirmation counts the retries");

    // Setpoints: fleet ENU → the vehicle's local NED (its EKF origin is elsewhere).
    link.set_setpoint(Some(Setpoint {
        position_enu_m: [1.0, 2.0, 8.0],
        velocity_enu_mps: [0.5, 0.0, 0.0],
        yaw_ned_rad: 0.7,
    }));
    wait_for("setpoints", || seen.lock().unwrap().setpoints.len() >= 5).await;
    {
        let s = seen.lock().unwrap();
        let sp = s.setpoints.last().unwrap();
        assert!(
            (sp.x - (2.0 - 3.0)).abs() < 0.05 && (sp.y - (1.0 - 4.0)).abs() < 0.05 && (sp.z - -8.0).abs() < 0.05,
            "{sp:?}"
        );
        assert!((sp.vx - 0.0).abs() < 1e-6 && (sp.vy - 0.5).abs() < 1e-6);
        assert!((sp.yaw - 0.7).abs() < 1e-6);
        assert_eq!(sp.type_mask.bits(), 0x09C0);
        assert_eq!(sp.coordinate_frame, mav::MavFrame::MAV_FRAME_LOCAL_NED);
        assert!(
            s.companion_heartbeats >= 1,
            "we announce ourselves as an onboard controller"
        );
    }
    link.set_setpoint(None);

    // Malformed frames were counted, and the link stayed up.
    wait_for("malformed frames counted", || link.mavlink_errors() > 0).await;
    assert!(link.is_up());

    // Heartbeat loss → link down; heartbeats back → reconnected, streams requested again.
    let requests_before = seen.lock().unwrap().commands.len();
    seen.lock().unwrap().heartbeats_on = false;
    wait_for("link down", || !link.is_up()).await;
    seen.lock().unwrap().heartbeats_on = true;
    wait_for("link back", || link.is_up()).await;
    wait_for("streams re-requested", || {
        seen.lock().unwrap().commands.len() >= requests_before + 6
    })
    .await;
    let stats = link.setpoint_stats();
    println!(
        "setpoints sent: {} (intervals recorded {})",
        stats.sent,
        stats.intervals_s.len()
    );
}
