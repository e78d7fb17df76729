//! Camera sources and the camera pose at capture time.
//!
//! A [`CameraSource`] runs as its own task and pushes [`CapturedFrame`]s into a bounded
//! channel (a slow consumer drops frames at the source, counted, rather than lagging).
//! Sources: [`hil::HilCamera`] (frames from `aircap-hil` over Zenoh),
//! [`image_dir::ImageDirCamera`] (a directory of JPEG/PNG files), [`v4l2::V4l2Camera`]
//! (USB/CSI cameras through hand-written V4L2 ioctls) and, with the default `gstreamer`
//! feature, `gst::GstCamera` (any GStreamer pipeline, video files). [`factory`] builds the
//! configured one. Frames carry the capture time in UNIX time; [`clock`] maps the
//! drivers' monotonic stamps to it. See docs/cameras.md.

pub mod clock;
mod clock_read;
pub mod factory;
#[cfg(feature = "gstreamer")]
pub mod gst;
pub mod hil;
pub mod image_dir;
pub mod packing;
pub mod pose_history;
mod thread;
pub mod v4l2;
pub mod yuyv;

use std::future::Future;
use std::pin::Pin;

use aircap_protocol::{ImageEncoding, Timestamp};

pub use factory::source_from_config;
pub use pose_history::{PoseHistory, PoseSample};

/// One image as captured.
#[derive(Debug, Clone, PartialEq)]
pub struct CapturedFrame {
    /// Capture time (mid-exposure where the source knows it).
    pub stamp: Timestamp,
    pub seq: u64,
    pub width_px: u32,
    pub height_px: u32,
    pub encoding: ImageEncoding,
    pub data: Vec<u8>,
    /// Ground truth from the simulator, passed through for evaluation (hil only).
    pub truth: Option<aircap_protocol::FrameTruth>,
}

#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    #[error("camera source {source_name}: {reason}")]
    Source { source_name: String, reason: String },
}

pub type CameraTask = Pin<Box<dyn Future<Output = Result<(), CameraError>> + Send>>;

pub trait CameraSource: Send {
    fn name(&self) -> String;
    /// Run until the consumer goes away (or a fatal source error); frames that do not fit
    /// into `tx` are dropped and counted in `dropped`.
    fn run(
        self: Box<Self>,
        tx: tokio::sync::mpsc::Sender<CapturedFrame>,
        dropped: std::sync::Arc<std::sync::atomic::AtomicU64>,
    ) -> CameraTask;
}

/// Offer a frame without waiting; count it when the consumer is behind.
pub(crate) fn offer(
    tx: &tokio::sync::mpsc::Sender<CapturedFrame>,
    frame: CapturedFrame,
    dropped: &std::sync::atomic::AtomicU64,
) -> bool {
    match tx.try_send(frame) {
        Ok(()) => true,
        Err(tokio::sync::mpsc::error::TrySendError::Full(_)) => {
            dropped.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            true
        }
        Err(tokio::sync::mpsc::error::TrySendError::Closed(_)) => false,
    }
}
