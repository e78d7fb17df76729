//! The autopilot link's command and identity rules against a small fake autopilot over
//! loopback UDP (real MAVLink 2 frames, the `mavlink` crate on both sides; the fake can
//! behave in ways the hil autopilot does not: speak as another system id, delay an ACK,
//! refuse arming for ever, behave like PX4's OFFBOARD gate).
//! - binds only to the configured system/component id and reports a foreign autopilot;
//! - our HEARTBEAT uses the vehicle's system id and carries the mission's MAV_STATE;
//! - one command per MAVLink command id in flight (an ACK cannot answer the wrong request);
//! - a disarm stops an arming retry loop at once;
//! - PX4 OFFBOARD: the link never makes up a setpoint; with the caller's stream it switches;
//! - estimator flags (EKF_STATUS_REPORT) gate the position; the clock offset is estimated.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use aircap_companion::autopilot::command::{Command, CommandError};
use aircap_companion::autopilot::link::AutopilotLink;
use aircap_companion::autopilot::mav::{
    self, EkfStatusFlags, MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavState, MavType,
};
use aircap_companion::config::AutopilotConfig;
use aircap_companion::safety::Setpoint;
use aircap_protocol::geodesy::{FleetOrigin, Geodetic};
use aircap_protocol::{FlightMode, MavId};
use mavlink::{MavHeader, MavlinkReader};
use nalgebra::Vector3;
use tokio::net::UdpSocket;

const ORIGIN: (f64, f64, f64) = (47.397742, 8.545594, 488.0);

#[derive(Default)]
struct Fake {
    /// The system id the fake speaks as.
    sysid: u8,
    px4: bool,
    /// (command, param1, param2, when received)
    commands: Vec<(MavCmd, f32, f32, Instant)>,
    /// Setpoint receive times.
    setpoints: Vec<Instant>,
    /// Companion heartbeats: (header system id, component id, MAV_STATE).
    companion_heartbeats: Vec<(u8, u8, MavState)>,
    /// Refuse every arm with this.
    arm_refusal: Option<MavResult>,
    ekf_flags: Option<u16>,
    offboard: bool,
    boot: Option<Instant>,
    /// The HEARTBEAT says armed (whatever the commands did).
    armed_hb: bool,
    /// Commands never answered (no COMMAND_ACK).
    silent: Vec<MavCmd>,
    /// EXTENDED_SYS_STATE's landed state, sent once asked for (SET_MESSAGE_INTERVAL 245).
    landed: Option<mav::MavLandedState>,
    /// Requests for EXTENDED_SYS_STATE in the first this many seconds after boot are lost.
    lose_landed_requests_s: f64,
}

fn encode(sysid: u8, msg: &MavMessage) -> Vec<u8> {
    let mut buf = Vec::new();
    mavlink::write_v2_msg(
        &mut buf,
        MavHeader {
            system_id: sysid as u32,
            component_id: 1,
            sequence: 0,
        },
        msg,
    )
    .unwrap();
    buf
}

fn ack(c: MavCmd, r: MavResult) -> MavMessage {
    MavMessage::COMMAND_ACK(mav::COMMAND_ACK_DATA { command: c, result: r })
}

/// PX4 custom mode OFFBOARD (main 6) / AUTO.LOITER (main 4, sub 3).
fn px4_mode(offboard: bool) -> u32 {
    if offboard { 6 << 16 } else { (4 << 16) | (3 << 24) }
}

