//! A session folder: one MCAP per MAV (`<session>_mav<N>.mcap`, as the companions record
//! them) and optionally the hil's `truth.mcap`. The index pass reads every file once and keeps
//! everything except the images (their times only), so memory grows with the number of
//! poses and detections, not with the images; a second pass streams the images.

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use aircap_protocol::camera::Intrinsics;
use aircap_protocol::frames::{CameraMount, Rot};
use aircap_protocol::{CameraCalibration, MavId, PersonDetections, PersonEstimate, Timestamp};
use nalgebra::{Matrix3, Vector3};

use super::channels::{Record, decode, topics};
use super::error::OfflineError;
use super::mcap_stream::{Skipped, for_each_message};
use super::range::TimeRange;

/// A self-pose sample (what the MAV believed), decimated to at most one per
/// [`STATE_SPACING_NS`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateSample {
    pub stamp: Timestamp,
    pub position_enu_m: Vector3<f64>,
    pub enu_from_frd: Rot,
    pub position_cov_m2: Matrix3<f64>,
    pub speed_mps: f64,
}

/// 100 Hz autopilot states are kept at ≤ 50 Hz: interpolation error at 5 m/s stays < 1 mm.
pub const STATE_SPACING_NS: i64 = 20_000_000;

/// What one MAV's recording holds (images: times only).
#[derive(Debug, Clone)]
pub struct MavRecording {
    pub mav: MavId,
    pub file: PathBuf,
    pub intrinsics: Option<Intrinsics>,
    pub mount: Option<CameraMount>,
    pub camera_name: String,
    pub states: Vec<StateSample>,
    pub online_detections: Vec<PersonDetections>,
    pub online_estimates: Vec<PersonEstimate>,
    pub image_stamps: Vec<Timestamp>,
    /// Time span of all messages in the file.
    pub first: Option<Timestamp>,
    pub last: Option<Timestamp>,
}

impl MavRecording {
    /// The full calibration, or the typed error naming the missing channel.
    pub fn calibration(&self) -> Result<CameraCalibration, OfflineError> {
        let missing = |channel| OfflineError::MissingCalibration {
            path: self.file.clone(),
            mav: self.mav.0,
            channel,
        };
        let intrinsics = self.intrinsics.ok_or(missing(topics::CALIBRATION))?;
        let mount = self.mount.ok_or(missing(topics::CAMERA_MOUNT))?;
        Ok(CameraCalibration {
            mav: self.mav,
            camera: self.camera_name.clone(),
            intrinsics,
            mount,
        })
    }

    /// Where the MAV stood before take-off: the first state if it was at rest and no later
    /// state is more than 0.5 m lower (a recording started in the air has no take-off point).
    pub fn takeoff_point_enu_m(&self) -> Option<Vector3<f64>> {
        let first = self.states.first()?;
        let lowest = self
            .states
            .iter()
            .map(|s| s.position_enu_m.z)
            .fold(f64::INFINITY, f64::min);
        (first.speed_mps < 0.3 && first.position_enu_m.z < lowest + 0.5).then_some(first.position_enu_m)
    }
}

/// Everything the job knows about a session before touching an image.
#[derive(Debug, Clone)]
pub struct SessionIndex {
    pub dir: PathBuf,
    pub mavs: Vec<MavRecording>,
    /// Files named `truth*.mcap` (hil ground truth), not MAV recordings.
    pub reference_files: Vec<PathBuf>,
    pub skipped: Vec<Skipped>,
}

/// Calibrations are latched: the recorder writes them at log time 0, valid for the whole file,
/// so they count neither for a file's span nor for the session's start.
pub fn is_latched(topic: &str) -> bool {
    topic == topics::CALIBRATION || topic == topics::CAMERA_MOUNT
}

impl SessionIndex {
    /// Time span covered by the MAV recordings.
    pub fn span(&self) -> Option<(Timestamp, Timestamp)> {
        let first = self.mavs.iter().filter_map(|m| m.first).min()?;
        let last = self.mavs.iter().filter_map(|m| m.last).max()?;
        Some((first, last))
    }
}

/// The MAV recordings and reference files of a folder, sorted by name.
pub fn session_files(dir: &Path) -> Result<(Vec<PathBuf>, Vec<PathBuf>), OfflineError> {
    let err = |reason: String| OfflineError::Session {
        path: dir.to_path_buf(),
        reason,
    };
    let entries = std::fs::read_dir(dir).map_err(|e| err(e.to_string()))?;
    let mut mavs = Vec::new();
    let mut refs = Vec::new();
    for e in entries {
        let p = e.map_err(|e| err(e.to_string()))?.path();
        if p.extension().is_none_or(|x| x != "mcap") || !p.is_file() {
            continue;
        }
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default();
        if name.starts_with("truth") {
            refs.push(p);
        } else {
            mavs.push(p);
        }
    }
    mavs.sort();
    refs.sort();
    if mavs.is_empty() {
        return Err(err("no MAV recordings (*.mcap other than truth*.mcap) in it".into()));
    }
    Ok((mavs, refs))
}

