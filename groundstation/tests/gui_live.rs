//! The operator GUI against fleet state published on a real Zenoh session on loopback:
//! the window's accessibility tree (egui_kittest) shows the values, marks stale data,
//! Record publishes the command and shows the ack, flight commands need their
//! confirmation, and an unanswered command shows its timeout.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use aircap_groundstation::gui::link::Link;
use aircap_groundstation::gui::{GuiApp, GuiConfig};
use aircap_groundstation::operator::client::wall_now;
use aircap_protocol::fixtures::vehicle_state;
use aircap_protocol::frames::Quat;
use aircap_protocol::keys::{FleetKeys, Node, Topic};
use aircap_protocol::{
    AckResult, CommandAck, CommandKind, Heartbeat, MavId, MissionState, NodeRole, OperatorCommand, RecorderStatus,
    Thumbnail, VehicleState,
};
use aircap_transport::{
    SessionMode, TypedPublisher, TypedSubscriber, ZenohEndpoints, free_loopback_port, open_session,
};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;

#[derive(Clone, Copy, PartialEq)]
enum Answer {
    Silent,
    Accept,
    /// Accepted, then Completed a moment later.
    Complete,
}

/// One simulated companion's network side: a real Zenoh router publishing its state and
/// heartbeat and answering commands (the physical MAV is what is simulated, not the link).
struct FakeMav {
    publishing: Arc<AtomicBool>,
    commands: Arc<Mutex<Vec<OperatorCommand>>>,
}

// Fields drop in order: the session before the runtime its tasks run on.
struct Fleet {
    session: zenoh::Session,
    port: u16,
    keys: FleetKeys,
    mavs: Vec<FakeMav>,
    rt: tokio::runtime::Runtime,
}

impl Fleet {
    fn start(fleet: &str) -> Fleet {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .unwrap();
        let port = free_loopback_port();
        let session = rt
            .block_on(open_session(&ZenohEndpoints::loopback(port, &[])))
            .expect("hub session");
        Fleet {
            rt,
            session,
            port,
            keys: FleetKeys::new(fleet).unwrap(),
            mavs: vec![],
        }
    }

    fn add_mav(&mut self, id: u16, battery_v: f64, answer: Answer) -> usize {
        let publishing = Arc::new(AtomicBool::new(true));
        let commands = Arc::new(Mutex::new(Vec::new()));
        let (s, k, p, c) = (
            self.session.clone(),
            self.keys.clone(),
            publishing.clone(),
            commands.clone(),
        );
        let mav = MavId(id);
        self.rt.block_on(async {
            let state_pub = TypedPublisher::<VehicleState>::new(&s, k.mav(mav, Topic::State))
                .await
                .unwrap();
            let hb_pub = TypedPublisher::<Heartbeat>::new(&s, k.mav(mav, Topic::Heartbeat))
                .await
                .unwrap();
            let ack_pub = Arc::new(
                TypedPublisher::<CommandAck>::new(&s, k.mav(mav, Topic::Ack))
                    .await
                    .unwrap(),
            );
            for key in [k.mav(mav, Topic::Cmd), k.key(Node::AllMavs, Topic::Cmd)] {
                let mut sub = TypedSubscriber::<OperatorCommand>::new(&s, key).await.unwrap();
                let (c, ack_pub) = (c.clone(), ack_pub.clone());
                tokio::spawn(async move {
                    while let Some(r) = sub.recv().await {
                        c.lock().unwrap().push(r.msg.clone());
                        let ack = |result| CommandAck {
                            request_id: r.msg.request_id,
                            mav,
                            stamp: wall_now(),
                            result,
                        };
                        match answer {
                            Answer::Silent => {}
                            Answer::Accept => ack_pub.put(&ack(AckResult::Accepted)).await.unwrap(),
                            Answer::Complete => {
                                ack_pub.put(&ack(AckResult::Accepted)).await.unwrap();
                                tokio::time::sleep(Duration::from_millis(200)).await;
                                ack_pub.put(&ack(AckResult::Completed)).await.unwrap();
                            }
                        }
                    }
                });
            }
            tokio::spawn(async move {
                let mut tick = tokio::time::interval(Duration::from_millis(100));
                let mut n = 0u64;
                loop {
                    tick.tick().await;
                    if !p.load(Ordering::Relaxed) {
                        continue;
                    }
                    n += 1;
                    let mut st =
                        vehicle_state(mav, wall_now(), [id as f64 * 5.0, n as f64 * 0.05, 8.0], Quat::IDENTITY);
                    st.battery.voltage_v = battery_v;
                    st.battery.remaining_frac = Some(0.64);
                    let _ = state_pub.put(&st).await;
                    if n % 5 == 1 {
                        let hb = Heartbeat {
                            node: format!("mav{id}"),
                            role: NodeRole::Companion,
                            mav: Some(mav),
                            stamp: wall_now(),
                            uptime_s: n as f64 * 0.1,
                            mission: Some(MissionState::Holding),
                            recording: true,
                            alerts: vec![],
                            recorder: Some(RecorderStatus {
                                frames_recorded: 40 * id as u64,
                                frames_dropped: 2,
                                free_disk_bytes: Some(12_300_000_000),
                            }),
                            health: None,
                        };
                        let _ = hb_pub.put(&hb).await;
                    }
                }
            });
        });
        self.mavs.push(FakeMav { publishing, commands });
        self.mavs.len() - 1
    }

