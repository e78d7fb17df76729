//! Shared rig for the real-process companion tests: one `aircap-hil` (the Zenoh hub, a router,
//! and the MAVLink autopilots), one `aircap-companion` for MAV 1 (a router connected to the
//! hub only), an observer that is a Zenoh client of the hub (it plays the ground station's
//! heartbeats and, when asked, a person estimator), and `aircap-gcs` as a client of the hub
//! only — so every command travels gcs → hub router → companion router.

#![allow(dead_code)] // each test binary uses a different part of the rig

use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use aircap_protocol::keys::{FleetKeys, Node, Topic};
use aircap_protocol::{
    GpsFix, Heartbeat, MavId, MissionState, NodeRole, PersonEstimate, Timestamp, TrackStatus, VehicleState,
};
use aircap_tests::{ChildGuard, bin_path, workspace_root};
use aircap_transport::{
    SessionMode, TypedPublisher, TypedSubscriber, ZenohEndpoints, free_loopback_port, open_session,
};

/// A base port with base, base+10 and base+20 free on loopback UDP (the hil's 3 MAVs).
pub fn free_mavlink_base() -> u16 {
    for attempt in 0..200u32 {
        let salt = (std::process::id() ^ attempt.wrapping_mul(7919) ^ wall_nanos() as u32) % 2000;
        let base = 30000 + salt as u16 * 10;
        if (0..3).all(|i| UdpSocket::bind(("127.0.0.1", base + 10 * i)).is_ok()) {
            return base;
        }
    }
    panic!("no free UDP port range");
}

fn wall_nanos() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0)
}

pub fn wall_now() -> Timestamp {
    Timestamp::from_nanos(wall_nanos())
}

/// Edits of the companion config (text replacements on companion/config/hil-mav1.toml).
pub struct CompanionEdits<'a> {
    pub replace: &'a [(&'a str, &'a str)],
}

/// What the observer has seen of MAV 1.
#[derive(Default)]
pub struct Seen {
    pub state: Option<VehicleState>,
    /// (when, state) of every mission-state change in the heartbeats.
    pub mission: Vec<(Instant, MissionState)>,
    /// Every alert code seen in a heartbeat, in first-seen order.
    pub alert_codes: Vec<String>,
    /// Highest altitude reported so far.
    pub max_up_m: f64,
}

impl Seen {
    pub fn mission_now(&self) -> Option<MissionState> {
        self.mission.last().map(|(_, s)| *s)
    }
    pub fn has_alert(&self, code: &str) -> bool {
        self.alert_codes.iter().any(|c| c == code)
    }
    pub fn visited(&self, s: MissionState) -> bool {
        self.mission.iter().any(|(_, m)| *m == s)
    }
}

pub struct Rig {
    pub dir: tempfile::TempDir,
    pub hub_port: u16,
    pub seen: Arc<Mutex<Seen>>,
    /// While true the observer publishes ground-station heartbeats (2 Hz).
    pub ground_alive: Arc<AtomicBool>,
    /// When set, the observer publishes this as MAV 1's person estimate (10 Hz).
    pub person_enu_m: Arc<Mutex<Option<[f64; 3]>>>,
    /// When set, the observer also plays MAV 2's companion hovering there (armed, Guided,
    /// Holding): its state at 10 Hz and heartbeat at 2 Hz on the real keys; `None` = silent.
    pub teammate_enu_m: Arc<Mutex<Option<[f64; 3]>>>,
    stop: Arc<AtomicBool>,
    observer: Option<std::thread::JoinHandle<()>>,
    // Dropped last-to-first: companion before hil.
    pub companion: ChildGuard,
    pub hil: ChildGuard,
}

/// The default scenario with `extra` appended (faults) and `replace` applied, written to `dir`.
pub fn scenario_file(dir: &Path, replace: &[(&str, &str)], extra: &str) -> PathBuf {
    let mut text = std::fs::read_to_string(workspace_root().join("hil/scenarios/default.toml")).unwrap();
    for (a, b) in replace {
        assert!(text.contains(a), "scenario has no {a:?}");
        text = text.replace(a, b);
    }
    text.push_str(extra);
    let p = dir.join("scenario.toml");
    std::fs::write(&p, text).unwrap();
    p
}