async fn fake_autopilot(sock: Arc<UdpSocket>, fake: Arc<Mutex<Fake>>) {
    let origin = FleetOrigin::new(Geodetic::new(ORIGIN.0, ORIGIN.1, ORIGIN.2));
    let peer: Arc<Mutex<Option<std::net::SocketAddr>>> = Arc::new(Mutex::new(None));
    fake.lock().unwrap().boot = Some(Instant::now());
    {
        let (sock, fake, peer) = (sock.clone(), fake.clone(), peer.clone());
        tokio::spawn(async move {
            let g = origin.enu_to_geodetic(&Vector3::new(1.0, 2.0, 5.0));
            let mut n = 0u32;
            let mut tick = tokio::time::interval(Duration::from_millis(20));
            loop {
                tick.tick().await;
                n += 1;
                let Some(to) = *peer.lock().unwrap() else { continue };
                let (sysid, px4, ekf, offboard, boot, armed_hb, landed) = {
                    let f = fake.lock().unwrap();
                    let lost_until = f.boot.map(|b| b + Duration::from_secs_f64(f.lose_landed_requests_s));
                    let asked = f.commands.iter().any(|c| {
                        c.0 == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL
                            && c.1 == 245.0
                            && lost_until.is_none_or(|until| c.3 > until)
                    });
                    (
                        f.sysid,
                        f.px4,
                        f.ekf_flags,
                        f.offboard,
                        f.boot.unwrap(),
                        f.armed_hb,
                        f.landed.filter(|_| asked),
                    )
                };
                let t_ms = boot.elapsed().as_millis() as u32;
                let mut out = vec![MavMessage::GLOBAL_POSITION_INT(mav::GLOBAL_POSITION_INT_DATA {
                    time_boot_ms: t_ms,
                    lat: (g.lat_deg * 1e7).round() as i32,
                    lon: (g.lon_deg * 1e7).round() as i32,
                    alt: (g.alt_m * 1e3).round() as i32,
                    relative_alt: 5000,
                    hdg: 0,
                    ..Default::default()
                })];
                out.push(MavMessage::LOCAL_POSITION_NED(mav::LOCAL_POSITION_NED_DATA {
                    time_boot_ms: t_ms,
                    x: 2.0,
                    y: 1.0,
                    z: -5.0,
                    ..Default::default()
                }));
                if n.is_multiple_of(5) {
                    out.push(MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
                        custom_mode: if px4 { px4_mode(offboard) } else { 4 },
                        mavtype: MavType::MAV_TYPE_QUADROTOR,
                        autopilot: if px4 {
                            MavAutopilot::MAV_AUTOPILOT_PX4
                        } else {
                            MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA
                        },
                        base_mode: if armed_hb {
                            MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
                        } else {
                            MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                        },
                        system_status: MavState::MAV_STATE_STANDBY,
                        mavlink_version: 3,
                    }));
                    if let Some(l) = landed {
                        out.push(MavMessage::EXTENDED_SYS_STATE(mav::EXTENDED_SYS_STATE_DATA {
                            vtol_state: mav::MavVtolState::MAV_VTOL_STATE_UNDEFINED,
                            landed_state: l,
                        }));
                    }
                    if let Some(flags) = ekf {
                        out.push(MavMessage::EKF_STATUS_REPORT(mav::EKF_STATUS_REPORT_DATA {
                            flags: EkfStatusFlags::from_bits_truncate(flags),
                            ..Default::default()
                        }));
                    }
                }
                for m in out {
                    let _ = sock.send_to(&encode(sysid, &m), to).await;
                }
            }
        });
    }
    let mut buf = vec![0u8; 4096];
    loop {
        let Ok((len, from)) = sock.recv_from(&mut buf).await else {
            return;
        };
        *peer.lock().unwrap() = Some(from);
        let mut r = MavlinkReader::new(&buf[..len]);
        while let Ok((h, msg)) = r.read_any_message::<MavMessage>() {
            let (sysid, replies, delayed) = {
                let mut f = fake.lock().unwrap();
                let sysid = f.sysid;
                let mut replies = Vec::new();
                let mut delayed = None;
                match msg {
                    MavMessage::HEARTBEAT(hb) if hb.mavtype == MavType::MAV_TYPE_ONBOARD_CONTROLLER => {
                        f.companion_heartbeats
                            .push((h.system_id as u8, h.component_id, hb.system_status));
                    }
                    MavMessage::SET_POSITION_TARGET_LOCAL_NED(_) => f.setpoints.push(Instant::now()),
                    MavMessage::TIMESYNC(t) if t.tc1 == 0 => {
                        let ns = f.boot.unwrap().elapsed().as_nanos() as i64;
                        replies.push(MavMessage::TIMESYNC(mav::TIMESYNC_DATA { tc1: ns, ts1: t.ts1 }));
                    }
                    MavMessage::COMMAND_LONG(c) => {
                        f.commands.push((c.command, c.param1, c.param2, Instant::now()));
                        match c.command {
                            cmd if f.silent.contains(&cmd) => {}
                            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM if c.param1 == 1.0 => {
                                replies.push(ack(c.command, f.arm_refusal.unwrap_or(MavResult::MAV_RESULT_ACCEPTED)));
                            }
                            MavCmd::MAV_CMD_DO_SET_MODE if f.px4 => {
                                // PX4: OFFBOARD only after ≥ 1 s of setpoints at ≥ 2 Hz.
                                let now = Instant::now();
                                let recent: Vec<_> = f
                                    .setpoints
                                    .iter()
                                    .filter(|t| now - **t <= Duration::from_millis(1000))
                                    .collect();
                                let ok = recent.len() >= 2
                                    && f.setpoints.iter().any(|t| now - *t >= Duration::from_millis(1000));
                                if ok {
                                    f.offboard = true;
                                }
                                replies.push(ack(
                                    c.command,
                                    if ok {
                                        MavResult::MAV_RESULT_ACCEPTED
                                    } else {
                                        MavResult::MAV_RESULT_TEMPORARILY_REJECTED
                                    },
                                ));
                            }
                            // ArduPilot: GUIDED (4) accepted after 300 ms, LOITER (5) denied at once.
                            MavCmd::MAV_CMD_DO_SET_MODE if c.param2 == 4.0 => {
                                delayed = Some(ack(c.command, MavResult::MAV_RESULT_ACCEPTED));
                            }
                            MavCmd::MAV_CMD_DO_SET_MODE => replies.push(ack(c.command, MavResult::MAV_RESULT_DENIED)),
                            _ => replies.push(ack(c.command, MavResult::MAV_RESULT_ACCEPTED)),
                        }
                    }
                    _ => {}
                }
                (sysid, replies, delayed)
            };
            for m in replies {
                let _ = sock.send_to(&encode(sysid, &m), from).await;
            }
            if let Some(m) = delayed {
                let sock = sock.clone();
                tokio::spawn(async move {
                    tokio::time::sleep(Duration::from_millis(300)).await;
                    let _ = sock.send_to(&encode(sysid, &m), from).await;
                });
            }
        }
    }
}

