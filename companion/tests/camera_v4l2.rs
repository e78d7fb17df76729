//! V4L2 source without hardware: the ABI mirrors against the installed kernel header
//! (compiled with the system C compiler), the pure negotiation decisions, and the real
//! open/QUERYCAP error paths on files that are not cameras.

use std::collections::HashMap;
use std::mem::{offset_of, size_of};
use std::path::Path;
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::AtomicU64;

use aircap_companion::camera::v4l2::abi::{self, *};
use aircap_companion::camera::v4l2::negotiate::{
    self, BufferClock, CaptureFormat, FormatPreference, NegotiationError, buffer_clock, capture_monotonic_ns,
    check_capabilities, check_negotiated, choose_format, frame_interval,
};
use aircap_companion::camera::v4l2::{DeviceRequest, V4l2Camera, V4l2Device};
use aircap_companion::camera::{CameraError, CameraSource};

const HEADER_PROBE: &str = r#"
#include <stdio.h>
#include <stddef.h>
#include <linux/videodev2.h>
#define V(x) printf(#x " %llu\n", (unsigned long long)(x));
int main(void) {
  V(VIDIOC_QUERYCAP) V(VIDIOC_ENUM_FMT) V(VIDIOC_S_FMT) V(VIDIOC_REQBUFS) V(VIDIOC_QUERYBUF)
  V(VIDIOC_QBUF) V(VIDIOC_DQBUF) V(VIDIOC_STREAMON) V(VIDIOC_STREAMOFF) V(VIDIOC_G_PARM)
  V(VIDIOC_S_PARM)
  V(V4L2_CAP_VIDEO_CAPTURE) V(V4L2_CAP_STREAMING) V(V4L2_CAP_DEVICE_CAPS) V(V4L2_CAP_TIMEPERFRAME)
  V(V4L2_BUF_TYPE_VIDEO_CAPTURE) V(V4L2_MEMORY_MMAP) V(V4L2_FIELD_ANY)
  V(V4L2_BUF_FLAG_ERROR) V(V4L2_BUF_FLAG_TIMESTAMP_MASK) V(V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC)
  V(V4L2_BUF_FLAG_TSTAMP_SRC_MASK) V(V4L2_BUF_FLAG_TSTAMP_SRC_SOE)
  V(V4L2_PIX_FMT_MJPEG) V(V4L2_PIX_FMT_JPEG) V(V4L2_PIX_FMT_YUYV)
  V(sizeof(struct v4l2_capability)) V(sizeof(struct v4l2_fmtdesc)) V(sizeof(struct v4l2_pix_format))
  V(sizeof(struct v4l2_format)) V(sizeof(struct v4l2_requestbuffers)) V(sizeof(struct v4l2_buffer))
  V(sizeof(struct v4l2_streamparm)) V(sizeof(struct v4l2_captureparm))
  V(offsetof(struct v4l2_capability, capabilities)) V(offsetof(struct v4l2_capability, device_caps))
  V(offsetof(struct v4l2_fmtdesc, pixelformat))
  V(offsetof(struct v4l2_format, fmt)) V(offsetof(struct v4l2_pix_format, bytesperline))
  V(offsetof(struct v4l2_pix_format, xfer_func))
  V(offsetof(struct v4l2_buffer, flags)) V(offsetof(struct v4l2_buffer, timestamp))
  V(offsetof(struct v4l2_buffer, sequence)) V(offsetof(struct v4l2_buffer, m))
  V(offsetof(struct v4l2_buffer, length)) V(offsetof(struct v4l2_buffer, request_fd))
  V(offsetof(struct v4l2_streamparm, parm)) V(offsetof(struct v4l2_captureparm, timeperframe))
  V(offsetof(struct v4l2_requestbuffers, flags))
  return 0;
}
"#;

/// Compile and run the probe against /usr/include/linux/videodev2.h (linux-libc-dev).
fn header_values() -> HashMap<String, u64> {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("probe.c");
    let exe = dir.path().join("probe");
    std::fs::write(&src, HEADER_PROBE).unwrap();
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let out = Command::new(&cc)
        .arg(&src)
        .arg("-o")
        .arg(&exe)
        .output()
        .unwrap_or_else(|e| panic!("running the C compiler `{cc}`: {e}"));
    assert!(
        out.status.success(),
        "compiling the videodev2.h probe failed (is linux-libc-dev installed?): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = Command::new(&exe).output().unwrap();
    assert!(out.status.success());
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| {
            let (k, v) = l.rsplit_once(' ').unwrap();
            (k.to_string(), v.parse().unwrap())
        })
        .collect()
}

