//! Recording load: 640×480 RGB images at 40 Hz plus vehicle states at 100 Hz, paced in real
//! time for `RECORDING_BENCH_S` seconds (default 20), with the default recorder options
//! (the config's: 1 encoder thread, queue of 16). Prints the process CPU time (user + sys)
//! per recorded second, images written and dropped.
//!
//! `cargo bench -p aircap-companion --bench recording_load`

use std::time::{Duration, Instant};

use aircap_companion::camera::CapturedFrame;
use aircap_companion::recording::{Recorder, RecorderOptions};
use aircap_protocol::camera::Intrinsics;
use aircap_protocol::frames::{CameraMount, Quat};
use aircap_protocol::*;

/// (user, sys) CPU seconds of this process, from /proc/self/stat (Linux).
fn cpu_s() -> anyhow::Result<(f64, f64)> {
    let stat = std::fs::read_to_string("/proc/self/stat")?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = stat
        .rsplit_once(')')
        .map(|(_, r)| r)
        .ok_or_else(|| anyhow::anyhow!("odd /proc/self/stat"))?;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tck = clock_ticks_per_s();
    let u: f64 = f.get(11).ok_or_else(|| anyhow::anyhow!("no utime"))?.parse()?;
    let s: f64 = f.get(12).ok_or_else(|| anyhow::anyhow!("no stime"))?.parse()?;
    Ok((u / tck, s / tck))
}

fn clock_ticks_per_s() -> f64 {
    std::process::Command::new("getconf")
        .arg("CLK_TCK")
        .output()
        .ok()
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(100.0)
}

fn state(t: Timestamp) -> VehicleState {
    aircap_protocol::fixtures::vehicle_state(MavId(1), t, [1.0, 2.0, 8.0], Quat::IDENTITY)
}

/// A textured 640×480 frame (gradients plus pseudo-random grain, like grass under a sky),
/// so the JPEG encoder does realistic work.
fn texture(seq: u64) -> Vec<u8> {
    let (w, h) = (640u64, 480u64);
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15 ^ seq;
    let mut out = Vec::with_capacity((w * h * 3) as usize);
    for r in 0..h {
        for c in 0..w {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let grain = (x % 40) as u8;
            if r < h / 3 {
                out.extend_from_slice(&[120 + (r / 4) as u8, 160 + (r / 4) as u8, 230]);
            } else {
                let g = 90 + ((c + seq * 3) % 64) as u8 / 2 + grain;
                out.extend_from_slice(&[40 + grain / 2, g, 30 + grain / 3]);
            }
        }
    }
    out
}

fn main() -> anyhow::Result<()> {
    let span_s: f64 = std::env::var("RECORDING_BENCH_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20.0);
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("bench.mcap");
    let frames: Vec<Vec<u8>> = (0..8).map(texture).collect();
    let calib = CameraCalibration {
        mav: MavId(1),
        camera: "cam0".into(),
        intrinsics: Intrinsics::from_hfov(640, 480, 70f64.to_radians()),
        mount: CameraMount::pitched(45f64.to_radians(), 0.0, [0.15, 0.0, 0.08]),
    };
    let opts = RecorderOptions::default();
    println!(
        "recording 640×480 @ 40 Hz + states @ 100 Hz for {span_s} s, {} encoder thread(s), jpeg quality {}",
        opts.encoder_threads, opts.jpeg_quality
    );
    let rec = Recorder::start(&path, &opts, Some(&calib)).map_err(|e| anyhow::anyhow!("{e}"))?;
    let (u0, s0) = cpu_s()?;
    let start = Instant::now();
    let t0 = Timestamp::from_secs_f64(1_700_000_000.0);
    let (mut images, mut states) = (0u64, 0u64);
    // A 400 Hz scheduler: every 10th tick an image (40 Hz), every 4th a state (100 Hz).
    let mut tick = 0u64;
    let mut copy_s = 0.0;
    while start.elapsed().as_secs_f64() < span_s {
        let now = t0.plus_secs(tick as f64 / 400.0);
        if tick.is_multiple_of(10) {
            // The frame copy stands for the camera delivering a buffer; timed to subtract.
            let c = Instant::now();
            let data = frames[(images % 8) as usize].clone();
            copy_s += c.elapsed().as_secs_f64();
            rec.record_image(
                &CapturedFrame {
                    stamp: now,
                    seq: images,
                    width_px: 640,
                    height_px: 480,
                    encoding: ImageEncoding::Rgb8,
                    data,
                    truth: None,
                },
                "cam0",
            );
            images += 1;
        }
        if tick.is_multiple_of(4) {
            rec.record_vehicle_state(&state(now));
            states += 1;
        }
        tick += 1;
        let due = Duration::from_secs_f64(tick as f64 / 400.0);
        if let Some(wait) = due.checked_sub(start.elapsed()) {
            std::thread::sleep(wait);
        }
    }
    let recorded_s = start.elapsed().as_secs_f64();
    let summary = rec.stop().map_err(|e| anyhow::anyhow!("{e}"))?;
    let (u1, s1) = cpu_s()?;
    let size_mb = std::fs::metadata(&path)?.len() as f64 / 1e6;
    let (user, sys) = (u1 - u0, s1 - s0);
    println!(
        "  handed {images} images, {states} states in {recorded_s:.1} s; written {} images, {} messages; dropped {} images, {} messages",
        summary.images, summary.messages, summary.images_dropped, summary.messages_dropped
    );
    println!(
        "  CPU user {user:.2} s + sys {sys:.2} s = {:.3} CPU-s per recorded second ({:.0} % of one core); frame copies {:.3} s of it",
        (user + sys) / recorded_s,
        100.0 * (user + sys) / recorded_s,
        copy_s
    );
    println!("  file {size_mb:.1} MB ({:.2} MB/s)", size_mb / recorded_s);
    Ok(())
}