fn config(port: u16, system_id: u8) -> AutopilotConfig {
    AutopilotConfig {
        endpoint: format!("udpout:127.0.0.1:{port}"),
        system_id,
        autopilot_component_id: 1,
        component_id: 191,
        heartbeat_timeout_s: 1.0,
        command_timeout_s: 0.8,
        command_attempts: 2,
        arm_timeout_s: 30.0,
        arm_retry_interval_s: 0.1,
        setpoint_rate_hz: 20.0,
        position_rate_hz: 50.0,
        status_rate_hz: 5.0,
        signing: None,
    }
}

async fn start(fake: Fake, system_id: u8) -> (AutopilotLink, Arc<Mutex<Fake>>) {
    let sock = Arc::new(UdpSocket::bind("127.0.0.1:0").await.unwrap());
    let port = sock.local_addr().unwrap().port();
    let fake = Arc::new(Mutex::new(fake));
    tokio::spawn(fake_autopilot(sock, fake.clone()));
    let origin = FleetOrigin::new(Geodetic::new(ORIGIN.0, ORIGIN.1, ORIGIN.2));
    let (link, _tasks) = AutopilotLink::start(config(port, system_id), MavId(1), origin).unwrap();
    (link, fake)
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

/// Defect 6. Before: the link bound to the first autopilot HEARTBEAT of any system id.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn binds_only_to_the_configured_system_id() {
    let (link, fake) = start(
        Fake {
            sysid: 2,
            ..Default::default()
        },
        1,
    )
    .await;
    wait_for("the foreign autopilot reported", || {
        !link.foreign_autopilots().is_empty()
    })
    .await;
    assert_eq!(link.foreign_autopilots(), vec![(2, 1)]);
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert!(
        !link.is_up(),
        "system 2's autopilot must not be taken for ours (system 1)"
    );
    assert!(link.state().borrow().is_none(), "nor its positions");
    // Our own heartbeats already carry the vehicle's system id (1) and our component (191).
    fake.lock().unwrap().sysid = 1;
    wait_for("link up with system 1", || link.is_up()).await;
    wait_for("a companion heartbeat", || {
        !fake.lock().unwrap().companion_heartbeats.is_empty()
    })
    .await;
    let (sys, comp, _) = fake.lock().unwrap().companion_heartbeats[0];
    assert_eq!((sys, comp), (1, 191));
}

/// Defect 7: our HEARTBEAT's MAV_STATE is the mission's. Before: always ACTIVE.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn heartbeat_carries_the_companion_state() {
    let (link, fake) = start(
        Fake {
            sysid: 1,
            ..Default::default()
        },
        1,
    )
    .await;
    wait_for("link up", || link.is_up()).await;
    link.set_system_status(MavState::MAV_STATE_CRITICAL);
    wait_for("a CRITICAL heartbeat", || {
        fake.lock()
            .unwrap()
            .companion_heartbeats
            .iter()
            .any(|h| h.2 == MavState::MAV_STATE_CRITICAL)
    })
    .await;
}