#[test]
fn abi_matches_the_kernel_header() {
    let h = header_values();
    let ours: Vec<(&str, u64)> = vec![
        ("VIDIOC_QUERYCAP", VIDIOC_QUERYCAP),
        ("VIDIOC_ENUM_FMT", VIDIOC_ENUM_FMT),
        ("VIDIOC_S_FMT", VIDIOC_S_FMT),
        ("VIDIOC_REQBUFS", VIDIOC_REQBUFS),
        ("VIDIOC_QUERYBUF", VIDIOC_QUERYBUF),
        ("VIDIOC_QBUF", VIDIOC_QBUF),
        ("VIDIOC_DQBUF", VIDIOC_DQBUF),
        ("VIDIOC_STREAMON", VIDIOC_STREAMON),
        ("VIDIOC_STREAMOFF", VIDIOC_STREAMOFF),
        ("VIDIOC_G_PARM", VIDIOC_G_PARM),
        ("VIDIOC_S_PARM", VIDIOC_S_PARM),
        ("V4L2_CAP_VIDEO_CAPTURE", V4L2_CAP_VIDEO_CAPTURE as u64),
        ("V4L2_CAP_STREAMING", V4L2_CAP_STREAMING as u64),
        ("V4L2_CAP_DEVICE_CAPS", V4L2_CAP_DEVICE_CAPS as u64),
        ("V4L2_CAP_TIMEPERFRAME", V4L2_CAP_TIMEPERFRAME as u64),
        ("V4L2_BUF_TYPE_VIDEO_CAPTURE", V4L2_BUF_TYPE_VIDEO_CAPTURE as u64),
        ("V4L2_MEMORY_MMAP", V4L2_MEMORY_MMAP as u64),
        ("V4L2_FIELD_ANY", V4L2_FIELD_ANY as u64),
        ("V4L2_BUF_FLAG_ERROR", V4L2_BUF_FLAG_ERROR as u64),
        ("V4L2_BUF_FLAG_TIMESTAMP_MASK", V4L2_BUF_FLAG_TIMESTAMP_MASK as u64),
        (
            "V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC",
            V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC as u64,
        ),
        ("V4L2_BUF_FLAG_TSTAMP_SRC_MASK", V4L2_BUF_FLAG_TSTAMP_SRC_MASK as u64),
        ("V4L2_BUF_FLAG_TSTAMP_SRC_SOE", V4L2_BUF_FLAG_TSTAMP_SRC_SOE as u64),
        ("V4L2_PIX_FMT_MJPEG", V4L2_PIX_FMT_MJPEG as u64),
        ("V4L2_PIX_FMT_JPEG", V4L2_PIX_FMT_JPEG as u64),
        ("V4L2_PIX_FMT_YUYV", V4L2_PIX_FMT_YUYV as u64),
        ("sizeof(struct v4l2_capability)", size_of::<Capability>() as u64),
        ("sizeof(struct v4l2_fmtdesc)", size_of::<FmtDesc>() as u64),
        ("sizeof(struct v4l2_pix_format)", size_of::<PixFormat>() as u64),
        ("sizeof(struct v4l2_format)", size_of::<Format>() as u64),
        ("sizeof(struct v4l2_requestbuffers)", size_of::<RequestBuffers>() as u64),
        ("sizeof(struct v4l2_buffer)", size_of::<Buffer>() as u64),
        ("sizeof(struct v4l2_streamparm)", size_of::<StreamParm>() as u64),
        ("sizeof(struct v4l2_captureparm)", size_of::<CaptureParm>() as u64),
        (
            "offsetof(struct v4l2_capability, capabilities)",
            offset_of!(Capability, capabilities) as u64,
        ),
        (
            "offsetof(struct v4l2_capability, device_caps)",
            offset_of!(Capability, device_caps) as u64,
        ),
        (
            "offsetof(struct v4l2_fmtdesc, pixelformat)",
            offset_of!(FmtDesc, pixelformat) as u64,
        ),
        ("offsetof(struct v4l2_format, fmt)", offset_of!(Format, fmt) as u64),
        (
            "offsetof(struct v4l2_pix_format, bytesperline)",
            offset_of!(PixFormat, bytesperline) as u64,
        ),
        (
            "offsetof(struct v4l2_pix_format, xfer_func)",
            offset_of!(PixFormat, xfer_func) as u64,
        ),
        ("offsetof(struct v4l2_buffer, flags)", offset_of!(Buffer, flags) as u64),
        (
            "offsetof(struct v4l2_buffer, timestamp)",
            offset_of!(Buffer, timestamp) as u64,
        ),
        (
            "offsetof(struct v4l2_buffer, sequence)",
            offset_of!(Buffer, sequence) as u64,
        ),
        ("offsetof(struct v4l2_buffer, m)", offset_of!(Buffer, m) as u64),
        (
            "offsetof(struct v4l2_buffer, length)",
            offset_of!(Buffer, length) as u64,
        ),
        (
            "offsetof(struct v4l2_buffer, request_fd)",
            offset_of!(Buffer, request_fd) as u64,
        ),
        (
            "offsetof(struct v4l2_streamparm, parm)",
            offset_of!(StreamParm, parm) as u64,
        ),
        (
            "offsetof(struct v4l2_captureparm, timeperframe)",
            offset_of!(CaptureParm, timeperframe) as u64,
        ),
        (
            "offsetof(struct v4l2_requestbuffers, flags)",
            offset_of!(RequestBuffers, flags) as u64,
        ),
    ];
    for (name, value) in &ours {
        let want = h.get(*name).unwrap_or_else(|| panic!("probe did not print {name}"));
        assert_eq!(value, want, "{name}: ours {value:#x}, header {want:#x}");
    }
    assert_eq!(ours.len(), h.len(), "every probed value is compared");
}

