//! GStreamer sources: any launch string ending in `appsink name=aircap` (RTSP, Jetson CSI
//! via `nvarguscamerasrc`, `v4l2src`, …) and video files (`filesrc ! decodebin !
//! videoconvert`). The appsink accepts packed RGB or JPEG (passed through untouched).
//!
//! Stamps: the buffer's PTS mapped through its segment to running time, plus the
//! pipeline's base time, is the buffer's time on the pipeline clock (for live sources, the
//! capture time); that clock time is mapped to UNIX time by `clock::ClockOffset`. For a
//! file the stamps are "pipeline start + media time": spaced as the file's frames are.
//!
//! The pull loop runs on its own thread. EOS ends the source with `Ok`; a pipeline error
//! ends it with GStreamer's message.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use aircap_protocol::ImageEncoding;
use gstreamer as gst;
use gstreamer::prelude::*;
use gstreamer_app as gst_app;
use gstreamer_video as gst_video;
use gstreamer_video::prelude::*;

use super::clock::pipeline_clock_ns;
use super::clock_read::measure_offset;
use super::packing::pack_rows;
use super::thread::{StopOnDrop, run_on_thread};
use super::{CameraError, CameraSource, CameraTask, CapturedFrame, offer};
use crate::autopilot::link::wall_now;

/// The appsink every launch string must end in.
pub const APPSINK_NAME: &str = "aircap";
/// The file source element in the video-file pipeline (its `location` is set as a
/// property, so paths need no quoting).
const FILESRC_NAME: &str = "aircap_file";

#[derive(Debug, Clone, PartialEq)]
pub enum GstSpec {
    /// A `gst-launch-1.0` style description ending in `appsink name=aircap`.
    Launch(String),
    /// A video file; `realtime` plays it at its own frame rate (frames the consumer
    /// cannot take are dropped, as from a camera), otherwise as fast as the consumer takes
    /// frames (no drops: the pull waits for room).
    VideoFile { path: PathBuf, realtime: bool },
}

pub struct GstCamera {
    pub spec: GstSpec,
    /// The calibrated image size; a frame of another size ends the source with an error.
    pub expected_size_px: Option<(u32, u32)>,
}

/// The launch description for a video file (the location is set separately).
pub fn video_file_launch(realtime: bool) -> String {
    format!(
        "filesrc name={FILESRC_NAME} ! decodebin ! videoconvert ! video/x-raw,format=RGB ! appsink name={APPSINK_NAME} sync={realtime}"
    )
}

impl CameraSource for GstCamera {
    fn name(&self) -> String {
        match &self.spec {
            GstSpec::Launch(p) => format!("gstreamer:{p}"),
            GstSpec::VideoFile { path, .. } => format!("video_file:{}", path.display()),
        }
    }

    fn run(self: Box<Self>, tx: tokio::sync::mpsc::Sender<CapturedFrame>, dropped: Arc<AtomicU64>) -> CameraTask {
        let stop = Arc::new(AtomicBool::new(false));
        let guard = StopOnDrop(stop.clone());
        let name = self.name();
        let task = run_on_thread(name.clone(), move || {
            let mut pipe = Pipeline::build(&name, &self.spec)?;
            pipe.run(&tx, &dropped, &stop, self.expected_size_px)
        });
        Box::pin(async move {
            let _guard = guard;
            task.await
        })
    }
}

/// A built pipeline with its appsink; set to NULL when dropped.
pub struct Pipeline {
    name: String,
    pipeline: gst::Pipeline,
    sink: gst_app::AppSink,
    /// Wait for room in the channel instead of dropping (non-realtime files).
    backpressure: bool,
}

impl Drop for Pipeline {
    fn drop(&mut self) {
        let _ = self.pipeline.set_state(gst::State::Null);
    }
}

