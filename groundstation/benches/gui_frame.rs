//! Frame time of the real GUI window (eframe + glow; under Xvfb that is Mesa llvmpipe, i.e.
//! software rendering) with 8 MAVs publishing at full telemetry rate over real Zenoh on
//! loopback: state 10 Hz, detections 15 Hz, person estimate 15 Hz, plan 10 Hz (15 points),
//! heartbeat 1 Hz, calibration 1 Hz, thumbnail 2 Hz (240×180 JPEG) per MAV.
//!
//! Redraws continuously and reports the frame-to-frame interval (the whole frame:
//! egui, tessellation, GL painting, swap) and the time spent in the GUI's own `frame`
//! (pump + layout), median and p99.
//!
//!   cargo bench --workspace --bench gui_frame [-- --seconds 20] [--show-run RUN_DIR]
//!
//! `--show-run` measures the after-the-flight tab on a fitted run (3D view, overlay, plots).
//!
//! Uses `$DISPLAY` when set, otherwise starts `Xvfb` on a free display.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use aircap_groundstation::gui::link::Link;
use aircap_groundstation::gui::{GuiApp, GuiConfig};
use aircap_groundstation::operator::client::wall_now;
use aircap_protocol::camera::Intrinsics;
use aircap_protocol::fixtures::vehicle_state;
use aircap_protocol::frames::{CameraMount, Quat, enu_from_frd_euler};
use aircap_protocol::keys::{FleetKeys, Topic};
use aircap_protocol::{
    BoxDetection, CameraCalibration, Heartbeat, MavId, MissionState, NodeRole, PersonDetections, PersonEstimate,
    PixelRect, PlannedTrajectory, Thumbnail, TrackStatus, TrajectoryPoint, VehicleState,
};
use aircap_transport::{SessionMode, TypedPublisher, ZenohEndpoints, free_loopback_port, open_session};

const MAVS: u16 = 8;