/// Defect 2: COMMAND_ACK names only the command id, so two requests with the same id must not
/// be in flight together. GUIDED is ACKed after 300 ms, LOITER refused at once: the GUIDED
/// request must get its own ACCEPTED, not LOITER's DENIED. Before: it took the DENIED.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_request_per_command_id_in_flight() {
    let (link, _fake) = start(
        Fake {
            sysid: 1,
            ..Default::default()
        },
        1,
    )
    .await;
    wait_for("link up", || link.is_up() && link.family().is_some()).await;
    let l2 = link.clone();
    let guided = tokio::spawn(async move { l2.command(Command::SetMode(FlightMode::Guided)).await });
    tokio::time::sleep(Duration::from_millis(50)).await;
    let loiter = link.command(Command::SetMode(FlightMode::Loiter)).await;
    assert_eq!(guided.await.unwrap(), Ok(()), "GUIDED got its own ACK");
    assert!(
        matches!(
            loiter,
            Err(CommandError::Refused {
                result: MavResult::MAV_RESULT_DENIED,
                ..
            })
        ),
        "{loiter:?}"
    );
}

/// Defect 2: a disarm (abort) stops arming retries at once; no arm goes out after it.
/// Before: arm() kept retrying for `arm_timeout_s` after the abort.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn disarm_cancels_arming_retries() {
    let (link, fake) = start(
        Fake {
            sysid: 1,
            arm_refusal: Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED),
            ..Default::default()
        },
        1,
    )
    .await;
    wait_for("link up", || link.is_up()).await;
    let l2 = link.clone();
    let arming = tokio::spawn(async move { l2.arm().await });
    let arms = |f: &Fake| {
        f.commands
            .iter()
            .filter(|c| c.0 == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM && c.1 == 1.0)
            .count()
    };
    wait_for("arming retried", || arms(&fake.lock().unwrap()) >= 3).await;
    link.disarm().await.unwrap();
    let r = tokio::time::timeout(Duration::from_secs(2), arming)
        .await
        .expect("arm() returns once disarmed")
        .unwrap();
    assert_eq!(r, Err(CommandError::Cancelled(Command::Arm)));
    let after = arms(&fake.lock().unwrap());
    tokio::time::sleep(Duration::from_millis(600)).await;
    assert_eq!(arms(&fake.lock().unwrap()), after, "no arm after the disarm");
}

/// Defect 1: PX4 accepts OFFBOARD only after ≥ 1 s of setpoints. The link waits for the
/// caller's (the mission's, through the safety layer) and never streams one of its own.
/// Before: set_guided() made up a hold setpoint at the current position (bypassing the
/// safety layer).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn px4_offboard_waits_for_the_callers_setpoints() {
    let (link, fake) = start(
        Fake {
            sysid: 1,
            px4: true,
            ..Default::default()
        },
        1,
    )
    .await;
    wait_for("link up", || link.is_up() && link.family().is_some()).await;
    wait_for("a local frame (a state)", || link.state().borrow().is_some()).await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let e = link.set_guided().await.unwrap_err();
    assert!(matches!(e, CommandError::Link(_)), "{e:?}");
    assert!(
        fake.lock().unwrap().setpoints.is_empty(),
        "the link sent a setpoint of its own"
    );
    // With the caller's stream (as the control loop refreshes it every tick): OFFBOARD.
    let l2 = link.clone();
    let feeder = tokio::spawn(async move {
        loop {
            l2.set_setpoint(Some(Setpoint {
                position_enu_m: [1.0, 2.0, 5.0],
                velocity_enu_mps: [0.0; 3],
                yaw_ned_rad: 0.0,
            }));
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    });
    link.set_guided().await.unwrap();
    assert!(fake.lock().unwrap().offboard);
    feeder.abort();
}

/// Defect 7: EKF_STATUS_REPORT gates the position; the autopilot's clock is tracked and
/// states are stamped no later than their receipt.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn estimator_flags_and_clock_offset() {
    // Attitude + horizontal velocity + vertical velocity, but no absolute horizontal position.
    let (link, fake) = start(
        Fake {
            sysid: 1,
            ekf_flags: Some(1 | 2 | 4),
            ..Default::default()
        },
        1,
    )
    .await;
    wait_for("an estimator report", || link.estimator().is_some()).await;
    let e = link.estimator().unwrap();
    assert!(!e.position_ok, "{e:?}");
    assert!(e.why.contains("horizontal position"), "{}", e.why);
    fake.lock().unwrap().ekf_flags = Some(1 | 2 | 4 | 8 | 16 | 32);
    wait_for("estimator good", || link.estimator().is_some_and(|e| e.position_ok)).await;
    wait_for("a clock offset", || link.clock_offset_ns().is_some()).await;
    let s = link.state().borrow().clone().unwrap();
    let now = aircap_companion::autopilot::link::wall_now();
    let age = now.seconds_since(s.stamp);
    assert!((0.0..2.0).contains(&age), "stamp {age} s before now");
}

