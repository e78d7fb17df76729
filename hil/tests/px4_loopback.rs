//! PX4 conformance of the `aircap-hil` binary over real MAVLink on UDP loopback: a scenario
//! whose MAVs have `autopilot = "px4"`, driven by a client speaking MAVLink with the `mavlink`
//! crate, the way MAVSDK drives PX4: PX4 heartbeat and default streams unasked, OFFBOARD
//! refused without setpoints, arm in Hold, NAV_TAKEOFF with an AMSL altitude, pre-stream then
//! OFFBOARD, the offboard-loss failsafe (Hold) when the stream stops, LAND and auto-disarm.

use std::net::UdpSocket;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega as ap;
use mavlink::{MavConnection, MavHeader};

const MAIN_AUTO: u32 = 4;
const MAIN_OFFBOARD: u32 = 6;
const SUB_LOITER: u32 = 3;
const SUB_LAND: u32 = 6;

fn mode(main: u32, sub: u32) -> u32 {
    (main << 16) | (sub << 24)
}

fn free_udp_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .map(|a| a.port())
        .expect("a free UDP port on 127.0.0.1")
}

struct Guard(Child);

impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

type Conn = mavlink::Connection<ap::MavMessage>;

struct Client {
    conn: Conn,
    seq: u8,
    last_heartbeat: Option<ap::HEARTBEAT_DATA>,
    last_global: Option<ap::GLOBAL_POSITION_INT_DATA>,
    home_alt_mm: Option<i32>,
    texts: Vec<String>,
}

impl Client {
    fn send(&mut self, msg: &ap::MavMessage) {
        self.seq = self.seq.wrapping_add(1);
        let header = MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: self.seq,
        };
        self.conn.send(&header, msg).expect("MAVLink send on loopback");
    }

    /// Receives one message (the hil streams at 50 Hz, so this returns quickly), noting state.
    fn recv(&mut self) -> ap::MavMessage {
        let (_, m) = self.conn.recv().expect("MAVLink receive on loopback");
        match &m {
            ap::MavMessage::HEARTBEAT(h) => self.last_heartbeat = Some(h.clone()),
            ap::MavMessage::GLOBAL_POSITION_INT(g) => self.last_global = Some(g.clone()),
            ap::MavMessage::HOME_POSITION(h) => self.home_alt_mm = Some(h.altitude),
            ap::MavMessage::STATUSTEXT(t) => {
                self.texts.push(t.text.to_str().unwrap_or("").to_string());
            }
            _ => {}
        }
        m
    }

    /// Receives until `pred` holds for the client's state, or fails after `timeout`.
    fn until(&mut self, what: &str, timeout: Duration, mut pred: impl FnMut(&Client) -> bool) {
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            self.recv();
            if pred(self) {
                return;
            }
        }
        panic!(
            "timed out waiting for {what}; last heartbeat {:?}, texts {:?}",
            self.last_heartbeat, self.texts
        );
    }

    fn command(&mut self, command: ap::MavCmd, p: [f32; 7]) -> ap::MavResult {
        let msg = ap::MavMessage::COMMAND_LONG(ap::COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command,
            target_system: 1,
            target_component: 1,
            confirmation: 0,
        });
        self.send(&msg);
        let end = Instant::now() + Duration::from_secs(5);
        while Instant::now() < end {
            if let ap::MavMessage::COMMAND_ACK(a) = self.recv()
                && a.command == command
            {
                return a.result;
            }
        }
        panic!("no COMMAND_ACK for {command:?}");
    }

    fn set_mode(&mut self, main: u32, sub: u32) -> ap::MavResult {
        let custom = ap::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32;
        self.command(
            ap::MavCmd::MAV_CMD_DO_SET_MODE,
            [custom, main as f32, sub as f32, 0.0, 0.0, 0.0, 0.0],
        )
    }

    fn setpoint_up(&mut self, alt_m: f32) {
        // Position only (velocity, acceleration, yaw, yaw rate ignored), local NED.
        let mask = ap::PositionTargetTypemask::from_bits_truncate(0b1101_1111_1000);
        self.send(&ap::MavMessage::SET_POSITION_TARGET_LOCAL_NED(
            ap::SET_POSITION_TARGET_LOCAL_NED_DATA {
                time_boot_ms: 0,
                x: 0.0,
                y: 0.0,
                z: -alt_m,
                vx: 0.0,
                vy: 0.0,
                vz: 0.0,
                afx: 0.0,
                afy: 0.0,
                afz: 0.0,
                yaw: 0.0,
                yaw_rate: 0.0,
                type_mask: mask,
                target_system: 1,
                target_component: 1,
                coordinate_frame: ap::MavFrame::MAV_FRAME_LOCAL_NED,
            },
        ));
    }

    /// Streams setpoints at ~20 Hz (wall) for `wall`, receiving in between.
    fn stream_for(&mut self, alt_m: f32, wall: Duration) {
        let end = Instant::now() + wall;
        let mut next = Instant::now();
        while Instant::now() < end {
            if Instant::now() >= next {
                self.setpoint_up(alt_m);
                next += Duration::from_millis(50);
            }
            self.recv();
        }
    }

    fn custom_mode(&self) -> Option<u32> {
        self.last_heartbeat.as_ref().map(|h| h.custom_mode)
    }

    fn relative_alt_m(&self) -> f64 {
        self.last_global
            .as_ref()
            .map_or(f64::NAN, |g| g.relative_alt as f64 / 1000.0)
    }
}