/// The MAV id in a recording's name (`…_mav<N>.mcap`, `…_mav<N>-<k>.mcap`).
pub fn mav_from_file_name(p: &Path) -> Option<MavId> {
    let stem = p.file_stem()?.to_string_lossy().to_string();
    let i = stem.rfind("_mav")?;
    let digits: String = stem[i + 4..].chars().take_while(|c| c.is_ascii_digit()).collect();
    digits.parse().ok().map(MavId)
}

/// Reads one MAV recording without keeping its images. Undecodable messages are skipped and
/// reported; `range` limits poses, detections and images (poses get 2 s of margin).
pub fn index_recording(path: &Path, range: &TimeRange) -> Result<(MavRecording, Vec<Skipped>), OfflineError> {
    let mut rec = MavRecording {
        mav: mav_from_file_name(path).unwrap_or(MavId(0)),
        file: path.to_path_buf(),
        intrinsics: None,
        mount: None,
        camera_name: String::new(),
        states: Vec::new(),
        online_detections: Vec::new(),
        online_estimates: Vec::new(),
        image_stamps: Vec::new(),
        first: None,
        last: None,
    };
    let mut skipped = Vec::new();
    let mut state_mav: Option<MavId> = None;
    let end = for_each_message(path, |m| {
        // Calibrations are latched (the recorder writes them at log time 0, valid for the whole
        // file): they do not count for the span.
        if !is_latched(&m.topic) {
            rec.first = Some(rec.first.map_or(m.log_time, |t| t.min(m.log_time)));
            rec.last = Some(rec.last.map_or(m.log_time, |t| t.max(m.log_time)));
        }
        if m.topic == topics::IMAGE {
            // The stamp is the log time (the recorder logs images at their capture time); the
            // payload is decoded in the image pass only.
            if range.contains(m.log_time) {
                rec.image_stamps.push(m.log_time);
            }
            return ControlFlow::Continue(());
        }
        match decode(&m) {
            Ok(Record::State(s)) => {
                let rot = s.attitude.to_rot();
                let keep = rec
                    .states
                    .last()
                    .is_none_or(|l| s.stamp.as_nanos() - l.stamp.as_nanos() >= STATE_SPACING_NS);
                if let (Some(enu_from_frd), true, true) = (rot, keep, range.contains_with_margin(s.stamp, 2.0)) {
                    state_mav.get_or_insert(s.mav);
                    let v = Vector3::from(s.velocity_enu_mps);
                    rec.states.push(StateSample {
                        stamp: s.stamp,
                        position_enu_m: Vector3::from(s.position_enu_m),
                        enu_from_frd,
                        position_cov_m2: Matrix3::from_fn(|r, c| s.position_cov_m2[r][c]),
                        speed_mps: v.norm(),
                    });
                }
            }
            Ok(Record::Intrinsics(i)) => rec.intrinsics = Some(i),
            Ok(Record::Calibration(c)) => {
                rec.mount = Some(c.mount);
                rec.camera_name = c.camera.clone();
                rec.intrinsics.get_or_insert(c.intrinsics);
            }
            Ok(Record::Detections(d)) if range.contains(d.image_stamp) => rec.online_detections.push(d),
            Ok(Record::Estimate(e)) if range.contains(e.stamp) => rec.online_estimates.push(*e),
            Ok(_) => {}
            Err(reason) => skipped.push(Skipped {
                file: path.to_path_buf(),
                channel: Some(m.topic.clone()),
                time: Some(m.log_time),
                reason,
            }),
        }
        ControlFlow::Continue(())
    })?;
    if let Some(d) = end.damaged {
        skipped.push(d);
    }
    if let Some(m) = state_mav {
        rec.mav = m;
    }
    rec.states.sort_by_key(|s| s.stamp);
    rec.image_stamps.sort();
    rec.online_estimates.sort_by_key(|e| e.stamp);
    Ok((rec, skipped))
}

/// Indexes every MAV recording of a session folder. A file that cannot be opened is reported
/// and left out; a session with no readable MAV is an error.
pub fn index_session(dir: &Path, range: &TimeRange) -> Result<SessionIndex, OfflineError> {
    let (files, reference_files) = session_files(dir)?;
    let mut mavs = Vec::new();
    let mut skipped = Vec::new();
    for f in &files {
        match index_recording(f, range) {
            Ok((rec, s)) => {
                skipped.extend(s);
                mavs.push(rec);
            }
            Err(e) => skipped.push(Skipped {
                file: f.clone(),
                channel: None,
                time: None,
                reason: e.to_string(),
            }),
        }
    }
    if mavs.is_empty() {
        return Err(OfflineError::Session {
            path: dir.to_path_buf(),
            reason: "no MAV recording could be read".into(),
        });
    }
    mavs.sort_by_key(|m| m.mav);
    Ok(SessionIndex {
        dir: dir.to_path_buf(),
        mavs,
        reference_files,
        skipped,
    })
}
