//! The real window under Xvfb (Mesa llvmpipe, glow) against `aircap-hil` and three
//! `aircap-companion` processes: take off and follow through the operator client, start
//! `aircap-gui`, let it save a screenshot, and check that the three MAVs, in their colours,
//! are on it. `AIRCAP_GUI_SCREENSHOT=docs/gui-hil-3mav.png` keeps the picture.
//!
//! Needs the hil and companion binaries: `cargo build -p aircap-hil -p aircap-companion --bins`
//! (a missing one fails the test with that command), and `Xvfb` (scripts/setup.sh).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use aircap_groundstation::operator::acks::WaitFor;
use aircap_groundstation::operator::client::Operator;
use aircap_protocol::CommandKind;
use aircap_protocol::keys::FleetKeys;
use aircap_transport::{SessionMode, ZenohEndpoints, free_loopback_port, open_session};

struct Guard(&'static str, Child);
impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.1.kill();
        let _ = self.1.wait();
    }
}

fn spawn(name: &'static str, cmd: &mut Command) -> Guard {
    Guard(name, cmd.spawn().unwrap_or_else(|e| panic!("starting {name}: {e}")))
}

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// A sibling binary in this test's target directory.
fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let p = exe.parent().and_then(Path::parent).unwrap().join(name);
    assert!(
        p.is_file(),
        "{name} not built at {} — run `cargo build -p aircap-hil -p aircap-companion --bins` first",
        p.display()
    );
    p
}

fn free_udp_base() -> u16 {
    for attempt in 0..200u32 {
        let base = 31000 + ((std::process::id() ^ attempt.wrapping_mul(7919)) % 1500) as u16 * 10;
        if (0..3).all(|i| std::net::UdpSocket::bind(("127.0.0.1", base + 10 * i)).is_ok()) {
            return base;
        }
    }
    panic!("no free UDP port range");
}