#[test]
fn capabilities_need_capture_and_streaming_on_the_node() {
    let cap_stream = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_STREAMING;
    assert!(check_capabilities(cap_stream, 0).is_ok());
    // With DEVICE_CAPS set, the node's caps decide, not the whole device's.
    assert!(check_capabilities(cap_stream | V4L2_CAP_DEVICE_CAPS, cap_stream).is_ok());
    let e = check_capabilities(cap_stream | V4L2_CAP_DEVICE_CAPS, V4L2_CAP_STREAMING).unwrap_err();
    assert!(e.to_string().contains("V4L2_CAP_VIDEO_CAPTURE"), "{e}");
    let e = check_capabilities(V4L2_CAP_VIDEO_CAPTURE, 0).unwrap_err();
    assert!(e.to_string().contains("V4L2_CAP_STREAMING"), "{e}");
}

#[test]
fn format_choice_prefers_mjpeg_in_auto_and_respects_explicit_requests() {
    let both = [V4L2_PIX_FMT_YUYV, V4L2_PIX_FMT_MJPEG];
    assert_eq!(
        choose_format(FormatPreference::Auto, &both).unwrap(),
        CaptureFormat::Mjpeg {
            fourcc: V4L2_PIX_FMT_MJPEG
        }
    );
    assert_eq!(
        choose_format(FormatPreference::Yuyv, &both).unwrap(),
        CaptureFormat::Yuyv
    );
    assert_eq!(
        choose_format(FormatPreference::Auto, &[V4L2_PIX_FMT_YUYV]).unwrap(),
        CaptureFormat::Yuyv
    );
    // Some drivers name it JPEG.
    assert_eq!(
        choose_format(FormatPreference::Mjpeg, &[V4L2_PIX_FMT_JPEG]).unwrap(),
        CaptureFormat::Mjpeg {
            fourcc: V4L2_PIX_FMT_JPEG
        }
    );
    let nv12 = abi::fourcc(b"NV12");
    match choose_format(FormatPreference::Mjpeg, &[V4L2_PIX_FMT_YUYV, nv12]) {
        Err(NegotiationError::NoUsableFormat { offered, .. }) => assert_eq!(offered, "YUYV, NV12"),
        other => panic!("{other:?}"),
    }
    assert!(choose_format(FormatPreference::Auto, &[]).is_err());
}