impl Rig {
    /// Start hil (optionally with a scenario file), the companion, and the observer; waits
    /// until the companion's heartbeat arrives through the hub.
    pub fn start(scenario: Option<&Path>, dir: tempfile::TempDir, edits: CompanionEdits) -> Rig {
        let base = free_mavlink_base();
        let (hub_port, comp_port) = (free_loopback_port(), free_loopback_port());

        let text = std::fs::read_to_string(workspace_root().join("companion/config/hil-mav1.toml")).unwrap();
        // These tests drive the flight logic with a scripted person estimate: the companion's
        // own perception (which would publish its own estimates) stays off.
        let mut text = without_perception(&text);
        let rec_dir = format!("dir = {:?}", dir.path().join("rec").display().to_string());
        let mut replace: Vec<(String, String)> = vec![
            ("udpout:127.0.0.1:14550".into(), format!("udpout:127.0.0.1:{base}")),
            ("tcp/127.0.0.1:7451".into(), format!("tcp/127.0.0.1:{comp_port}")),
            ("tcp/127.0.0.1:7447".into(), format!("tcp/127.0.0.1:{hub_port}")),
            ("dir = \"recordings\"".into(), rec_dir),
        ];
        replace.extend(edits.replace.iter().map(|(a, b)| (a.to_string(), b.to_string())));
        for (a, b) in &replace {
            assert!(text.contains(a.as_str()), "companion config has no {a:?}");
            text = text.replace(a.as_str(), b);
        }
        let cfg = dir.path().join("mav1.toml");
        std::fs::write(&cfg, text).unwrap();

        let mut hil_cmd = Command::new(bin_path("aircap-hil").unwrap());
        hil_cmd
            .current_dir(workspace_root())
            .args(["--mavlink-base-port", &base.to_string()])
            .args(["--zenoh-listen", &hub_port.to_string()])
            .args(["--gps-fix-after-s", "1"])
            .arg("--no-render")
            .stdout(Stdio::null())
            .stderr(Stdio::null());
        if let Some(s) = scenario {
            hil_cmd.arg("--scenario").arg(s);
            hil_cmd.arg("--workspace").arg(workspace_root());
        }
        let hil = ChildGuard::spawn("aircap-hil", &mut hil_cmd).unwrap();
        std::thread::sleep(Duration::from_millis(1500));
        let companion = ChildGuard::spawn(
            "aircap-companion",
            Command::new(bin_path("aircap-companion").unwrap())
                .arg("--config")
                .arg(&cfg)
                .env("RUST_LOG", "info,zenoh=warn")
                .stdout(Stdio::null())
                .stderr(Stdio::inherit()),
        )
        .unwrap();

        let seen = Arc::new(Mutex::new(Seen::default()));
        let ground_alive = Arc::new(AtomicBool::new(true));
        let person_enu_m = Arc::new(Mutex::new(None));
        let teammate_enu_m = Arc::new(Mutex::new(None));
        let stop = Arc::new(AtomicBool::new(false));
        let observer = {
            let (seen, ground, person, stop) = (seen.clone(), ground_alive.clone(), person_enu_m.clone(), stop.clone());
            let mate = teammate_enu_m.clone();
            std::thread::spawn(move || observe(hub_port, seen, ground, person, mate, stop))
        };
        let rig = Rig {
            dir,
            hub_port,
            seen,
            ground_alive,
            person_enu_m,
            teammate_enu_m,
            stop,
            observer: Some(observer),
            companion,
            hil,
        };
        rig.wait_until("the companion's heartbeat through the hub", 30.0, |s| {
            s.mission_now().is_some()
                && s.state
                    .as_ref()
                    .is_some_and(|v| !matches!(v.gps.fix, GpsFix::NoGps | GpsFix::NoFix | GpsFix::Fix2d))
        });
        rig
    }