/// M4 (flight review): the daemon takes the command epoch when the mission asks (in order);
/// an Arm asked before a Disarm is cancelled even when its task starts after the disarm's
/// bump, and sends nothing. Before: `arm()` subscribed to the epoch only when its task ran,
/// so an arm task not yet started escaped the cancel and armed after the abort.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_arm_asked_before_a_disarm_is_cancelled_even_if_it_starts_after() {
    let (link, fake) = start(
        Fake {
            sysid: 1,
            ..Default::default()
        },
        1,
    )
    .await;
    wait_for("link up", || link.is_up()).await;
    let arm_epoch = link.command_epoch();
    link.bump_epoch(); // the abort's Disarm, dispatched right after
    assert_eq!(link.arm_in(arm_epoch).await, Err(CommandError::Cancelled(Command::Arm)));
    tokio::time::sleep(Duration::from_millis(300)).await;
    let arms = fake
        .lock()
        .unwrap()
        .commands
        .iter()
        .filter(|c| c.0 == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM && c.1 == 1.0)
        .count();
    assert_eq!(arms, 0, "no ARM went out");
    // SetGuided and Takeoff likewise (a late retry cannot take the vehicle out of LAND).
    assert!(matches!(
        link.set_guided_in(arm_epoch).await,
        Err(CommandError::Cancelled(_))
    ));
    assert!(matches!(
        link.takeoff_in(arm_epoch, 5.0).await,
        Err(CommandError::Cancelled(_))
    ));
}

/// M4: a disarm is confirmed by a HEARTBEAT that shows the vehicle disarmed, not by an
/// ACCEPTED alone (which may answer a dropped arm: one MAV_CMD for both); unconfirmed it is
/// sent again, then reported as not confirmed (the mission lands instead).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_disarm_is_confirmed_by_the_heartbeat_not_by_an_ack_alone() {
    let (link, fake) = start(
        Fake {
            sysid: 1,
            armed_hb: true,
            ..Default::default()
        },
        1,
    )
    .await;
    wait_for("link up", || link.is_up()).await;
    let r = link.disarm().await;
    assert!(matches!(r, Err(CommandError::NotConfirmed { .. })), "{r:?}");
    assert!(
        !r.as_ref().unwrap_err().maybe_executed(),
        "the mission treats it as refused"
    );
    let disarms = |f: &Fake| {
        f.commands
            .iter()
            .filter(|c| c.0 == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM && c.1 == 0.0)
            .count()
    };
    assert_eq!(disarms(&fake.lock().unwrap()), 2, "sent again once");
    fake.lock().unwrap().armed_hb = false;
    link.disarm()
        .await
        .expect("confirmed once the heartbeat shows disarmed");
}

/// m2 (flight review): constant-position mode (both families), an uninitialised EKF and
/// GPS glitching (ArduPilot's EKF_STATUS_FLAGS) do not trust the position; a report that
/// stops arriving expires instead of standing as "good" for ever.
#[test]
fn estimator_flags_judged_and_a_silent_report_expires() {
    use aircap_companion::autopilot::state::{
        ESTIMATOR_STALE_S, EstimatorReport, StateBuilder, estimator_flags as f, judge_estimator,
    };
    use aircap_protocol::{LinkHealth, Timestamp};
    let good = f::POS_HORIZ_ABS | f::VELOCITY_HORIZ;
    for report in [EstimatorReport::ArduPilotEkf, EstimatorReport::Px4Estimator] {
        assert!(judge_estimator(good, report).position_ok);
        let e = judge_estimator(good | f::CONST_POS_MODE, report);
        assert!(!e.position_ok && e.why.contains("constant position"), "{e:?}");
    }
    for bit in [f::EKF_UNINITIALIZED, f::EKF_GPS_GLITCHING] {
        assert!(!judge_estimator(good | bit, EstimatorReport::ArduPilotEkf).position_ok);
    }
    let mut b = StateBuilder::new();
    let origin = FleetOrigin::new(Geodetic::new(ORIGIN.0, ORIGIN.1, ORIGIN.2));
    let t0 = Timestamp::from_secs_f64(1000.0);
    let link = LinkHealth {
        autopilot_link_ok: true,
        autopilot_silence_s: 0.0,
        mavlink_errors: 0,
    };
    let report = MavMessage::EKF_STATUS_REPORT(mav::EKF_STATUS_REPORT_DATA {
        flags: EkfStatusFlags::from_bits_truncate(good as u16),
        ..Default::default()
    });
    b.on_message(MavId(1), &origin, &report, t0, link);
    assert!(b.estimator_at(t0.plus_secs(1.0)).unwrap().position_ok);
    let stale = b.estimator_at(t0.plus_secs(ESTIMATOR_STALE_S + 0.5)).unwrap();
    assert!(
        !stale.position_ok && stale.why.contains("no estimator report"),
        "{stale:?}"
    );
}