#[test]
fn px4_over_udp_takeoff_offboard_loss_failsafe_land() {
    let dir = tempfile::tempdir().unwrap();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let scenario = std::fs::read_to_string(root.join("scenarios/default.toml")).unwrap();
    // Every MAV a PX4 (a key added to each [[mav]] table).
    let px4 = scenario.replace("[[mav]]\n", "[[mav]]\nautopilot = \"px4\"\n");
    assert_eq!(
        px4.matches("autopilot = \"px4\"").count(),
        3,
        "three MAVs in the default scenario"
    );
    let path = dir.path().join("px4.toml");
    std::fs::write(&path, px4).unwrap();
    let ports = [free_udp_port(), free_udp_port(), free_udp_port()];
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_aircap-hil"));
    cmd.current_dir(root.parent().unwrap())
        .arg("--scenario")
        .arg(&path)
        .args([
            "--speed",
            "2",
            "--no-zenoh",
            "--gps-fix-after-s",
            "2",
            "--duration",
            "400",
        ])
        .args(["--mavlink", &format!("1=udpin:127.0.0.1:{}", ports[0])])
        .args(["--mavlink", &format!("2=udpin:127.0.0.1:{}", ports[1])])
        .args(["--mavlink", &format!("3=udpin:127.0.0.1:{}", ports[2])])
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    let _hil = Guard(cmd.spawn().expect("starting aircap-hil"));
    std::thread::sleep(Duration::from_millis(500));
    let conn = mavlink::connect::<ap::MavMessage>(&format!("udpout:127.0.0.1:{}", ports[0])).unwrap();
    let mut c = Client {
        conn,
        seq: 0,
        last_heartbeat: None,
        last_global: None,
        home_alt_mm: None,
        texts: vec![],
    };
    // Our heartbeat tells the udpin endpoint where we are.
    c.send(&ap::MavMessage::HEARTBEAT(ap::HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: ap::MavType::MAV_TYPE_GCS,
        autopilot: ap::MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: ap::MavModeFlag::empty(),
        system_status: ap::MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    }));
    let t = Duration::from_secs(20);
    c.until("a PX4 heartbeat", t, |c| {
        c.last_heartbeat
            .as_ref()
            .is_some_and(|h| h.autopilot == ap::MavAutopilot::MAV_AUTOPILOT_PX4)
    });
    // PX4 streams position unasked (no SET_MESSAGE_INTERVAL sent).
    c.until("GLOBAL_POSITION_INT without asking", t, |c| c.last_global.is_some());
    c.until("HOME_POSITION", t, |c| c.home_alt_mm.is_some());

    assert_eq!(
        c.set_mode(MAIN_OFFBOARD, 0),
        ap::MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
        "OFFBOARD without setpoints"
    );
    assert_eq!(c.set_mode(MAIN_AUTO, SUB_LOITER), ap::MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(
        c.command(
            ap::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        ),
        ap::MavResult::MAV_RESULT_ACCEPTED
    );
    // HOME_POSITION is re-sent (0.5 Hz); its altitude after arming is the takeoff reference.
    let home_amsl_m = c.home_alt_mm.unwrap() as f32 / 1000.0;
    assert_eq!(
        c.command(
            ap::MavCmd::MAV_CMD_NAV_TAKEOFF,
            [0.0, 0.0, 0.0, f32::NAN, f32::NAN, f32::NAN, home_amsl_m + 6.0]
        ),
        ap::MavResult::MAV_RESULT_ACCEPTED
    );
    c.until("Hold after the takeoff", Duration::from_secs(30), |c| {
        c.custom_mode() == Some(mode(MAIN_AUTO, SUB_LOITER)) && (c.relative_alt_m() - 6.0).abs() < 0.7
    });
    // Pre-stream ≥ 1 s (sim) at ≥ 2 Hz, then OFFBOARD.
    c.stream_for(6.0, Duration::from_millis(900));
    assert_eq!(c.set_mode(MAIN_OFFBOARD, 0), ap::MavResult::MAV_RESULT_ACCEPTED);
    c.stream_for(10.0, Duration::from_secs(6));
    assert_eq!(c.custom_mode(), Some(mode(MAIN_OFFBOARD, 0)));
    assert!(
        (c.relative_alt_m() - 10.0).abs() < 1.0,
        "OFFBOARD setpoint flown: {} m",
        c.relative_alt_m()
    );
    // The stream stops: the offboard-loss failsafe switches to Hold (1 s sim = 0.5 s wall).
    c.until("the offboard-loss failsafe", Duration::from_secs(5), |c| {
        c.custom_mode() == Some(mode(MAIN_AUTO, SUB_LOITER))
    });
    assert!(
        c.texts.iter().any(|t| t.contains("offboard signal lost")),
        "texts {:?}",
        c.texts
    );
    assert_eq!(
        c.command(ap::MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]),
        ap::MavResult::MAV_RESULT_ACCEPTED
    );
    c.until("AUTO_LAND", t, |c| c.custom_mode() == Some(mode(MAIN_AUTO, SUB_LAND)));
    c.until("landed and disarmed", Duration::from_secs(40), |c| {
        c.last_heartbeat
            .as_ref()
            .is_some_and(|h| !h.base_mode.contains(ap::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED))
    });
}
