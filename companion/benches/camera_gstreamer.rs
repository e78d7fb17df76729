//! GStreamer source throughput at 640×480 RGB, and the V4L2 YUYV→RGB conversion cost.
//! Plain binary: `cargo bench -p aircap-companion --bench camera_gstreamer`.
//!
//! Prints frames/s and process CPU use (user+system time over wall time; 100 % = one core)
//! for: `videotestsrc` straight into the appsink, and an MJPEG AVI (written first with
//! GStreamer) decoded through the `video_file` source as fast as the consumer takes frames.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use aircap_companion::camera::gst::{GstCamera, GstSpec};
use aircap_companion::camera::yuyv::yuyv_to_rgb8;
use aircap_companion::camera::{CameraSource, CapturedFrame};
use gstreamer as gst;
use gstreamer::prelude::*;

const W: u32 = 640;
const H: u32 = 480;

fn cpu_s() -> f64 {
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: a valid rusage out-pointer.
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(u.ru_utime) + tv(u.ru_stime)
}

struct Measured {
    frames: usize,
    dropped: u64,
    wall_s: f64,
    cpu_s: f64,
}

fn measure(rt: &tokio::runtime::Runtime, cam: GstCamera) -> Measured {
    rt.block_on(async move {
        let (tx, mut rx) = tokio::sync::mpsc::channel::<CapturedFrame>(16);
        let dropped = Arc::new(AtomicU64::new(0));
        let (c0, t0) = (cpu_s(), Instant::now());
        let task = tokio::spawn(Box::new(cam).run(tx, dropped.clone()));
        let mut frames = 0usize;
        let mut bytes = 0usize;
        while let Some(f) = rx.recv().await {
            frames += 1;
            bytes += f.data.len();
        }
        task.await.expect("task").expect("source");
        assert!(bytes >= frames * (W * H * 3) as usize);
        Measured {
            frames,
            dropped: dropped.load(Ordering::Relaxed),
            wall_s: t0.elapsed().as_secs_f64(),
            cpu_s: cpu_s() - c0,
        }
    })
}

fn report(name: &str, m: &Measured) {
    println!(
        "{name:<44} {:>5} frames ({} dropped)  {:>7.1} frames/s  CPU {:>5.1} %  {:>6.2} ms CPU/frame",
        m.frames,
        m.dropped,
        m.frames as f64 / m.wall_s,
        100.0 * m.cpu_s / m.wall_s,
        1e3 * m.cpu_s / m.frames.max(1) as f64
    );
}

fn write_mjpeg_avi(path: &std::path::Path, frames: u32) {
    let p = gst::parse::launch(&format!(
        "videotestsrc num-buffers={frames} pattern=ball ! video/x-raw,width={W},height={H},framerate=30/1 ! jpegenc quality=90 ! avimux ! filesink name=out"
    ))
    .expect("writer pipeline")
    .downcast::<gst::Pipeline>()
    .expect("pipeline");
    p.by_name("out")
        .expect("filesink")
        .set_property("location", path.to_str().expect("utf-8 path"));
    p.set_state(gst::State::Playing).expect("play");
    let bus = p.bus().expect("bus");
    let msg = bus
        .timed_pop_filtered(
            gst::ClockTime::from_seconds(120),
            &[gst::MessageType::Eos, gst::MessageType::Error],
        )
        .expect("writer hung");
    assert!(matches!(msg.view(), gst::MessageView::Eos(_)), "writing the AVI failed");
    p.set_state(gst::State::Null).expect("stop");
}

fn main() {
    gst::init().expect("GStreamer init");
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .expect("runtime");
    let n = 600;

    let m = measure(
        &rt,
        GstCamera {
            spec: GstSpec::Launch(format!(
                "videotestsrc num-buffers={n} pattern=ball ! video/x-raw,format=RGB,width={W},height={H},framerate=30/1 ! appsink name=aircap sync=false"
            )),
            expected_size_px: Some((W, H)),
        },
    );
    report("videotestsrc → appsink (RGB, unsynced)", &m);

    let m = measure(
        &rt,
        GstCamera {
            spec: GstSpec::Launch(format!(
                "videotestsrc num-buffers=150 pattern=ball ! video/x-raw,format=RGB,width={W},height={H},framerate=30/1 ! appsink name=aircap"
            )),
            expected_size_px: Some((W, H)),
        },
    );
    report("videotestsrc → appsink (RGB, 30 fps realtime)", &m);

    let dir = tempfile::tempdir().expect("tempdir");
    let avi = dir.path().join("bench.avi");
    write_mjpeg_avi(&avi, n);
    let m = measure(
        &rt,
        GstCamera {
            spec: GstSpec::VideoFile {
                path: avi.clone(),
                realtime: false,
            },
            expected_size_px: Some((W, H)),
        },
    );
    report("video_file MJPEG AVI → RGB (as fast as taken)", &m);

    // YUYV → RGB for one 640×480 frame (the V4L2 raw path's per-frame cost).
    let yuyv: Vec<u8> = (0..(W * H * 2) as usize).map(|i| (i * 7 % 251) as u8).collect();
    let reps = 200;
    let (c0, t0) = (cpu_s(), Instant::now());
    let mut sum = 0u64;
    for _ in 0..reps {
        let rgb = yuyv_to_rgb8(&yuyv, W, H, (W * 2) as usize).expect("convert");
        sum += rgb[rgb.len() / 2] as u64;
    }
    let wall = t0.elapsed().as_secs_f64();
    println!(
        "{:<44} {:>7.2} ms/frame wall, {:>6.2} ms CPU/frame (checksum {sum})",
        "yuyv_to_rgb8 640×480",
        1e3 * wall / reps as f64,
        1e3 * (cpu_s() - c0) / reps as f64
    );
}