struct Xvfb(Child);
impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn ensure_display() -> Option<Xvfb> {
    if std::env::var_os("DISPLAY").is_some() {
        return None;
    }
    for n in 140..190 {
        if Path::new(&format!("/tmp/.X11-unix/X{n}")).exists() || Path::new(&format!("/tmp/.X{n}-lock")).exists() {
            continue;
        }
        let child = Command::new("Xvfb")
            .args([
                format!(":{n}"),
                "-screen".into(),
                "0".into(),
                "1600x1000x24".into(),
                "-nolisten".into(),
                "tcp".into(),
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("Xvfb not installed (scripts/setup.sh) and no $DISPLAY");
        let t0 = Instant::now();
        while !Path::new(&format!("/tmp/.X11-unix/X{n}")).exists() {
            assert!(t0.elapsed() < Duration::from_secs(10), "Xvfb :{n} did not start");
            std::thread::sleep(Duration::from_millis(100));
        }
        // SAFETY: single-threaded here, before any other thread reads the environment.
        unsafe {
            std::env::set_var("DISPLAY", format!(":{n}"));
            std::env::remove_var("WAYLAND_DISPLAY");
        }
        return Some(Xvfb(child));
    }
    panic!("no free X display");
}

fn thumbnail_jpeg() -> Vec<u8> {
    let img = image::RgbImage::from_fn(240, 180, |x, y| {
        image::Rgb([(x % 256) as u8, (y % 256) as u8, ((x + y) % 256) as u8])
    });
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 60)
        .encode(img.as_raw(), 240, 180, image::ExtendedColorType::Rgb8)
        .unwrap();
    out
}

/// 8 MAVs circling a walking person, publishing every topic the GUI shows at full rate.
async fn publish_fleet(session: zenoh::Session, keys: FleetKeys) {
    let jpeg = Arc::new(thumbnail_jpeg());
    for id in 1..=MAVS {
        let (s, k, jpeg) = (session.clone(), keys.clone(), jpeg.clone());
        tokio::spawn(async move {
            let mav = MavId(id);
            let state = TypedPublisher::<VehicleState>::new(&s, k.mav(mav, Topic::State))
                .await
                .unwrap();
            let det = TypedPublisher::<PersonDetections>::new(&s, k.mav(mav, Topic::Detections))
                .await
                .unwrap();
            let est = TypedPublisher::<PersonEstimate>::new(&s, k.mav(mav, Topic::Estimate))
                .await
                .unwrap();
            let plan = TypedPublisher::<PlannedTrajectory>::new(&s, k.mav(mav, Topic::Plan))
                .await
                .unwrap();
            let hb = TypedPublisher::<Heartbeat>::new(&s, k.mav(mav, Topic::Heartbeat))
                .await
                .unwrap();
            let cal = TypedPublisher::<CameraCalibration>::new(&s, k.mav(mav, Topic::Calibration))
                .await
                .unwrap();
            let th = TypedPublisher::<Thumbnail>::new(&s, k.mav(mav, Topic::Thumbnail))
                .await
                .unwrap();
            let mount = CameraMount::pitched(0.6, 0.0, [0.0; 3]);
            let intrinsics = Intrinsics::from_hfov(640, 480, 70f64.to_radians());
            // 30 Hz base tick: every topic at its own divisor of it.
            let mut tick = tokio::time::interval(Duration::from_millis(1000 / 30));
            let t0 = Instant::now();
            for n in 0u64.. {
                tick.tick().await;
                let t = t0.elapsed().as_secs_f64();
                let person = [3.0 * (0.1 * t).cos(), 3.0 * (0.1 * t).sin(), 0.0];
                let ang = id as f64 / MAVS as f64 * std::f64::consts::TAU + 0.05 * t;
                let pos = [person[0] + 8.0 * ang.cos(), person[1] + 8.0 * ang.sin(), 8.0];
                // Facing the person (NED yaw: from north, clockwise).
                let yaw = (person[0] - pos[0]).atan2(person[1] - pos[1]);
                let att = Quat::from_rot(&enu_from_frd_euler(0.0, 0.0, yaw));
                let now = wall_now();
                if n % 3 == 0 {
                    let _ = state.put(&vehicle_state(mav, now, pos, att)).await;
                    let points = (0..15)
                        .map(|i| TrajectoryPoint {
                            position_enu_m: [pos[0] + 0.1 * i as f64, pos[1], pos[2]],
                            velocity_enu_mps: [1.0, 0.0, 0.0],
                        })
                        .collect();
                    let _ = plan
                        .put(&PlannedTrajectory {
                            mav,
                            stamp: now,
                            dt_s: 0.1,
                            points,
                        })
                        .await;
                }
                if n % 2 == 0 {
                    let pose = mount
                        .camera_pose(&nalgebra::Vector3::from(pos), &att.to_rot().unwrap())
                        .to_wire();
                    let rect = PixelRect {
                        x_min_px: 300.0,
                        y_min_px: 200.0,
                        x_max_px: 340.0,
                        y_max_px: 300.0,
                    };
                    let _ = det
                        .put(&PersonDetections {
                            mav,
                            image_stamp: now,
                            image_seq: n,
                            image_width_px: 640,
                            image_height_px: 480,
                            roi: PixelRect {
                                x_min_px: 200.0,
                                y_min_px: 100.0,
                                x_max_px: 440.0,
                                y_max_px: 400.0,
                            },
                            detections: vec![BoxDetection {
                                rect,
                                score: 0.9,
                                corner_var_px2: [4.0; 4],
                            }],
                            camera_pose: pose,
                            detector: "bench".into(),
                        })
                        .await;
                    let mut cov = [[0.0; 6]; 6];
                    cov[0][0] = 0.3;
                    cov[1][1] = 0.1;
                    cov[0][1] = 0.05;
                    cov[1][0] = 0.05;
                    let _ = est
                        .put(&PersonEstimate {
                            producer: mav,
                            stamp: now,
                            status: TrackStatus::Tracking,
                            position_enu_m: person,
                            velocity_enu_mps: [0.0; 3],
                            covariance: cov,
                            self_offset_enu_m: [0.0; 3],
                            last_update: now,
                        })
                        .await;
                }
                if n % 15 == 0 {
                    let _ = th
                        .put(&Thumbnail {
                            mav,
                            stamp: now,
                            seq: n,
                            source_width_px: 640,
                            source_height_px: 480,
                            width_px: 240,
                            height_px: 180,
                            jpeg: (*jpeg).clone(),
                            roi: None,
                            detections: vec![],
                            detections_stamp: None,
                        })
                        .await;
                }
                if n % 30 == 0 {
                    let _ = hb
                        .put(&Heartbeat {
                            node: format!("mav{id}"),
                            role: NodeRole::Companion,
                            mav: Some(mav),
                            stamp: now,
                            uptime_s: t,
                            mission: Some(MissionState::Following),
                            recording: true,
                            alerts: vec![],
                            recorder: Some(aircap_protocol::RecorderStatus {
                                frames_recorded: n,
                                frames_dropped: 0,
                                free_disk_bytes: Some(50_000_000_000),
                            }),
                            health: Some(aircap_protocol::HealthReport {
                                window_s: 0.5,
                                detector_hz: Some(8.0),
                                data_age_s: Some(0.3),
                                frames_captured: 15,
                                frames_recorded: 15,
                                ..Default::default()
                            }),
                        })
                        .await;
                    let _ = cal
                        .put(&CameraCalibration {
                            mav,
                            camera: "cam0".into(),
                            intrinsics,
                            mount,
                        })
                        .await;
                }
            }
        });
    }
}

struct Stats {
    intervals: Vec<Duration>,
    inside: Vec<Duration>,
    /// eframe's `cpu_usage` of the previous frame: `ui`, tessellation and painting, without
    /// waiting for vsync.
    cpu: Vec<Duration>,
}

struct BenchApp {
    gui: GuiApp,
    /// `--empty`: draw one label instead of the GUI (the cost of eframe + GL + swap alone).
    empty: bool,
    last: Option<Instant>,
    start: Instant,
    warmup: Duration,
    measure: Duration,
    stats: Arc<Mutex<Stats>>,
}

impl eframe::App for BenchApp {
    fn clear_color(&self, visuals: &egui::Visuals) -> [f32; 4] {
        eframe::App::clear_color(&self.gui, visuals)
    }

    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        let t = Instant::now();
        if self.empty {
            ui.label("empty frame");
        } else {
            self.gui.frame(ui);
        }
        let inside = t.elapsed();
        let since = t.duration_since(self.start);
        if since > self.warmup {
            let mut s = self.stats.lock().unwrap();
            if let Some(l) = self.last {
                s.intervals.push(t - l);
            }
            s.inside.push(inside);
            if let Some(c) = frame.info().cpu_usage {
                s.cpu.push(Duration::from_secs_f32(c.max(0.0)));
            }
        }
        self.last = Some(t);
        if since > self.warmup + self.measure {
            ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
        }
        ui.ctx().request_repaint();
    }
}