// ---- Session-5 review fixes (docs/flight-review-s4.md). ----

use aircap_companion::autopilot::dispatch::{dispatch, request_failure};
use aircap_companion::mission::{AutopilotRequest, LandedState};

fn count(f: &Fake, cmd: MavCmd, p1: Option<f32>) -> usize {
    f.commands
        .iter()
        .filter(|c| c.0 == cmd && p1.is_none_or(|p| c.1 == p))
        .count()
}

/// S6: a LAND whose ACK does not come is re-sent (command_attempts); a newer request (Hold's
/// SetGuided) cancels it mid-retry: no NAV_LAND after the SetGuided went out, and the Land's
/// result says cancelled. Before: SetGuided did not bump the epoch and Land did not watch it,
/// so the stale LAND went on retrying and could undo the Hold. Also breaks if the bump in
/// `dispatch` is deleted.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn s6_a_newer_request_cancels_a_land_mid_retry() {
    let (link, fake) = start(
        Fake {
            sysid: 1,
            silent: vec![MavCmd::MAV_CMD_NAV_LAND],
            ..Default::default()
        },
        1,
    )
    .await;
    wait_for("link up", || link.is_up() && link.family().is_some()).await;
    let land = tokio::spawn(dispatch(&link, AutopilotRequest::Land));
    wait_for("the first NAV_LAND", || {
        count(&fake.lock().unwrap(), MavCmd::MAV_CMD_NAV_LAND, None) == 1
    })
    .await;
    let guided = tokio::spawn(dispatch(&link, AutopilotRequest::SetGuided));
    let r = tokio::time::timeout(Duration::from_secs(3), land)
        .await
        .expect("the Land task ends")
        .unwrap();
    assert!(r.as_ref().is_err_and(|e| e.cancelled), "{r:?}");
    tokio::time::sleep(Duration::from_millis(1500)).await;
    assert_eq!(
        count(&fake.lock().unwrap(), MavCmd::MAV_CMD_NAV_LAND, None),
        1,
        "no NAV_LAND re-sent after the SetGuided"
    );
    assert_eq!(guided.await.unwrap(), Ok(()));
}

/// S6: a disarm's confirmation (up to 2 × (ACK + 2.5 s), re-sent once) stops when a newer
/// request is dispatched (a Takeoff's Arm): no second DISARM during the new takeoff. Before:
/// `disarm_in` ignored the epoch and disarmed the vehicle again ≈ 2.5 s later.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn s6_a_disarm_confirmation_stops_at_a_newer_request() {
    let (link, fake) = start(
        Fake {
            sysid: 1,
            armed_hb: true,
            ..Default::default()
        },
        1,
    )
    .await;
    wait_for("link up", || link.is_up()).await;
    let disarm = tokio::spawn(dispatch(&link, AutopilotRequest::Disarm));
    wait_for("the first DISARM", || {
        count(&fake.lock().unwrap(), MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, Some(0.0)) == 1
    })
    .await;
    let arm = tokio::spawn(dispatch(&link, AutopilotRequest::Arm));
    let r = tokio::time::timeout(Duration::from_secs(8), disarm)
        .await
        .unwrap()
        .unwrap();
    assert!(r.as_ref().is_err_and(|e| e.cancelled), "{r:?}");
    tokio::time::sleep(Duration::from_millis(3000)).await;
    assert_eq!(
        count(&fake.lock().unwrap(), MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, Some(0.0)),
        1,
        "the old disarm was not re-sent"
    );
    assert_eq!(arm.await.unwrap(), Ok(()));
}