impl Pipeline {
    /// Parse and prepare the pipeline (not yet playing). Errors name the source and carry
    /// GStreamer's message.
    pub fn build(name: &str, spec: &GstSpec) -> Result<Self, CameraError> {
        let err = |reason: String| CameraError::Source {
            source_name: name.to_string(),
            reason,
        };
        gst::init().map_err(|e| err(format!("GStreamer init failed: {e}")))?;
        let (launch, file, backpressure) = match spec {
            GstSpec::Launch(p) => (p.clone(), None, false),
            GstSpec::VideoFile { path, realtime } => {
                check_readable_file(path).map_err(|reason| CameraError::Source {
                    source_name: path.display().to_string(),
                    reason,
                })?;
                (video_file_launch(*realtime), Some(path.as_path()), !*realtime)
            }
        };
        let element = gst::parse::launch(&launch).map_err(|e| err(format!("invalid pipeline: {}", e.message())))?;
        let pipeline = element.downcast::<gst::Pipeline>().map_err(|_| {
            err("the description is a single element; it needs a source and `appsink name=aircap`".into())
        })?;
        let sink = pipeline
            .by_name(APPSINK_NAME)
            .ok_or_else(|| {
                err(format!(
                    "no element named `{APPSINK_NAME}`: end the pipeline with `appsink name={APPSINK_NAME}`"
                ))
            })?
            .downcast::<gst_app::AppSink>()
            .map_err(|_| err(format!("the element named `{APPSINK_NAME}` is not an appsink")))?;
        if let Some(path) = file {
            let src = pipeline
                .by_name(FILESRC_NAME)
                .ok_or_else(|| err("internal: video-file pipeline lacks its filesrc".into()))?;
            src.set_property("location", path.to_string_lossy().as_ref());
        }
        let caps: gst::Caps = "video/x-raw,format=RGB; image/jpeg"
            .parse()
            .map_err(|e| err(format!("internal: appsink caps: {e}")))?;
        sink.set_caps(Some(&caps));
        sink.set_max_buffers(2);
        // Live sources: keep the newest buffers (the consumer drops, counted, anyway).
        sink.set_drop(!backpressure);
        Ok(Pipeline {
            name: name.to_string(),
            pipeline,
            sink,
            backpressure,
        })
    }

    fn err(&self, reason: String) -> CameraError {
        CameraError::Source {
            source_name: self.name.clone(),
            reason,
        }
    }

    /// The first error waiting on the bus, as "element: message (debug)".
    fn bus_error(&self) -> Option<String> {
        let bus = self.pipeline.bus()?;
        while let Some(msg) = bus.pop_filtered(&[gst::MessageType::Error, gst::MessageType::Warning]) {
            match msg.view() {
                gst::MessageView::Error(e) => {
                    let src = msg.src().map(|s| s.path_string().to_string()).unwrap_or_default();
                    let debug = e.debug().map(|d| format!(" ({d})")).unwrap_or_default();
                    return Some(format!("{src}: {}{debug}", e.error().message()));
                }
                gst::MessageView::Warning(w) => {
                    tracing::warn!(source = %self.name, warning = %w.error().message(), "gstreamer warning");
                }
                _ => {}
            }
        }
        None
    }

    /// Play until EOS, a pipeline error, `stop`, or the consumer going away.
    pub fn run(
        &mut self,
        tx: &tokio::sync::mpsc::Sender<CapturedFrame>,
        dropped: &AtomicU64,
        stop: &AtomicBool,
        expected_size_px: Option<(u32, u32)>,
    ) -> Result<(), CameraError> {
        if self.pipeline.set_state(gst::State::Playing).is_err() {
            let why = self
                .bus_error()
                .unwrap_or_else(|| "state change to PLAYING failed".into());
            return Err(self.err(format!("cannot start: {why}")));
        }
        let mut seq = 0u64;
        let mut last_offset: Option<u64> = None;
        let mut warned_stamp = false;
        while !stop.load(Ordering::Relaxed) && !tx.is_closed() {
            if let Some(e) = self.bus_error() {
                return Err(self.err(e));
            }
            let Some(sample) = self.sink.try_pull_sample(gst::ClockTime::from_mseconds(100)) else {
                if self.sink.is_eos() {
                    return match self.bus_error() {
                        Some(e) => Err(self.err(e)),
                        None => Ok(()),
                    };
                }
                continue;
            };
            // The appsink itself drops when we pull too slowly (live sources); frame
            // numbers in the buffer offsets show those drops, counted with ours.
            if let Some(offset) = sample.buffer().map(|b| b.offset()).filter(|&o| o != BUFFER_OFFSET_NONE) {
                dropped.fetch_add(frames_missing(last_offset, offset), Ordering::Relaxed);
                last_offset = Some(offset);
            }
            let (width_px, height_px, encoding, data) = self.image_of(&sample)?;
            if let Some((w, h)) = expected_size_px
                && (w, h) != (width_px, height_px)
            {
                return Err(self.err(format!(
                    "frame is {width_px}×{height_px} px but camera.intrinsics is {w}×{h} px (calibrate for the streamed size or scale in the pipeline)"
                )));
            }
            let stamp = match self.capture_stamp(&sample) {
                Some(s) => s,
                None => {
                    if !warned_stamp {
                        warned_stamp = true;
                        tracing::warn!(source = %self.name, "buffers without PTS or clock; stamping at arrival");
                    }
                    wall_now()
                }
            };
            let frame = CapturedFrame {
                stamp,
                seq,
                width_px,
                height_px,
                encoding,
                data,
                truth: None,
            };
            seq += 1;
            let delivered = if self.backpressure {
                tx.blocking_send(frame).is_ok()
            } else {
                offer(tx, frame, dropped)
            };
            if !delivered {
                break;
            }
        }
        Ok(())
    }