/// The example hil config of MAV `i`, on this test's ports, with the sim detector and 320×240 frames.
fn companion_config(dir: &Path, i: u16, mav_port: u16, listen: u16, hub: u16) -> PathBuf {
    let name = format!("companion/config/hil-mav{i}.toml");
    let mut text = std::fs::read_to_string(workspace_root().join(&name)).unwrap();
    let replace = [
        (
            format!("udpout:127.0.0.1:{}", 14550 + 10 * (i - 1)),
            format!("udpout:127.0.0.1:{mav_port}"),
        ),
        (format!("tcp/127.0.0.1:745{i}"), format!("tcp/127.0.0.1:{listen}")),
        ("tcp/127.0.0.1:7447".to_string(), format!("tcp/127.0.0.1:{hub}")),
        (
            "dir = \"recordings\"".to_string(),
            format!("dir = {:?}", dir.join("rec").display().to_string()),
        ),
        (
            "width_px = 640, height_px = 480, fx_px = 456.96, fy_px = 456.96, cx_px = 320.0, cy_px = 240.0".to_string(),
            "width_px = 320, height_px = 240, fx_px = 228.48, fy_px = 228.48, cx_px = 160.0, cy_px = 120.0".to_string(),
        ),
        (
            "detector = { kind = \"onnx\", model = \"detectors/ssd_mobilenetv2_oidv4.toml\", threads = 1 }".to_string(),
            format!("detector = {{ kind = \"sim\", seed = {i} }}"),
        ),
    ];
    for (a, b) in &replace {
        assert!(text.contains(a.as_str()), "{name} has no {a:?}");
        text = text.replace(a.as_str(), b);
    }
    let p = dir.join(format!("mav{i}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

/// Xvfb on a display number nobody uses.
fn start_xvfb() -> (Guard, String) {
    let xvfb = which("Xvfb").expect("Xvfb not installed: run scripts/setup.sh (Debian package xvfb)");
    for n in 90..140 {
        if Path::new(&format!("/tmp/.X11-unix/X{n}")).exists() || Path::new(&format!("/tmp/.X{n}-lock")).exists() {
            continue;
        }
        let display = format!(":{n}");
        let g = spawn(
            "Xvfb",
            Command::new(&xvfb)
                .args([display.as_str(), "-screen", "0", "1600x1000x24", "-nolisten", "tcp"])
                .stdout(Stdio::null())
                .stderr(Stdio::null()),
        );
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(10) {
            if Path::new(&format!("/tmp/.X11-unix/X{n}")).exists() {
                return (g, display);
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }
    panic!("could not start Xvfb on any display :90–:139");
}

fn which(name: &str) -> Option<PathBuf> {
    std::env::var_os("PATH")?
        .to_str()?
        .split(':')
        .map(|d| Path::new(d).join(name))
        .find(|p| p.is_file())
}

/// Pixels close to `c` (the map's MAV markers and labels use the MAV colours).
fn count_color(img: &image::RgbaImage, c: [u8; 3]) -> usize {
    img.pixels()
        .filter(|p| (0..3).all(|k| (p.0[k] as i32 - c[k] as i32).abs() <= 12))
        .count()
}

#[test]
fn the_real_window_shows_a_three_mav_hil_flight() {
    let dir = tempfile::tempdir().unwrap();
    let (_xvfb, display) = start_xvfb();
    let base = free_udp_base();
    let hub = free_loopback_port();
    let _hil = spawn(
        "aircap-hil",
        Command::new(bin("aircap-hil"))
            .current_dir(workspace_root())
            .args(["--mavlink-base-port", &base.to_string()])
            .args(["--zenoh-listen", &hub.to_string()])
            .args(["--gps-fix-after-s", "1", "--camera-size", "320x240"])
            .stdout(Stdio::null())
            .stderr(Stdio::null()),
    );
    std::thread::sleep(Duration::from_millis(1500));
    let mut companions = Vec::new();
    let mut first_cfg = None;
    for i in 1..=3u16 {
        let cfg = companion_config(dir.path(), i, base + 10 * (i - 1), free_loopback_port(), hub);
        first_cfg.get_or_insert(cfg.clone());
        companions.push(spawn(
            "aircap-companion",
            Command::new(bin("aircap-companion"))
                .arg("--config")
                .arg(&cfg)
                .env("RUST_LOG", "warn,zenoh=error")
                .stdout(Stdio::null())
                .stderr(Stdio::inherit()),
        ));
    }

    // The operator (the same client the aircap-gcs CLI uses): take off, follow.
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let connect = format!("tcp/127.0.0.1:{hub}");
    rt.block_on(async {
        let ep = ZenohEndpoints {
            mode: SessionMode::Client,
            listen: vec![],
            connect: vec![connect.clone()],
            multicast_scouting: false,
            gossip: false,
            multicast_interface: None,
            tls: None,
            access_control: None,
            insecure_allow_plain: false,
        };
        let session = open_session(&ep).await.unwrap();
        let op = Operator::new(session, FleetKeys::new("aircap").unwrap()).await.unwrap();
        let t0 = Instant::now();
        while op.discover(Duration::from_secs(1)).await.unwrap().len() < 3 {
            assert!(
                t0.elapsed() < Duration::from_secs(60),
                "the companions never all reported"
            );
        }
        let c = op
            .command(
                CommandKind::Takeoff { altitude_m: 8.0 },
                &[],
                WaitFor::Completed,
                Duration::from_secs(90),
            )
            .await
            .unwrap();
        assert!(c.all_succeeded(), "takeoff: {:?}", c.report());
        let c = op
            .command(
                CommandKind::RecordStart {
                    session: "gui-smoke".into(),
                },
                &[],
                WaitFor::Accepted,
                Duration::from_secs(10),
            )
            .await
            .unwrap();
        assert!(c.all_succeeded(), "record: {:?}", c.report());
        let c = op
            .command(CommandKind::Follow, &[], WaitFor::Accepted, Duration::from_secs(10))
            .await
            .unwrap();
        assert!(c.all_succeeded(), "follow: {:?}", c.report());
    });

    let shot = std::env::var_os("AIRCAP_GUI_SCREENSHOT")
        .map(|p| workspace_root().join(p))
        .unwrap_or_else(|| dir.path().join("gui.png"));
    let _ = std::fs::remove_file(&shot);
    let mut gui = spawn(
        "aircap-gui",
        Command::new(env!("CARGO_BIN_EXE_aircap-gui"))
            .args(["--fleet", "aircap", "--connect", &connect])
            .arg("--geofence-from")
            .arg(first_cfg.as_ref().unwrap())
            .args(["--size", "1600x1000", "--screenshot-after-s", "25"])
            .arg("--screenshot")
            .arg(&shot)
            .env("DISPLAY", &display)
            .env_remove("WAYLAND_DISPLAY")
            .env("LIBGL_ALWAYS_SOFTWARE", "1")
            .stdout(Stdio::null())
            .stderr(Stdio::inherit()),
    );
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = gui.1.try_wait().unwrap() {
            break s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "aircap-gui did not exit after its screenshot"
        );
        std::thread::sleep(Duration::from_millis(200));
    };
    assert!(status.success(), "aircap-gui exited with {status}");
    let img = image::open(&shot)
        .unwrap_or_else(|e| panic!("screenshot {}: {e}", shot.display()))
        .to_rgba8();
    assert!(
        img.width() >= 1200 && img.height() >= 800,
        "{}×{}",
        img.width(),
        img.height()
    );
    // Each MAV's colour (views::style::mav_color) is on screen: markers, labels, panel titles.
    for (mav, c) in [(1, [66, 135, 245]), (2, [245, 130, 48]), (3, [60, 180, 75])] {
        let n = count_color(&img, c);
        assert!(
            n > 50,
            "mav{mav}'s colour {c:?} is on {n} pixels only: {}",
            shot.display()
        );
    }
    for c in companions.iter_mut() {
        assert!(c.1.try_wait().unwrap().is_none(), "{} died during the test", c.0);
    }
}