/// S6 / M4: the epoch is taken when the mission asks (at `dispatch`), not when the task runs:
/// an Arm asked before a Disarm is cancelled even if its task starts after. Deleting the
/// bump in `dispatch` breaks this.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn s6_dispatch_takes_the_epoch_before_the_task_runs() {
    let (link, fake) = start(
        Fake {
            sysid: 1,
            ..Default::default()
        },
        1,
    )
    .await;
    wait_for("link up", || link.is_up()).await;
    let arm = dispatch(&link, AutopilotRequest::Arm);
    let disarm = dispatch(&link, AutopilotRequest::Disarm);
    let r = arm.await;
    assert!(r.as_ref().is_err_and(|e| e.cancelled), "{r:?}");
    drop(disarm);
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert_eq!(
        count(&fake.lock().unwrap(), MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, Some(1.0)),
        0
    );
}

/// S4: the link asks for EXTENDED_SYS_STATE at 1 Hz (both families) and tracks its landed
/// state. Before: never asked, never read.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn s4_extended_sys_state_is_requested_and_tracked() {
    for px4 in [false, true] {
        let (link, fake) = start(
            Fake {
                sysid: 1,
                px4,
                landed: Some(mav::MavLandedState::MAV_LANDED_STATE_ON_GROUND),
                ..Default::default()
            },
            1,
        )
        .await;
        wait_for("link up", || link.is_up()).await;
        wait_for("ON_GROUND", || link.landed_state() == Some(LandedState::OnGround)).await;
        let asked: Vec<f32> = fake
            .lock()
            .unwrap()
            .commands
            .iter()
            .filter(|c| c.0 == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL && c.1 == 245.0)
            .map(|c| c.2)
            .collect();
        assert!(asked.contains(&1e6), "px4 {px4}: interval {asked:?} µs");
        fake.lock().unwrap().landed = Some(mav::MavLandedState::MAV_LANDED_STATE_IN_AIR);
        wait_for("IN_AIR", || link.landed_state() == Some(LandedState::InAir)).await;
    }
}

/// Review N3 (session 5): the first EXTENDED_SYS_STATE request is lost while the position
/// streams flow; the link asks again on its own and the landed state becomes known. Before:
/// streams were re-requested only when GLOBAL_POSITION_INT stopped, so the landed state
/// stayed unknown for the whole connection.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn n3_a_lost_extended_sys_state_request_is_asked_again() {
    let (link, fake) = start(
        Fake {
            sysid: 1,
            landed: Some(mav::MavLandedState::MAV_LANDED_STATE_ON_GROUND),
            lose_landed_requests_s: 3.0,
            ..Default::default()
        },
        1,
    )
    .await;
    wait_for("link up", || link.is_up()).await;
    // A liveness bound (the re-request comes 5 s after the first), generous for a loaded CI.
    let t0 = Instant::now();
    while link.landed_state() != Some(LandedState::OnGround) {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the landed state never became known"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let asked = fake
        .lock()
        .unwrap()
        .commands
        .iter()
        .filter(|c| c.0 == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL && c.1 == 245.0)
        .count();
    assert!(asked >= 2, "asked {asked} times");
}

/// s7: ArduPilot answers a refused DO_SET_MODE with FAILED; only PX4's TEMPORARILY_REJECTED
/// is worth asking again for a mode change (FAILED stays transient for arming: pre-arm
/// checks clear). Before: every FAILED was "transient", so a refused GUIDED was asked 3×.
#[test]
fn s7_only_temporarily_rejected_mode_changes_are_transient() {
    let refused = |command, result| CommandError::Refused {
        command,
        result,
        after_retry: false,
    };
    let set_mode = MavCmd::MAV_CMD_DO_SET_MODE;
    let arm = MavCmd::MAV_CMD_COMPONENT_ARM_DISARM;
    assert!(!request_failure(&refused(set_mode, MavResult::MAV_RESULT_FAILED)).transient);
    assert!(request_failure(&refused(set_mode, MavResult::MAV_RESULT_TEMPORARILY_REJECTED)).transient);
    assert!(request_failure(&refused(arm, MavResult::MAV_RESULT_FAILED)).transient);
    assert!(!request_failure(&refused(arm, MavResult::MAV_RESULT_DENIED)).transient);
    assert!(request_failure(&CommandError::Cancelled(Command::Land)).cancelled);
}

// ---- Session 6: the review s5 test gaps ("Would the tests catch regressions?"). ----

