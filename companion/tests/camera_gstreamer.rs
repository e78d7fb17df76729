//! GStreamer sources with real pipelines: `videotestsrc` into the appsink, a video file this
//! test writes with GStreamer (jpegenc + avimux, from gst-plugins-good) read back through
//! the `video_file` source, JPEG passthrough, and the error paths.
#![cfg(feature = "gstreamer")]

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use aircap_companion::camera::gst::{GstCamera, GstSpec, frames_missing};
use aircap_companion::camera::{CameraError, CameraSource, CapturedFrame};
use aircap_protocol::ImageEncoding;
use gstreamer as gst;
use gstreamer::prelude::*;

/// A hang guard only (the tests assert counts and contents, never speed).
const HANG_GUARD: Duration = Duration::from_secs(60);

struct Run {
    frames: Vec<CapturedFrame>,
    result: Result<(), CameraError>,
    dropped: u64,
}

async fn run_to_end(cam: GstCamera, channel_len: usize) -> Run {
    let (tx, mut rx) = tokio::sync::mpsc::channel(channel_len);
    let dropped = Arc::new(AtomicU64::new(0));
    let task = tokio::spawn(Box::new(cam).run(tx, dropped.clone()));
    let mut frames = Vec::new();
    // The channel closes when the source ends (its thread drops the sender).
    while let Some(f) = tokio::time::timeout(HANG_GUARD, rx.recv()).await.expect("source hung") {
        frames.push(f);
    }
    let result = tokio::time::timeout(HANG_GUARD, task)
        .await
        .expect("source task hung")
        .expect("source task panicked");
    Run {
        frames,
        result,
        dropped: dropped.load(Ordering::Relaxed),
    }
}

fn launch(p: &str) -> GstCamera {
    GstCamera {
        spec: GstSpec::Launch(p.into()),
        expected_size_px: None,
    }
}

fn wall_now_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as i64
}

fn reason(e: CameraError) -> (String, String) {
    match e {
        CameraError::Source { source_name, reason } => (source_name, reason),
    }
}