    /// The sample's pixels as a packed RGB8 or JPEG image.
    fn image_of(&self, sample: &gst::Sample) -> Result<(u32, u32, ImageEncoding, Vec<u8>), CameraError> {
        let caps = sample.caps().ok_or_else(|| self.err("sample without caps".into()))?;
        let buffer = sample
            .buffer()
            .ok_or_else(|| self.err("sample without buffer".into()))?;
        let s = caps.structure(0).ok_or_else(|| self.err("empty caps".into()))?;
        if s.name() == "image/jpeg" {
            let map = buffer
                .map_readable()
                .map_err(|e| self.err(format!("map buffer: {e}")))?;
            let bytes = map.as_slice().to_vec();
            let (w, h) = match (s.get::<i32>("width"), s.get::<i32>("height")) {
                (Ok(w), Ok(h)) if w > 0 && h > 0 => (w as u32, h as u32),
                _ => image::ImageReader::with_format(std::io::Cursor::new(&bytes), image::ImageFormat::Jpeg)
                    .into_dimensions()
                    .map_err(|e| self.err(format!("JPEG buffer without size: {e}")))?,
            };
            return Ok((w, h, ImageEncoding::Jpeg, bytes));
        }
        let info = gst_video::VideoInfo::from_caps(caps).map_err(|e| self.err(format!("caps {caps}: {e}")))?;
        if info.format() != gst_video::VideoFormat::Rgb {
            return Err(self.err(format!("appsink got {:?}, expected RGB", info.format())));
        }
        let frame = gst_video::VideoFrameRef::from_buffer_ref_readable(buffer, &info)
            .map_err(|e| self.err(format!("map video frame: {e}")))?;
        let plane = frame.plane_data(0).map_err(|e| self.err(format!("plane 0: {e}")))?;
        let stride = frame.plane_stride()[0];
        let stride = usize::try_from(stride).map_err(|_| self.err(format!("negative stride {stride}")))?;
        let (w, h) = (info.width(), info.height());
        let data = pack_rows(plane, w as usize * 3, stride, h as usize).map_err(|e| self.err(e.to_string()))?;
        Ok((w, h, ImageEncoding::Rgb8, data))
    }

    /// Buffer time on the pipeline clock, in UNIX time; `None` without PTS or clock.
    fn capture_stamp(&self, sample: &gst::Sample) -> Option<aircap_protocol::Timestamp> {
        let pts = sample.buffer()?.pts()?;
        let segment = sample.segment()?.downcast_ref::<gst::ClockTime>()?;
        let running = segment.to_running_time(pts)?;
        let base = self.pipeline.base_time()?;
        let clock = self.pipeline.clock()?;
        let clock_ns = pipeline_clock_ns(base.nseconds(), running.nseconds()).ok()?;
        measure_offset(|| clock.time().nseconds()).ok()?.to_unix(clock_ns).ok()
    }
}

/// `GST_BUFFER_OFFSET_NONE`.
const BUFFER_OFFSET_NONE: u64 = u64::MAX;

/// Frames skipped between two buffers' offsets (frame numbers for video sources such as
/// `videotestsrc` and `v4l2src`); a restart or seek (offset not increasing) counts nothing.
pub fn frames_missing(previous_offset: Option<u64>, offset: u64) -> u64 {
    match previous_offset {
        Some(p) if offset > p => offset - p - 1,
        _ => 0,
    }
}

fn check_readable_file(path: &Path) -> Result<(), String> {
    let meta = std::fs::metadata(path).map_err(|e| format!("cannot open video file: {e}"))?;
    if !meta.is_file() {
        return Err("not a regular file".into());
    }
    Ok(())
}