    /// Wait (polling) until `cond` holds; panics with `what` after `timeout_s`.
    pub fn wait_until(&self, what: &str, timeout_s: f64, cond: impl Fn(&Seen) -> bool) {
        let t0 = Instant::now();
        loop {
            if cond(&self.seen.lock().unwrap()) {
                return;
            }
            if t0.elapsed().as_secs_f64() > timeout_s {
                let s = self.seen.lock().unwrap();
                panic!(
                    "timed out after {timeout_s} s waiting for {what}; mission {:?}, alerts {:?}, position {:?}",
                    s.mission.iter().map(|(_, m)| *m).collect::<Vec<_>>(),
                    s.alert_codes,
                    s.state.as_ref().map(|v| v.position_enu_m)
                );
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// Run `aircap-gcs` as a client of the hub only.
    pub fn gcs(&self, args: &[&str]) -> Output {
        let out = Command::new(bin_path("aircap-gcs").unwrap())
            .args([
                "--fleet",
                "aircap",
                "--connect",
                &format!("tcp/127.0.0.1:{}", self.hub_port),
            ])
            .args(args)
            .stderr(Stdio::inherit())
            .output()
            .unwrap();
        eprintln!(
            "aircap-gcs {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stdout).trim()
        );
        out
    }

    /// `gcs cmd …` for MAV 1 that must succeed.
    pub fn command_ok(&self, args: &[&str]) {
        let mut a: Vec<&str> = vec!["cmd"];
        a.extend_from_slice(args);
        a.extend_from_slice(&["--mav", "1"]);
        let out = self.gcs(&a);
        assert!(
            out.status.success(),
            "aircap-gcs {a:?} failed: {}",
            String::from_utf8_lossy(&out.stdout)
        );
    }

    /// Take off to 8 m and wait until the companion holds there.
    pub fn take_off_8m(&self) {
        self.command_ok(&["takeoff", "8", "--wait", "completed", "--timeout-s", "60"]);
        self.wait_until("Holding after takeoff", 10.0, |s| {
            s.mission_now() == Some(MissionState::Holding)
        });
        let up = self.position().map(|p| p[2]).unwrap_or(0.0);
        assert!((7.0..=9.5).contains(&up), "took off to {up:.2} m, wanted 8 m");
    }

    pub fn position(&self) -> Option<[f64; 3]> {
        self.seen.lock().unwrap().state.as_ref().map(|v| v.position_enu_m)
    }

    pub fn landed_and_disarmed(s: &Seen) -> bool {
        s.mission_now() == Some(MissionState::Landed) && s.state.as_ref().is_some_and(|v| !v.autopilot.armed)
    }
}

impl Drop for Rig {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.observer.take() {
            let _ = h.join();
        }
    }
}

fn observe(
    hub_port: u16,
    seen: Arc<Mutex<Seen>>,
    ground_alive: Arc<AtomicBool>,
    person: Arc<Mutex<Option<[f64; 3]>>>,
    teammate: Arc<Mutex<Option<[f64; 3]>>>,
    stop: Arc<AtomicBool>,
) {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async move {
        let ep = ZenohEndpoints {
            mode: SessionMode::Client,
            listen: vec![],
            connect: vec![format!("tcp/127.0.0.1:{hub_port}")],
            ..ZenohEndpoints::loopback(0, &[])
        };
        // The hub may still be starting: retry.
        let session = loop {
            match open_session(&ep).await {
                Ok(s) => break s,
                Err(e) if !stop.load(Ordering::Relaxed) => {
                    eprintln!("observer: {e}; retrying");
                    tokio::time::sleep(Duration::from_millis(300)).await;
                }
                Err(_) => return,
            }
        };
        let keys = FleetKeys::new("aircap").unwrap();
        let mav = MavId(1);
        let mut states = TypedSubscriber::<VehicleState>::new(&session, keys.mav(mav, Topic::State))
            .await
            .unwrap();
        let mut beats = TypedSubscriber::<Heartbeat>::new(&session, keys.mav(mav, Topic::Heartbeat))
            .await
            .unwrap();
        let hb_pub = TypedPublisher::<Heartbeat>::new(&session, keys.key(Node::GroundStation, Topic::Heartbeat))
            .await
            .unwrap();
        let est_pub = TypedPublisher::<PersonEstimate>::new(&session, keys.mav(mav, Topic::Estimate))
            .await
            .unwrap();
        let mate = MavId(2);
        let mate_state_pub = TypedPublisher::<VehicleState>::new(&session, keys.mav(mate, Topic::State))
            .await
            .unwrap();
        let mate_hb_pub = TypedPublisher::<Heartbeat>::new(&session, keys.mav(mate, Topic::Heartbeat))
            .await
            .unwrap();
        let started = Instant::now();
        let mut ground_tick = tokio::time::interval(Duration::from_millis(500));
        let mut person_tick = tokio::time::interval(Duration::from_millis(100));
        let mut stop_tick = tokio::time::interval(Duration::from_millis(100));
        loop {
            tokio::select! {
                Some(r) = states.recv() => {
                    let mut s = seen.lock().unwrap();
                    s.max_up_m = s.max_up_m.max(r.msg.position_enu_m[2]);
                    s.state = Some(r.msg);
                }
                Some(r) = beats.recv() => {
                    let mut s = seen.lock().unwrap();
                    if let Some(m) = r.msg.mission && s.mission_now() != Some(m) {
                        eprintln!("observer: mission {m:?}");
                        s.mission.push((Instant::now(), m));
                    }
                    for a in r.msg.alerts {
                        if !s.alert_codes.contains(&a.code) {
                            eprintln!("observer: alert {} {}", a.code, a.text);
                            s.alert_codes.push(a.code);
                        }
                    }
                }
                _ = ground_tick.tick() => {
                    if ground_alive.load(Ordering::Relaxed) {
                        let hb = Heartbeat {
                            node: "gcs-test".into(),
                            role: NodeRole::GroundStation,
                            mav: None,
                            stamp: wall_now(),
                            uptime_s: started.elapsed().as_secs_f64(),
                            mission: None,
                            recording: false,
                            alerts: vec![],
                            recorder: None,
                            health: None,
                        };
                        let _ = hb_pub.put(&hb).await;
                    }
                    if teammate.lock().unwrap().is_some() {
                        let hb = Heartbeat {
                            node: format!("{mate}"),
                            role: NodeRole::Companion,
                            mav: Some(mate),
                            stamp: wall_now(),
                            uptime_s: started.elapsed().as_secs_f64(),
                            mission: Some(MissionState::Holding),
                            recording: false,
                            alerts: vec![],
                            recorder: None,
                            health: None,
                        };
                        let _ = mate_hb_pub.put(&hb).await;
                    }
                }
                _ = person_tick.tick() => {
                    let m = *teammate.lock().unwrap();
                    if let Some(m) = m {
                        let s = aircap_protocol::fixtures::vehicle_state(
                            mate,
                            wall_now(),
                            m,
                            aircap_protocol::frames::Quat::IDENTITY,
                        );
                        let _ = mate_state_pub.put(&s).await;
                    }
                    let p = *person.lock().unwrap();
                    if let Some(p) = p {
                        let now = wall_now();
                        let mut cov = [[0.0; 6]; 6];
                        for (k, row) in cov.iter_mut().enumerate() {
                            row[k] = if k < 3 { 0.25 } else { 0.1 };
                        }
                        let e = PersonEstimate {
                            producer: mav,
                            stamp: now,
                            status: TrackStatus::Tracking,
                            position_enu_m: p,
                            velocity_enu_mps: [0.0; 3],
                            covariance: cov,
                            self_offset_enu_m: [0.0; 3],
                            last_update: now,
                        };
                        let _ = est_pub.put(&e).await;
                    }
                }
                _ = stop_tick.tick() => {
                    if stop.load(Ordering::Relaxed) {
                        break;
                    }
                }
            }
        }
        let _ = session.close().await;
    });
}

/// Heading (NED yaw, radians) of a reported vehicle state.
pub fn yaw_ned_rad(v: &VehicleState) -> Option<f64> {
    v.attitude
        .to_rot()
        .map(|r| aircap_protocol::frames::frd_euler_from_enu(&r).2)
}

/// Smallest signed difference of two angles (radians).
pub fn angle_diff_rad(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::TAU);
    if d > std::f64::consts::PI {
        d - std::f64::consts::TAU
    } else {
        d
    }
}