fn pct(v: &mut [Duration], p: f64) -> f64 {
    v.sort();
    if v.is_empty() {
        return f64::NAN;
    }
    let i = ((v.len() - 1) as f64 * p).round() as usize;
    v[i].as_secs_f64() * 1e3
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seconds: f64 = args
        .iter()
        .position(|a| a == "--seconds")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(20.0);
    // `--show-run DIR`: measure the after-the-flight tab on a fitted run instead (the fleet
    // still publishes at full rate underneath).
    let show_run = args
        .iter()
        .position(|a| a == "--show-run")
        .and_then(|i| args.get(i + 1))
        .map(std::path::PathBuf::from);
    let no_vsync = args.iter().any(|a| a == "--no-vsync");
    let empty = args.iter().any(|a| a == "--empty");
    // `--size WxH`: the window's inner size in points (default 1440x900).
    let size: [f32; 2] = args
        .iter()
        .position(|a| a == "--size")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.split_once('x'))
        .and_then(|(w, h)| Some([w.parse().ok()?, h.parse().ok()?]))
        .unwrap_or([1440.0, 900.0]);
    let tab = if show_run.is_some() { "after the flight" } else { "live" };
    let _xvfb = ensure_display();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let port = free_loopback_port();
    let keys = FleetKeys::new("bench").unwrap();
    let hub = rt.block_on(open_session(&ZenohEndpoints::loopback(port, &[]))).unwrap();
    rt.spawn(publish_fleet(hub.clone(), keys.clone()));

    let zenoh = ZenohEndpoints {
        mode: SessionMode::Client,
        listen: vec![],
        connect: vec![format!("tcp/127.0.0.1:{port}")],
        multicast_scouting: false,
        gossip: false,
        multicast_interface: None,
        tls: None,
        access_control: None,
        insecure_allow_plain: false,
    };
    let stats = Arc::new(Mutex::new(Stats {
        intervals: vec![],
        inside: vec![],
        cpu: vec![],
    }));
    let st = stats.clone();
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default().with_inner_size(size),
        renderer: eframe::Renderer::Glow,
        // `--no-vsync`: draw as fast as possible (the interval is then the frame's own cost).
        glow_options: eframe::egui_glow::GlowConfiguration {
            vsync: !no_vsync,
            ..Default::default()
        },
        // As the GUI's own window (gui::run): `--dithering` turns it back on to compare.
        dithering: args.iter().any(|a| a == "--dithering"),
        ..Default::default()
    };
    eframe::run_native(
        "aircap-gui-bench",
        options,
        Box::new(move |cc| {
            let ctx = cc.egui_ctx.clone();
            let link = Link::start(zenoh.clone(), keys.clone(), Arc::new(move || ctx.request_repaint()))?;
            let mut config = GuiConfig::new("bench", zenoh);
            config.geofence = Some(aircap_groundstation::gui::model::Geofence::Cylinder { radius_m: 40.0 });
            config.show_run = show_run.clone();
            Ok(Box::new(BenchApp {
                gui: GuiApp::new(config, Some(link))?,
                empty,
                last: None,
                start: Instant::now(),
                warmup: Duration::from_secs(5),
                measure: Duration::from_secs_f64(seconds),
                stats: st,
            }))
        }),
    )
    .expect("the bench window");
    let mut s = stats.lock().unwrap();
    let n = s.intervals.len();
    let (med, p99) = (pct(&mut s.intervals, 0.5), pct(&mut s.intervals, 0.99));
    let (imed, ip99) = (pct(&mut s.inside, 0.5), pct(&mut s.inside, 0.99));
    let (cmed, cp99) = (pct(&mut s.cpu, 0.5), pct(&mut s.cpu, 0.99));
    let renderer = std::env::var("LIBGL_ALWAYS_SOFTWARE")
        .map(|_| "forced software")
        .unwrap_or("default GL");
    let vsync = if no_vsync { "vsync off" } else { "vsync on" };
    let what = if empty { "empty frame (one label)" } else { tab };
    println!(
        "gui_frame: {MAVS} MAVs at full telemetry rate, {what}, {}x{} window, {n} frames over {seconds} s ({renderer}, {vsync})",
        size[0], size[1]
    );
    println!(
        "  frame interval: median {med:.2} ms ({:.0} fps), p99 {p99:.2} ms",
        1e3 / med
    );
    println!("  GuiApp::frame (pump + layout): median {imed:.2} ms, p99 {ip99:.2} ms");
    println!("  whole frame CPU (ui + tessellation + painting): median {cmed:.2} ms, p99 {cp99:.2} ms");
}
