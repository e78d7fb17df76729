//! Setpoint streaming rate and jitter of the autopilot link against a real `aircap-hil`
//! process over loopback UDP (no rendering, no Zenoh).
//!
//! `cargo build -p aircap-hil --bin aircap-hil && cargo bench -p aircap-companion --bench setpoint_rate`
//! (the hil binary is looked up next to the bench's profile dir, then in target/debug;
//! `AIRCAP_HIL_BIN=/path` overrides). `SETPOINT_BENCH_S` sets the measured span (default 20 s).

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use aircap_companion::autopilot::link::AutopilotLink;
use aircap_companion::config::AutopilotConfig;
use aircap_companion::safety::Setpoint;
use aircap_protocol::MavId;
use aircap_protocol::geodesy::{FleetOrigin, Geodetic};

struct Kill(Child);
impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn hil_bin() -> anyhow::Result<PathBuf> {
    if let Ok(p) = std::env::var("AIRCAP_HIL_BIN") {
        return Ok(PathBuf::from(p));
    }
    let exe = std::env::current_exe()?;
    let profile_dir = exe
        .parent()
        .and_then(|d| d.parent())
        .ok_or_else(|| anyhow::anyhow!("bench binary not in target/<profile>/deps"))?;
    let candidates = [
        profile_dir.join("aircap-hil"),
        profile_dir.with_file_name("debug").join("aircap-hil"),
    ];
    candidates
        .iter()
        .find(|p| p.is_file())
        .cloned()
        .ok_or_else(|| anyhow::anyhow!("aircap-hil not built: cargo build -p aircap-hil --bin aircap-hil"))
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn main() -> anyhow::Result<()> {
    let span_s: f64 = std::env::var("SETPOINT_BENCH_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20.0);
    // Free loopback ports for the scenario's three MAVs (only MAV 1 is driven).
    let mut ports = Vec::new();
    for _ in 0..3 {
        let s = std::net::UdpSocket::bind("127.0.0.1:0")?;
        ports.push(s.local_addr()?.port());
    }
    let port = ports[0];
    let _hil = Kill(
        Command::new(hil_bin()?)
            .args(["--no-zenoh", "--no-render", "--gps-fix-after-s", "0.5"])
            .args(
                ports
                    .iter()
                    .enumerate()
                    .flat_map(|(i, p)| ["--mavlink".to_string(), format!("{}=udpin:127.0.0.1:{p}", i + 1)]),
            )
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()?,
    );
    let rate_hz = 20.0;
    let cfg = AutopilotConfig {
        endpoint: format!("udpout:127.0.0.1:{port}"),
        system_id: 1,
        autopilot_component_id: 1,
        component_id: 191,
        heartbeat_timeout_s: 3.0,
        command_timeout_s: 1.0,
        command_attempts: 3,
        arm_timeout_s: 10.0,
        arm_retry_interval_s: 0.5,
        setpoint_rate_hz: rate_hz,
        position_rate_hz: 100.0,
        status_rate_hz: 5.0,
        signing: None,
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    rt.block_on(async move {
        let origin = FleetOrigin::new(Geodetic::new(47.397742, 8.545594, 488.0));
        let (link, _tasks) = AutopilotLink::start(cfg, MavId(1), origin).map_err(anyhow::Error::msg)?;
        let t0 = Instant::now();
        // Wait for the position stream (the local frame the setpoints are expressed in).
        let mut first_sent = None;
        let sp = Setpoint {
            position_enu_m: [0.0, -8.0, 8.0],
            velocity_enu_mps: [0.0; 3],
            yaw_ned_rad: 0.0,
        };
        // Refresh the setpoint like the daemon's control loop (20 Hz), measure the streamer.
        let mut control = tokio::time::interval(Duration::from_millis(50));
        loop {
            control.tick().await;
            link.set_setpoint(Some(sp));
            let st = link.setpoint_stats();
            if first_sent.is_none() && st.sent > 0 {
                first_sent = Some((Instant::now(), st.sent, st.intervals_s.len()));
                eprintln!("streaming after {:.1} s", t0.elapsed().as_secs_f64());
            }
            if let Some((t, _, _)) = first_sent
                && t.elapsed().as_secs_f64() >= span_s
            {
                break;
            }
            if first_sent.is_none() && t0.elapsed().as_secs_f64() > 30.0 {
                anyhow::bail!("no setpoint streamed within 30 s (no position from the hil?)");
            }
        }
        let Some((t_first, sent0, skip)) = first_sent else {
            anyhow::bail!("never streamed")
        };
        let st = link.setpoint_stats();
        let elapsed_s = t_first.elapsed().as_secs_f64();
        let mut iv: Vec<f64> = st.intervals_s[skip..].to_vec();
        let n = iv.len() as f64;
        let mean = iv.iter().sum::<f64>() / n;
        let sd = (iv.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        iv.sort_by(f64::total_cmp);
        let period = 1.0 / rate_hz;
        println!("setpoint streaming at a configured {rate_hz} Hz over {elapsed_s:.1} s:");
        println!(
            "  sent {} ({:.2} Hz), interval mean {:.3} ms, sd {:.3} ms",
            st.sent - sent0,
            (st.sent - sent0) as f64 / elapsed_s,
            mean * 1e3,
            sd * 1e3
        );
        println!(
            "  interval min {:.3} / p50 {:.3} / p99 {:.3} / max {:.3} ms; jitter |Δ−{:.0} ms| p99 {:.3} ms",
            iv[0] * 1e3,
            percentile(&iv, 0.5) * 1e3,
            percentile(&iv, 0.99) * 1e3,
            iv[iv.len() - 1] * 1e3,
            period * 1e3,
            {
                let mut j: Vec<f64> = iv.iter().map(|x| (x - period).abs()).collect();
                j.sort_by(f64::total_cmp);
                percentile(&j, 0.99) * 1e3
            }
        );
        Ok(())
    })
}
