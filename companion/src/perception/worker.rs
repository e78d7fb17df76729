//! Runs a detector on its own thread, off the control path. The input queue holds one frame:
//! a new frame replaces a waiting one (counted as dropped), so the detector always works on the
//! freshest image instead of lagging behind.

use std::sync::{Arc, Condvar, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use aircap_protocol::frames::CameraPose;
use aircap_protocol::{CameraFrame, MavId, PersonDetections};
use tokio::sync::mpsc;

use aircap_perception::detector::PersonDetector;
use aircap_perception::preprocess::CropRect;
use aircap_perception::roi::{RoiFeedback, RoiPolicy};

/// One frame to look at, with this MAV's (believed) camera pose at its capture time and the
/// tracker's ROI predicted for that same time (`None`: look at the full frame).
#[derive(Debug, Clone)]
pub struct DetectionJob {
    pub frame: CameraFrame,
    pub camera_pose: CameraPose,
    pub roi: Option<RoiFeedback>,
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WorkerStats {
    pub submitted: u64,
    /// Frames replaced by a newer one before the detector got to them.
    pub dropped_stale: u64,
    pub processed: u64,
    pub failed: u64,
    /// Wall time of the last detector run, seconds (including simulated latency).
    pub last_latency_s: f64,
}

#[derive(Default)]
struct Slot {
    pending: Option<DetectionJob>,
    shutdown: bool,
}

struct Shared {
    slot: Mutex<Slot>,
    wake: Condvar,
    stats: Mutex<WorkerStats>,
}

/// The detector thread. Dropping it stops the thread after the current frame.
pub struct DetectorWorker {
    shared: Arc<Shared>,
    handle: Option<JoinHandle<()>>,
}

impl DetectorWorker {
    /// Start the thread; results arrive on the returned receiver in processing order.
    pub fn spawn(
        mav: MavId,
        mut detector: Box<dyn PersonDetector>,
        policy: RoiPolicy,
    ) -> (Self, mpsc::UnboundedReceiver<PersonDetections>) {
        let shared = Arc::new(Shared {
            slot: Mutex::new(Slot::default()),
            wake: Condvar::new(),
            stats: Mutex::new(WorkerStats::default()),
        });
        let (tx, rx) = mpsc::unbounded_channel();
        let worker_shared = Arc::clone(&shared);
        let handle = std::thread::Builder::new()
            .name(format!("detector-{mav}"))
            .spawn(move || run(mav, detector.as_mut(), policy, &worker_shared, &tx))
            .ok();
        if handle.is_none() {
            tracing::error!("could not start the detector thread; perception is off");
        }
        (DetectorWorker { shared, handle }, rx)
    }

    /// Offer a frame; replaces a frame still waiting.
    pub fn submit(&self, job: DetectionJob) {
        let mut slot = self.shared.slot.lock().unwrap_or_else(PoisonError::into_inner);
        let replaced = slot.pending.replace(job).is_some();
        drop(slot);
        let mut stats = self.shared.stats.lock().unwrap_or_else(PoisonError::into_inner);
        stats.submitted += 1;
        if replaced {
            stats.dropped_stale += 1;
        }
        drop(stats);
        self.shared.wake.notify_one();
    }

    pub fn stats(&self) -> WorkerStats {
        *self.shared.stats.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

impl Drop for DetectorWorker {
    fn drop(&mut self) {
        self.shared.slot.lock().unwrap_or_else(PoisonError::into_inner).shutdown = true;
        self.shared.wake.notify_all();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

fn run(
    mav: MavId,
    detector: &mut dyn PersonDetector,
    policy: RoiPolicy,
    shared: &Shared,
    tx: &mpsc::UnboundedSender<PersonDetections>,
) {
    let mut roi_misses = 0u32;
    loop {
        let job = {
            let mut slot = shared.slot.lock().unwrap_or_else(PoisonError::into_inner);
            loop {
                if slot.shutdown {
                    return;
                }
                if let Some(job) = slot.pending.take() {
                    break job;
                }
                slot = shared.wake.wait(slot).unwrap_or_else(PoisonError::into_inner);
            }
        };
        let started = Instant::now();
        let frame = &job.frame;
        let crop = policy.crop(
            frame.width_px,
            frame.height_px,
            frame.stamp,
            job.roi.as_ref(),
            roi_misses,
        );
        let result = detector.detect(frame, crop);
        roi_misses = match &result {
            Ok(d) if d.is_empty() && crop != CropRect::full(frame.width_px, frame.height_px) => roi_misses + 1,
            Ok(_) => 0,
            Err(_) => roi_misses,
        };
        let latency = detector.simulated_latency_s();
        if latency > 0.0 {
            std::thread::sleep(Duration::from_secs_f64(latency.min(5.0)));
        }
        let elapsed = started.elapsed().as_secs_f64();
        let mut stats = shared.stats.lock().unwrap_or_else(PoisonError::into_inner);
        stats.last_latency_s = elapsed;
        match result {
            Ok(detections) => {
                stats.processed += 1;
                drop(stats);
                let msg = PersonDetections {
                    mav,
                    image_stamp: frame.stamp,
                    image_seq: frame.seq,
                    image_width_px: frame.width_px,
                    image_height_px: frame.height_px,
                    roi: crop.as_pixel_rect(),
                    detections,
                    camera_pose: job.camera_pose.to_wire(),
                    detector: detector.name().to_string(),
                };
                if tx.send(msg).is_err() {
                    return; // nobody listens any more
                }
            }
            Err(e) => {
                stats.failed += 1;
                drop(stats);
                tracing::warn!(error = %e, seq = frame.seq, "detector failed on a frame");
            }
        }
    }
}