pub fn distance_m(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt()
}

/// The config text without its `[perception]` table (the last table of the example configs).
pub fn without_perception(config: &str) -> String {
    let (head, tail) = match config.find("\n[perception]") {
        Some(i) => config.split_at(i + 1),
        None => return config.to_string(),
    };
    // Keep any table after [perception].
    let rest = tail[1..].find("\n[").map(|j| &tail[j + 2..]).unwrap_or("");
    format!("{head}{rest}")
}

/// `companion/config/hil-mav<i>.toml` rewritten for a test: MAVLink to the hil at `mav_port`,
/// Zenoh listening on `listen` and connected to the hub, recordings into `recordings_dir`, the
/// network failsafe out of the way (no ground-station heartbeats between CLI calls), then the
/// test's own `extra` replacements. Each replaced text must be in the file.
pub fn hil_companion_config(
    dir: &Path,
    i: u16,
    mav_port: u16,
    listen: u16,
    hub: u16,
    recordings_dir: &Path,
    extra: &[(String, String)],
) -> PathBuf {
    let name = format!("companion/config/hil-mav{i}.toml");
    let mut text = std::fs::read_to_string(workspace_root().join(&name)).unwrap();
    let common = [
        (
            format!("udpout:127.0.0.1:{}", 14550 + 10 * (i - 1)),
            format!("udpout:127.0.0.1:{mav_port}"),
        ),
        (format!("tcp/127.0.0.1:745{i}"), format!("tcp/127.0.0.1:{listen}")),
        ("tcp/127.0.0.1:7447".to_string(), format!("tcp/127.0.0.1:{hub}")),
        (
            "dir = \"recordings\"".to_string(),
            format!("dir = {:?}", recordings_dir.display().to_string()),
        ),
        ("network_hold_s = 5.0".to_string(), "network_hold_s = 600.0".to_string()),
        (
            "network_land_s = 20.0".to_string(),
            "network_land_s = 1200.0".to_string(),
        ),
    ];
    for (a, b) in common.iter().chain(extra) {
        assert!(text.contains(a.as_str()), "{name} has no {a:?}");
        text = text.replace(a.as_str(), b);
    }
    let p = dir.join(format!("mav{i}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

/// One companion process per config (from the workspace root, warnings to the test's stderr).
pub fn spawn_companions(configs: &[PathBuf]) -> Vec<ChildGuard> {
    configs
        .iter()
        .map(|cfg| {
            ChildGuard::spawn(
                "aircap-companion",
                Command::new(bin_path("aircap-companion").unwrap())
                    .current_dir(workspace_root())
                    .arg("--config")
                    .arg(cfg)
                    .env("RUST_LOG", "warn,zenoh=error")
                    .stdout(Stdio::null())
                    .stderr(Stdio::inherit()),
            )
            .unwrap()
        })
        .collect()
}

/// `aircap-gcs` as a client of the hub on fleet `aircap`.
pub struct GcsCli {
    pub connect: String,
}

impl GcsCli {
    pub fn new(hub: u16) -> Self {
        GcsCli {
            connect: format!("tcp/127.0.0.1:{hub}"),
        }
    }

    /// Runs `aircap-gcs <args>`: (exit success, stdout), echoed to stderr.
    pub fn run(&self, args: &[&str]) -> (bool, String) {
        let out = Command::new(bin_path("aircap-gcs").unwrap())
            .args(["--fleet", "aircap", "--connect", &self.connect])
            .args(args)
            .stderr(Stdio::inherit())
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        eprintln!("aircap-gcs {}: {}", args.join(" "), text.trim());
        (out.status.success(), text)
    }

    /// Until `n` companions report in `aircap-gcs status`; fails after `timeout`.
    pub fn wait_for_companions(&self, n: usize, timeout: Duration) {
        let t0 = Instant::now();
        while self
            .run(&["status", "--duration-s", "1"])
            .1
            .lines()
            .filter(|l| l.starts_with("mav"))
            .count()
            < n
        {
            assert!(t0.elapsed() < timeout, "the companions never all reported");
        }
    }
}