/// Write a Motion-JPEG AVI of `frames` solid-colour frames with GStreamer itself.
fn write_avi(path: &Path, frames: u32, fps: u32, rgb: u32) {
    gst::init().unwrap();
    let p = gst::parse::launch(&format!(
        "videotestsrc num-buffers={frames} pattern=solid-color foreground-color={:#010x} ! \
         video/x-raw,width=64,height=48,framerate={fps}/1 ! jpegenc ! avimux ! filesink name=out",
        0xff00_0000u32 | rgb
    ))
    .unwrap()
    .downcast::<gst::Pipeline>()
    .unwrap();
    p.by_name("out")
        .unwrap()
        .set_property("location", path.to_str().unwrap());
    p.set_state(gst::State::Playing).unwrap();
    let bus = p.bus().unwrap();
    let msg = bus
        .timed_pop_filtered(
            gst::ClockTime::from_seconds(60),
            &[gst::MessageType::Eos, gst::MessageType::Error],
        )
        .expect("writer pipeline hung");
    if let gst::MessageView::Error(e) = msg.view() {
        panic!("writing the test video failed: {}", e.error());
    }
    p.set_state(gst::State::Null).unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn videotestsrc_frames_arrive_with_size_pattern_and_monotonic_stamps() {
    let before = wall_now_ns();
    let run = run_to_end(
        launch(
            "videotestsrc num-buffers=10 pattern=solid-color foreground-color=0xff204060 ! \
             video/x-raw,format=RGB,width=64,height=48,framerate=30/1 ! appsink name=aircap",
        ),
        64,
    )
    .await;
    run.result.unwrap();
    assert_eq!(run.frames.len(), 10);
    assert_eq!(run.dropped, 0);
    for (i, f) in run.frames.iter().enumerate() {
        assert_eq!(f.seq, i as u64);
        assert_eq!((f.width_px, f.height_px, f.encoding), (64, 48, ImageEncoding::Rgb8));
        assert_eq!(f.data.len(), 64 * 48 * 3);
        assert!(f.data.chunks_exact(3).all(|p| p == [0x20, 0x40, 0x60]), "solid colour");
    }
    // Stamps: UNIX time, near now, one frame interval (33.3 ms on the pipeline clock) apart.
    let first = run.frames[0].stamp.as_nanos();
    assert!(
        (first - before).abs() < 10_000_000_000,
        "first stamp {first} vs now {before}"
    );
    for w in run.frames.windows(2) {
        let dt = w[1].stamp.as_nanos() - w[0].stamp.as_nanos();
        assert!((dt - 33_333_333).abs() < 1_000_000, "frame interval {dt} ns");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_video_file_written_by_gstreamer_reads_back_frame_for_frame() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("clip with spaces.avi");
    write_avi(&path, 25, 25, 0xc08040);
    for realtime in [false, true] {
        let run = run_to_end(
            GstCamera {
                spec: GstSpec::VideoFile {
                    path: path.clone(),
                    realtime,
                },
                expected_size_px: Some((64, 48)),
            },
            // Non-realtime waits for room: a 2-slot channel must still lose nothing.
            if realtime { 64 } else { 2 },
        )
        .await;
        run.result.unwrap();
        assert_eq!(run.frames.len(), 25, "realtime={realtime}");
        assert_eq!(run.dropped, 0);
        for f in &run.frames {
            assert_eq!((f.width_px, f.height_px, f.encoding), (64, 48, ImageEncoding::Rgb8));
            let mid = ((24 * 64 + 32) * 3) as usize;
            let px = &f.data[mid..mid + 3];
            // Through 4:2:0 YUV and JPEG and back: near, not exact (channel order is what counts).
            for (got, want) in px.iter().zip([0xc0u8, 0x80, 0x40]) {
                assert!((*got as i32 - want as i32).abs() <= 16, "JPEG colour {px:?}");
            }
        }
        // Media time: 40 ms apart, whatever the read speed.
        for w in run.frames.windows(2) {
            let dt = w[1].stamp.as_nanos() - w[0].stamp.as_nanos();
            assert!((dt - 40_000_000).abs() < 1_000_000, "frame interval {dt} ns");
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn jpeg_from_the_pipeline_passes_through_untouched() {
    let run = run_to_end(
        launch(
            "videotestsrc num-buffers=3 ! video/x-raw,width=64,height=48,framerate=30/1 ! jpegenc ! appsink name=aircap",
        ),
        8,
    )
    .await;
    run.result.unwrap();
    assert_eq!(run.frames.len(), 3);
    for f in &run.frames {
        assert_eq!((f.width_px, f.height_px, f.encoding), (64, 48, ImageEncoding::Jpeg));
        assert_eq!(&f.data[..2], &[0xFF, 0xD8], "JPEG SOI");
        let img = image::load_from_memory(&f.data).unwrap();
        assert_eq!((img.width(), img.height()), (64, 48));
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dropping_the_consumer_stops_a_live_pipeline() {
    let (tx, mut rx) = tokio::sync::mpsc::channel(4);
    let cam = launch(
        "videotestsrc is-live=true ! video/x-raw,format=RGB,width=32,height=24,framerate=30/1 ! appsink name=aircap",
    );
    let task = tokio::spawn(Box::new(cam).run(tx, Arc::new(AtomicU64::new(0))));
    for _ in 0..3 {
        let f = tokio::time::timeout(HANG_GUARD, rx.recv()).await.unwrap().unwrap();
        assert_eq!((f.width_px, f.height_px), (32, 24));
    }
    drop(rx);
    tokio::time::timeout(HANG_GUARD, task).await.unwrap().unwrap().unwrap();
}

#[tokio::test]
async fn malformed_pipelines_are_clear_errors() {
    let cases = [
        ("videotestsrc ! ! appsink name=aircap", "invalid pipeline"),
        ("no_such_element_aircap ! appsink name=aircap", "no_such_element_aircap"),
        ("videotestsrc ! fakesink", "appsink name=aircap"),
        ("videotestsrc ! fakesink name=aircap", "not an appsink"),
    ];
    for (p, want) in cases {
        let run = run_to_end(launch(p), 4).await;
        let (name, why) = reason(run.result.unwrap_err());
        assert_eq!(name, format!("gstreamer:{p}"));
        assert!(why.contains(want), "{p}: {why}");
        assert!(run.frames.is_empty());
    }
}

#[tokio::test]
async fn a_missing_video_file_is_an_error_naming_the_path() {
    let path = Path::new("/nonexistent-aircap/flight.mp4");
    let run = run_to_end(
        GstCamera {
            spec: GstSpec::VideoFile {
                path: path.into(),
                realtime: false,
            },
            expected_size_px: None,
        },
        4,
    )
    .await;
    let (name, why) = reason(run.result.unwrap_err());
    assert_eq!(name, path.display().to_string());
    assert!(why.contains("No such file"), "{why}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_undecodable_file_ends_with_gstreamers_message() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("garbage.mp4");
    // Binary noise (not text, which typefind reports differently).
    std::fs::write(
        &path,
        (0..4096u32).map(|i| ((i * 37 + 11) % 256) as u8).collect::<Vec<_>>(),
    )
    .unwrap();
    let run = run_to_end(
        GstCamera {
            spec: GstSpec::VideoFile {
                path: path.clone(),
                realtime: false,
            },
            expected_size_px: None,
        },
        4,
    )
    .await;
    let (name, why) = reason(run.result.unwrap_err());
    assert_eq!(name, format!("video_file:{}", path.display()));
    // typefind inside decodebin posts the error; the element path comes with it.
    assert!(why.contains("Could not determine type of stream"), "{why}");
    assert!(why.contains("typefind"), "{why}");
    assert!(run.frames.is_empty());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_frame_size_other_than_the_calibration_is_an_error() {
    let mut cam =
        launch("videotestsrc num-buffers=2 ! video/x-raw,format=RGB,width=64,height=48 ! appsink name=aircap");
    cam.expected_size_px = Some((640, 480));
    let run = run_to_end(cam, 4).await;
    let (_, why) = reason(run.result.unwrap_err());
    assert!(why.contains("64×48") && why.contains("640×480"), "{why}");
}

#[test]
fn offset_gaps_count_the_frames_the_appsink_dropped() {
    assert_eq!(frames_missing(None, 7), 0);
    assert_eq!(frames_missing(Some(7), 8), 0);
    assert_eq!(frames_missing(Some(7), 11), 3);
    // Restarted or seeked: nothing counted.
    assert_eq!(frames_missing(Some(7), 0), 0);
    assert_eq!(frames_missing(Some(7), 7), 0);
}
