//! V4L2 capture (USB UVC and CSI cameras on the onboard computer) through hand-written
//! ioctls: no build-time dependencies beyond `libc`. MJPEG frames pass through as JPEG;
//! YUYV is converted to RGB8. The blocking capture loop runs on its own thread.
//!
//! Untested without hardware: streaming itself (REQBUFS/mmap/QBUF/DQBUF/STREAMON) — no
//! `/dev/video*` and no v4l2loopback on the build machine. Tested: the ABI layouts and
//! request numbers against the kernel header, the pure decisions (`negotiate`), the YUYV
//! conversion, the clock mapping, and the open/QUERYCAP error paths on real files.

pub mod abi;
pub mod device;
pub mod negotiate;

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use aircap_protocol::ImageEncoding;

pub use device::{DeviceRequest, V4l2Device};
pub use negotiate::{CaptureFormat, FormatPreference};

use super::clock::timeval_to_ns;
use super::clock_read::measure_offset;
use super::thread::{StopOnDrop, run_on_thread};
use super::{CameraError, CameraSource, CameraTask, CapturedFrame, offer, yuyv};

pub struct V4l2Camera {
    pub device: PathBuf,
    pub request: DeviceRequest,
}

impl CameraSource for V4l2Camera {
    fn name(&self) -> String {
        format!("v4l2:{}", self.device.display())
    }

    fn run(self: Box<Self>, tx: tokio::sync::mpsc::Sender<CapturedFrame>, dropped: Arc<AtomicU64>) -> CameraTask {
        let stop = Arc::new(AtomicBool::new(false));
        let guard = StopOnDrop(stop.clone());
        let name = self.name();
        let task = run_on_thread(name, move || {
            capture_loop(&self.device, &self.request, &tx, &dropped, &stop)
        });
        Box::pin(async move {
            let _guard = guard;
            task.await
        })
    }
}

fn capture_loop(
    path: &std::path::Path,
    req: &DeviceRequest,
    tx: &tokio::sync::mpsc::Sender<CapturedFrame>,
    dropped: &AtomicU64,
    stop: &AtomicBool,
) -> Result<(), CameraError> {
    let mut dev = V4l2Device::start(path, req)?;
    tracing::info!(
        device = %path.display(),
        driver = %dev.info.driver,
        card = %dev.info.card,
        format = %abi::fourcc_str(dev.format.fourcc()),
        width_px = dev.pix.width,
        height_px = dev.pix.height,
        "v4l2 camera streaming"
    );
    let (width_px, height_px, format, stride) = (dev.pix.width, dev.pix.height, dev.format, dev.pix.bytesperline);
    let mut warned_clock = false;
    let err = |reason: String| CameraError::Source {
        source_name: path.display().to_string(),
        reason,
    };
    while !stop.load(Ordering::Relaxed) && !tx.is_closed() {
        let Some(buf) = dev.dequeue(200)? else {
            continue;
        };
        let dequeued_ns = device::monotonic_now_ns();
        if buf.flags & abi::V4L2_BUF_FLAG_ERROR != 0 || buf.data.is_empty() {
            tracing::debug!(seq = buf.sequence, "skipping a corrupt or empty buffer");
            continue;
        }
        let stamp_ns = buffer_stamp_ns(&buf.timestamp);
        let (mono_ns, from_driver) = negotiate::capture_monotonic_ns(buf.flags, stamp_ns, dequeued_ns);
        if !from_driver && !warned_clock {
            warned_clock = true;
            tracing::warn!(
                flags = format!("0x{:08x}", buf.flags),
                "driver stamps are not CLOCK_MONOTONIC; stamping at dequeue"
            );
        }
        let offset = measure_offset(device::monotonic_now_ns).map_err(|e| err(e.to_string()))?;
        let stamp = offset.to_unix(mono_ns).map_err(|e| err(e.to_string()))?;
        let (encoding, data) = match format {
            CaptureFormat::Mjpeg { .. } => (ImageEncoding::Jpeg, buf.data.to_vec()),
            CaptureFormat::Yuyv => match yuyv::yuyv_to_rgb8(buf.data, width_px, height_px, stride as usize) {
                Ok(rgb) => (ImageEncoding::Rgb8, rgb),
                Err(e) => {
                    tracing::debug!(%e, "skipping a short YUYV buffer");
                    continue;
                }
            },
        };
        let frame = CapturedFrame {
            stamp,
            seq: buf.sequence as u64,
            width_px,
            height_px,
            encoding,
            data,
            truth: None,
        };
        if !offer(tx, frame, dropped) {
            break;
        }
    }
    Ok(())
}

/// The buffer's timeval in ns (0, "not stamped", when it is malformed).
// time_t / suseconds_t are i64 on our 64-bit targets but not on every libc target.
#[allow(clippy::unnecessary_cast)]
fn buffer_stamp_ns(tv: &libc::timeval) -> u64 {
    timeval_to_ns(tv.tv_sec as i64, tv.tv_usec as i64).unwrap_or(0)
}