    fn publish_thumbnail(&self, id: u16) {
        let img = image::RgbImage::from_fn(64, 48, |x, y| image::Rgb([(x * 4) as u8, (y * 5) as u8, 90]));
        let mut jpeg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 70)
            .encode(img.as_raw(), 64, 48, image::ExtendedColorType::Rgb8)
            .unwrap();
        let th = Thumbnail {
            mav: MavId(id),
            stamp: wall_now(),
            seq: 1,
            source_width_px: 640,
            source_height_px: 480,
            width_px: 64,
            height_px: 48,
            jpeg,
            roi: None,
            detections: vec![],
            detections_stamp: None,
        };
        let (s, key) = (self.session.clone(), self.keys.mav(MavId(id), Topic::Thumbnail));
        self.rt.block_on(async move {
            let p = TypedPublisher::<Thumbnail>::new(&s, key).await.unwrap();
            // Repeated: the first put may precede the GUI's subscription route.
            for _ in 0..10 {
                p.put(&th).await.unwrap();
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        });
    }

    fn gui(&self, ack_timeout_s: f64) -> Harness<'static, GuiApp> {
        let zenoh = ZenohEndpoints {
            mode: SessionMode::Client,
            listen: vec![],
            connect: vec![format!("tcp/127.0.0.1:{}", self.port)],
            multicast_scouting: false,
            gossip: false,
            multicast_interface: None,
            tls: None,
            access_control: None,
            insecure_allow_plain: false,
        };
        let mut config = GuiConfig::new(self.keys.fleet(), zenoh.clone());
        config.ack_timeout_s = ack_timeout_s;
        config.recordings_dir = std::env::temp_dir().join("aircap-gui-test-no-recordings");
        let link = Link::start(zenoh, self.keys.clone(), Arc::new(|| {})).expect("link");
        let app = GuiApp::new(config, Some(link)).unwrap();
        Harness::builder()
            .with_size(egui::vec2(1400.0, 1000.0))
            .build_ui_state(|ui, app: &mut GuiApp| app.frame(ui), app)
    }
}