/// Review s5 gap: the landed state expires [`LANDED_STATE_STALE_S`] (3 s) after the last
/// EXTENDED_SYS_STATE (it streams at 1 Hz), and UNDEFINED is unknown.
#[test]
fn gap_the_landed_state_expires_after_three_seconds() {
    use aircap_companion::autopilot::state::{LANDED_STATE_STALE_S, StateBuilder};
    use aircap_protocol::{LinkHealth, Timestamp};
    assert_eq!(LANDED_STATE_STALE_S, 3.0);
    let mut b = StateBuilder::new();
    let origin = FleetOrigin::new(Geodetic::new(ORIGIN.0, ORIGIN.1, ORIGIN.2));
    let t0 = Timestamp::from_secs_f64(1000.0);
    let link = LinkHealth {
        autopilot_link_ok: true,
        autopilot_silence_s: 0.0,
        mavlink_errors: 0,
    };
    let ess = |l| {
        MavMessage::EXTENDED_SYS_STATE(mav::EXTENDED_SYS_STATE_DATA {
            landed_state: l,
            ..Default::default()
        })
    };
    b.on_message(
        MavId(1),
        &origin,
        &ess(mav::MavLandedState::MAV_LANDED_STATE_ON_GROUND),
        t0,
        link,
    );
    assert_eq!(b.landed_at(t0.plus_secs(2.9)), Some(LandedState::OnGround));
    assert_eq!(b.landed_at(t0.plus_secs(3.1)), None, "stale after 3 s");
    let t1 = t0.plus_secs(5.0);
    b.on_message(
        MavId(1),
        &origin,
        &ess(mav::MavLandedState::MAV_LANDED_STATE_IN_AIR),
        t1,
        link,
    );
    assert_eq!(b.landed_at(t1), Some(LandedState::InAir));
    b.on_message(
        MavId(1),
        &origin,
        &ess(mav::MavLandedState::MAV_LANDED_STATE_UNDEFINED),
        t1,
        link,
    );
    assert_eq!(b.landed_at(t1), None, "UNDEFINED is unknown");
}

/// Review s5 gap: the daemon's vehicle snapshot (what the mission sees each tick) carries
/// the link's landed state. Before: `daemon::snapshot` always said `landed: None` and the
/// daemon patched it in a closure no test ran (reverting that failed nothing).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn gap_the_daemon_snapshot_carries_the_landed_state() {
    use aircap_companion::daemon::vehicle_snapshot;
    let (link, fake) = start(
        Fake {
            sysid: 1,
            landed: Some(mav::MavLandedState::MAV_LANDED_STATE_ON_GROUND),
            ..Default::default()
        },
        1,
    )
    .await;
    wait_for("link up", || link.is_up()).await;
    wait_for("ON_GROUND in the daemon's snapshot", || {
        vehicle_snapshot(&link).is_some_and(|v| v.landed == Some(LandedState::OnGround))
    })
    .await;
    fake.lock().unwrap().landed = Some(mav::MavLandedState::MAV_LANDED_STATE_IN_AIR);
    wait_for("IN_AIR in the daemon's snapshot", || {
        vehicle_snapshot(&link).is_some_and(|v| v.landed == Some(LandedState::InAir))
    })
    .await;
}

/// Review s5 gap ("the daemon's use of `dispatch`"): the daemon's request starter takes the
/// intent epoch before it returns (in the mission's order), not in the task it spawns; an
/// Arm started before a Disarm is cancelled and never sent. One runtime thread: the spawned
/// tasks run only once the test yields, as both are started in one tick of the daemon (on
/// several threads an ARM may leave before the Disarm is started; it is then disarmed).
#[tokio::test(flavor = "current_thread")]
async fn gap_the_daemon_takes_the_epoch_when_it_starts_a_request() {
    use aircap_companion::daemon::start_request;
    let (link, fake) = start(
        Fake {
            sysid: 1,
            ..Default::default()
        },
        1,
    )
    .await;
    wait_for("link up", || link.is_up()).await;
    let (tx, mut rx) = tokio::sync::mpsc::channel(4);
    let e0 = link.command_epoch();
    start_request(&link, AutopilotRequest::Arm, tx.clone());
    assert_eq!(
        link.command_epoch(),
        e0 + 1,
        "the epoch is taken before start_request returns"
    );
    start_request(&link, AutopilotRequest::Disarm, tx);
    assert_eq!(link.command_epoch(), e0 + 2);
    let mut arm = None;
    while arm.is_none() {
        let (req, r) = tokio::time::timeout(Duration::from_secs(30), rx.recv())
            .await
            .expect("a result")
            .expect("the channel open");
        if req == AutopilotRequest::Arm {
            arm = Some(r);
        }
    }
    let arm = arm.unwrap();
    assert!(arm.as_ref().is_err_and(|e| e.cancelled), "{arm:?}");
    assert_eq!(
        count(&fake.lock().unwrap(), MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, Some(1.0)),
        0
    );
}