#[test]
fn a_driver_adjusting_size_or_format_is_an_error_naming_both() {
    let got = PixFormat {
        width: 640,
        height: 480,
        pixelformat: V4L2_PIX_FMT_YUYV,
        ..Default::default()
    };
    assert!(check_negotiated(640, 480, CaptureFormat::Yuyv, &got).is_ok());
    let e = check_negotiated(1920, 1080, CaptureFormat::Yuyv, &got).unwrap_err();
    let m = e.to_string();
    assert!(m.contains("640×480") && m.contains("1920×1080"), "{m}");
    let mj = CaptureFormat::Mjpeg {
        fourcc: V4L2_PIX_FMT_MJPEG,
    };
    assert!(
        check_negotiated(640, 480, mj, &got)
            .unwrap_err()
            .to_string()
            .contains("MJPG")
    );
}

#[test]
fn frame_interval_is_an_exact_fraction() {
    assert_eq!(frame_interval(30.0).unwrap(), (1, 30));
    assert_eq!(frame_interval(29.97).unwrap(), (100, 2997));
    assert_eq!(frame_interval(7.5).unwrap(), (2, 15));
    assert!(frame_interval(0.0).is_err());
    assert!(frame_interval(f64::NAN).is_err());
}

#[test]
fn buffer_clock_comes_from_the_timestamp_flags() {
    let mono = V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC;
    assert_eq!(
        buffer_clock(mono),
        BufferClock::Monotonic {
            start_of_exposure: false
        }
    );
    assert_eq!(
        buffer_clock(mono | V4L2_BUF_FLAG_TSTAMP_SRC_SOE),
        BufferClock::Monotonic {
            start_of_exposure: true
        }
    );
    // TIMESTAMP_COPY (0x4000) and UNKNOWN (0) are not capture times.
    assert_eq!(buffer_clock(0x4000), BufferClock::Other);
    assert_eq!(buffer_clock(0), BufferClock::Other);
    assert_eq!(capture_monotonic_ns(mono, 5_000, 9_000), (5_000, true));
    assert_eq!(capture_monotonic_ns(0x4000, 5_000, 9_000), (9_000, false));
    assert_eq!(capture_monotonic_ns(mono, 0, 9_000), (9_000, false));
}

#[test]
fn fourcc_text_round_trips() {
    assert_eq!(fourcc_str(V4L2_PIX_FMT_MJPEG), "MJPG");
    assert_eq!(fourcc_str(V4L2_PIX_FMT_YUYV), "YUYV");
    assert_eq!(negotiate::CaptureFormat::Yuyv.fourcc(), V4L2_PIX_FMT_YUYV);
}

fn reason_of(e: CameraError) -> (String, String) {
    match e {
        CameraError::Source { source_name, reason } => (source_name, reason),
    }
}

#[test]
fn a_missing_device_is_an_error_naming_the_path() {
    let p = Path::new("/dev/video-aircap-does-not-exist");
    let (name, reason) = reason_of(V4l2Device::open_and_query(p).map(|_| ()).unwrap_err());
    assert_eq!(name, p.display().to_string());
    assert!(
        reason.contains("cannot open") && reason.contains("No such file"),
        "{reason}"
    );
}

#[test]
fn dev_null_and_regular_files_are_not_v4l2_devices() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("not-a-camera");
    std::fs::write(&file, b"hello").unwrap();
    for p in [Path::new("/dev/null"), file.as_path()] {
        // The real QUERYCAP ioctl runs and fails (ENOTTY).
        let (name, reason) = reason_of(V4l2Device::open_and_query(p).map(|_| ()).unwrap_err());
        assert_eq!(name, p.display().to_string());
        assert!(reason.contains("not a V4L2 device"), "{reason}");
        assert!(reason.contains("VIDIOC_QUERYCAP"), "{reason}");
    }
}

#[tokio::test]
async fn the_source_task_ends_with_the_device_error() {
    let cam = Box::new(V4l2Camera {
        device: "/dev/null".into(),
        request: DeviceRequest {
            width_px: 640,
            height_px: 480,
            fps: 30.0,
            format: FormatPreference::Auto,
            buffer_count: 4,
        },
    });
    assert_eq!(cam.name(), "v4l2:/dev/null");
    let (tx, mut rx) = tokio::sync::mpsc::channel(4);
    let r = cam.run(tx, Arc::new(AtomicU64::new(0))).await;
    let (name, reason) = reason_of(r.unwrap_err());
    assert_eq!(name, "/dev/null");
    assert!(reason.contains("not a V4L2 device"), "{reason}");
    assert!(rx.recv().await.is_none(), "no frames, and the channel closed");
}