/// Step the window until `ok` holds (real time passes: the network is real).
fn wait_until(
    h: &mut Harness<'static, GuiApp>,
    what: &str,
    timeout_s: f64,
    ok: impl Fn(&Harness<'static, GuiApp>) -> bool,
) {
    let deadline = Instant::now() + Duration::from_secs_f64(timeout_s);
    loop {
        h.step();
        if ok(h) {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "timed out after {timeout_s} s waiting for: {what}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Some node shows `text` (an alert shows in the banner and in the list: two nodes).
fn has(h: &Harness<'static, GuiApp>, text: &str) -> bool {
    h.query_all_by_label_contains(text).next().is_some()
}

fn commands_of(m: &FakeMav) -> Vec<OperatorCommand> {
    m.commands.lock().unwrap().clone()
}

#[test]
fn panels_show_published_values_then_grey_them_as_stale() {
    let mut fleet = Fleet::start("guipanels");
    let m1 = fleet.add_mav(1, 15.5, Answer::Accept);
    fleet.add_mav(2, 16.2, Answer::Accept);
    let mut h = fleet.gui(5.0);
    wait_until(&mut h, "mav1's battery", 15.0, |h| has(h, "mav1 battery: 15.5 V, 64 %"));
    wait_until(&mut h, "mav2's battery", 5.0, |h| has(h, "mav2 battery: 16.2 V, 64 %"));
    assert!(has(&h, "mav1 link: ok"), "fresh data shows the link as ok");
    assert!(has(&h, "mav1 autopilot: ArduPilot Guided, ARMED"));
    assert!(has(&h, "mav1 GPS: Fix3d, 12 sats, ±0.5 m h, ±1.0 m v"));
    wait_until(&mut h, "mav1's mission state", 5.0, |h| has(h, "mav1 mission: Holding"));
    assert!(
        has(
            &h,
            "mav1 recording: RECORDING, 40 frames recorded, 2 dropped, 12.3 GB free"
        ),
        "the recorder's counters and free disk from the heartbeat"
    );
    assert!(has(&h, "mav2 recording: RECORDING, 80 frames recorded, 2 dropped"));
    assert!(!has(&h, "12.3 GB free (stale)"), "fresh rows are not marked stale");
    fleet.publish_thumbnail(1);
    wait_until(&mut h, "mav1's thumbnail", 5.0, |h| has(h, "mav1 camera"));

    // mav1 goes quiet: its rows are marked stale with their age, mav2 stays fresh.
    fleet.mavs[m1].publishing.store(false, Ordering::Relaxed);
    wait_until(&mut h, "mav1 stale", 5.0, |h| has(h, "mav1 link: stale"));
    assert!(has(&h, "mav1 state age: stale"), "the stale row shows its age");
    wait_until(&mut h, "mav1's heartbeat rows stale", 5.0, |h| {
        has(
            h,
            "mav1 recording: RECORDING, 40 frames recorded, 2 dropped, 12.3 GB free (stale)",
        )
    });
    assert!(
        !has(
            &h,
            "mav2 recording: RECORDING, 80 frames recorded, 2 dropped, 12.3 GB free (stale)"
        ),
        "mav2's stay fresh"
    );
    assert!(has(&h, "mav2 link: ok"));
    // …and after the link-lost limit an alert names it, at the top of the window too.
    wait_until(&mut h, "mav1 link lost alert", 10.0, |h| has(h, "mav1: link lost"));
    assert!(has(&h, "CRITICAL"), "the worst alert is shown");
}

#[test]
fn record_publishes_the_command_and_shows_each_ack() {
    let mut fleet = Fleet::start("guirecord");
    let m1 = fleet.add_mav(1, 16.0, Answer::Accept);
    let m2 = fleet.add_mav(2, 16.0, Answer::Accept);
    let mut h = fleet.gui(5.0);
    wait_until(&mut h, "both MAVs heard", 15.0, |h| {
        has(h, "mav1 heartbeat age") && has(h, "mav2 heartbeat age")
    });
    h.get_by_label("Record start").click();
    wait_until(&mut h, "both acks", 10.0, |h| {
        has(h, "mav1: Accepted") && has(h, "mav2: Accepted")
    });
    for m in [m1, m2] {
        let got = commands_of(&fleet.mavs[m]);
        assert!(
            got.iter()
                .any(|c| matches!(&c.kind, CommandKind::RecordStart { session } if session.starts_with("session-"))),
            "the fleet received RecordStart: {got:?}"
        );
    }
}

#[test]
fn a_flight_command_needs_its_confirmation() {
    let mut fleet = Fleet::start("guiconfirm");
    let m1 = fleet.add_mav(1, 16.0, Answer::Complete);
    let mut h = fleet.gui(5.0);
    wait_until(&mut h, "mav1 heard", 15.0, |h| has(h, "mav1 heartbeat age"));

    h.get_by_label("Land").click();
    wait_until(&mut h, "the confirmation dialog", 2.0, |h| has(h, "Land for all MAVs?"));
    // Nothing goes out while the dialog is open.
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_millis(800) {
        h.step();
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(commands_of(&fleet.mavs[m1]).is_empty(), "no command before confirming");
    h.get_by_label("Cancel").click();
    wait_until(&mut h, "dialog closed", 2.0, |h| !has(h, "Land for all MAVs?"));
    std::thread::sleep(Duration::from_millis(500));
    h.step();
    assert!(
        commands_of(&fleet.mavs[m1]).is_empty(),
        "a cancelled command is not sent"
    );

    h.get_by_label("Land").click();
    wait_until(&mut h, "the confirmation dialog again", 2.0, |h| {
        has(h, "Land for all MAVs?")
    });
    h.get_by_label("Confirm").click();
    wait_until(&mut h, "Land completed", 10.0, |h| has(h, "mav1: Completed"));
    let got = commands_of(&fleet.mavs[m1]);
    assert!(got.iter().all(|c| c.kind == CommandKind::Land), "{got:?}");
    assert!(!got.is_empty());
}

#[test]
fn an_unanswered_command_shows_its_timeout() {
    let mut fleet = Fleet::start("guitimeout");
    fleet.add_mav(1, 16.0, Answer::Accept);
    let silent = fleet.add_mav(2, 16.0, Answer::Silent);
    let mut h = fleet.gui(2.0);
    wait_until(&mut h, "both MAVs heard", 15.0, |h| {
        has(h, "mav1 heartbeat age") && has(h, "mav2 heartbeat age")
    });
    h.get_by_label("Record stop").click();
    wait_until(&mut h, "mav1's ack", 5.0, |h| has(h, "mav1: Accepted"));
    assert!(has(&h, "mav2: waiting"), "before the timeout mav2 is waited for");
    wait_until(&mut h, "mav2's timeout", 5.0, |h| has(h, "mav2: no ack (timeout)"));
    // While it was silent the GUI resent the command (receivers dedupe by request id).
    let got = commands_of(&fleet.mavs[silent]);
    assert!(got.len() >= 2, "resent to the silent MAV: {} copies", got.len());
    assert!(
        got.iter()
            .all(|c| c.request_id == got[0].request_id && c.kind == CommandKind::RecordStop)
    );
}
