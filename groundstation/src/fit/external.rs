//! External inputs and outputs of the fit (issue 12): a user's own calibrated cameras and 2D
//! keypoints in, parameters / joints / refined cameras out. Format: docs/fitting.md, "External
//! inputs". Parsing and formatting are pure (`&str` ↔ types); the file-system wrappers
//! (`read_*` / `write_*`) are the shell `crate::external_files`. Errors are typed and name the file or camera.
//!
//! * Calibration (one JSON file): `{"cameras": [{"name", "width", "height", "K" (3×3 rows),
//!   "dist" ([k1, k2, p1, p2(, k3)]), "R" (3×3 rows), "t" (metres)}, …]}` with OpenCV's
//!   convention `x_cam = R·x_world + t`; optional `"position_sigma_m"`, `"rotation_sigma_rad"`
//!   (1-σ per axis, weights the camera prior). The world frame must be metric with z up (ENU-like):
//!   the body's heading search and the ground term assume it.
//! * Keypoints (a directory): `DIR/<camera name>/<layout id>/<file>.json`, one OpenPose-style file
//!   per frame (`{"people": [{"pose_keypoints_2d": [x, y, c, …]}]}`), the frame index being the
//!   last run of digits in the file name (OpenPose's `name_000000000012_keypoints.json` works).
//!   Layout ids: `coco17`, `body25`, `halpe26`, `mediapipe33`. Confidence 0 = not detected; of
//!   several people the one with the largest confidence sum is taken.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use aircap_body::keypoints::KeypointLayout;
use aircap_protocol::Timestamp;
use aircap_protocol::camera::Intrinsics;
use aircap_protocol::frames::CameraPose;
use nalgebra::{Matrix3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use super::observation::{Detection, FrameObservation, Keypoint2d, PoseAccuracy, View};

#[derive(Debug, thiserror::Error)]
pub enum ExternalError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{context}: invalid JSON: {source}")]
    Json { context: String, source: serde_json::Error },
    #[error("camera {camera:?}: {what}")]
    BadCalibration { camera: String, what: String },
    #[error("{context}: {values} values are not 3 × {keypoints} keypoints of {layout}")]
    KeypointCount {
        context: String,
        values: usize,
        keypoints: usize,
        layout: &'static str,
    },
    #[error("{0}: not a keypoint layout (coco17, body25, halpe26, mediapipe33)")]
    UnknownLayout(PathBuf),
    #[error("{0}: no frame index (digits) in the file name")]
    NoFrameIndex(PathBuf),
    #[error("{0}: no keypoint files for any calibrated camera")]
    NoFrames(PathBuf),
}

/// One camera of the calibration file, OpenCV conventions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraCalibration {
    pub name: String,
    pub width: u32,
    pub height: u32,
    #[serde(rename = "K")]
    pub k: [[f64; 3]; 3],
    #[serde(default)]
    pub dist: Vec<f64>,
    #[serde(rename = "R")]
    pub r: [[f64; 3]; 3],
    pub t: [f64; 3],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position_sigma_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotation_sigma_rad: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationFile {
    pub cameras: Vec<CameraCalibration>,
}

/// A calibrated camera in the fit's types.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraSetup {
    pub name: String,
    pub intrinsics: Intrinsics,
    pub pose: CameraPose,
    pub accuracy: Option<PoseAccuracy>,
}

fn rows(m: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| m[i][j])
}

fn to_rows(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
}

impl CameraCalibration {
    pub fn to_setup(&self) -> Result<CameraSetup, ExternalError> {
        let bad = |what: &str| ExternalError::BadCalibration {
            camera: self.name.clone(),
            what: what.to_string(),
        };
        let k = rows(&self.k);
        if !k.iter().all(|v| v.is_finite()) || k[(0, 0)] <= 0.0 || k[(1, 1)] <= 0.0 {
            return Err(bad("K needs finite values and positive fx, fy"));
        }
        if k[(0, 1)].abs() > 1e-9
            || k[(1, 0)].abs() > 1e-9
            || (k.row(2) - nalgebra::RowVector3::new(0.0, 0.0, 1.0)).amax() > 1e-9
        {
            return Err(bad("K must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (no skew)"));
        }
        if self.dist.len() > 5 || !self.dist.iter().all(|v| v.is_finite()) {
            return Err(bad("dist takes at most 5 finite coefficients (k1, k2, p1, p2, k3)"));
        }
        if self.width == 0 || self.height == 0 {
            return Err(bad("width and height must be positive"));
        }
        let mut distortion = [0.0; 5];
        distortion[..self.dist.len()].copy_from_slice(&self.dist);
        let pose = CameraPose::from_opencv(&rows(&self.r), &Vector3::from(self.t))
            .ok_or_else(|| bad("R is not a rotation matrix (orthonormal, det +1) or t is not finite"))?;
        let accuracy = match (self.position_sigma_m, self.rotation_sigma_rad) {
            (None, None) => None,
            (p, r) => Some(PoseAccuracy {
                position_sigma_m: p.unwrap_or(super::FitConfig::default().default_camera_accuracy.position_sigma_m),
                rotation_sigma_rad: r.unwrap_or(super::FitConfig::default().default_camera_accuracy.rotation_sigma_rad),
            }),
        };
        Ok(CameraSetup {
            name: self.name.clone(),
            intrinsics: Intrinsics {
                width_px: self.width,
                height_px: self.height,
                fx_px: k[(0, 0)],
                fy_px: k[(1, 1)],
                cx_px: k[(0, 2)],
                cy_px: k[(1, 2)],
                distortion,
            },
            pose,
            accuracy,
        })
    }

    pub fn from_setup(s: &CameraSetup) -> Self {
        let i = &s.intrinsics;
        let (r, t) = s.pose.to_opencv();
        CameraCalibration {
            name: s.name.clone(),
            width: i.width_px,
            height: i.height_px,
            k: [[i.fx_px, 0.0, i.cx_px], [0.0, i.fy_px, i.cy_px], [0.0, 0.0, 1.0]],
            dist: i.distortion.to_vec(),
            r: to_rows(&r),
            t: t.into(),
            position_sigma_m: s.accuracy.map(|a| a.position_sigma_m),
            rotation_sigma_rad: s.accuracy.map(|a| a.rotation_sigma_rad),
        }
    }
}

pub fn parse_calibration(json: &str, context: &str) -> Result<Vec<CameraSetup>, ExternalError> {
    let file: CalibrationFile = serde_json::from_str(json).map_err(|source| ExternalError::Json {
        context: context.to_string(),
        source,
    })?;
    let mut seen = std::collections::BTreeSet::new();
    for c in &file.cameras {
        if !seen.insert(c.name.as_str()) {
            return Err(ExternalError::BadCalibration {
                camera: c.name.clone(),
                what: "name used twice".into(),
            });
        }
    }
    file.cameras.iter().map(|c| c.to_setup()).collect()
}

pub fn format_calibration(cameras: &[CameraSetup]) -> String {
    let file = CalibrationFile {
        cameras: cameras.iter().map(CameraCalibration::from_setup).collect(),
    };
    serde_json::to_string_pretty(&file).unwrap_or_else(|_| unreachable!("plain data serialises"))
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct OpenPosePerson {
    #[serde(default)]
    pose_keypoints_2d: Vec<f64>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct OpenPoseFile {
    #[serde(default = "openpose_version")]
    version: f64,
    #[serde(default)]
    people: Vec<OpenPosePerson>,
}

fn openpose_version() -> f64 {
    1.3
}

/// One OpenPose-style file → the detection of its most confident person (`None`: nobody).
pub fn parse_openpose(json: &str, layout: KeypointLayout, context: &str) -> Result<Option<Detection>, ExternalError> {
    let file: OpenPoseFile = serde_json::from_str(json).map_err(|source| ExternalError::Json {
        context: context.to_string(),
        source,
    })?;
    let k = layout.len();
    let mut best: Option<(f64, Detection)> = None;
    for person in &file.people {
        let v = &person.pose_keypoints_2d;
        if v.len() != 3 * k {
            return Err(ExternalError::KeypointCount {
                context: context.to_string(),
                values: v.len(),
                keypoints: k,
                layout: layout.id(),
            });
        }
        let keypoints: Vec<Option<Keypoint2d>> = v
            .chunks_exact(3)
            .map(|c| {
                (c[2] > 0.0 && c.iter().all(|x| x.is_finite())).then(|| Keypoint2d {
                    pixel_px: Vector2::new(c[0], c[1]),
                    confidence: c[2].min(1.0),
                })
            })
            .collect();
        let score: f64 = keypoints.iter().flatten().map(|p| p.confidence).sum();
        if best.as_ref().is_none_or(|(s, _)| score > *s) {
            best = Some((score, Detection { layout, keypoints }));
        }
    }
    Ok(best.map(|(_, d)| d))
}

pub fn format_openpose(detection: Option<&Detection>) -> String {
    let people = detection
        .map(|d| {
            vec![OpenPosePerson {
                pose_keypoints_2d: d
                    .keypoints
                    .iter()
                    .flat_map(|k| match k {
                        Some(k) => [k.pixel_px.x, k.pixel_px.y, k.confidence],
                        None => [0.0, 0.0, 0.0],
                    })
                    .collect(),
            }]
        })
        .unwrap_or_default();
    serde_json::to_string(&OpenPoseFile { version: 1.3, people }).unwrap_or_else(|_| unreachable!("plain data"))
}

/// The frame index of a keypoint file: the last run of digits in its stem.
pub fn frame_index(path: &Path) -> Option<u64> {
    let stem = path.file_stem()?.to_str()?;
    let digits: String = stem
        .chars()
        .rev()
        .skip_while(|c| !c.is_ascii_digit())
        .take_while(|c| c.is_ascii_digit())
        .collect();
    digits.chars().rev().collect::<String>().parse().ok()
}

/// Frames from per-camera, per-frame detections: frame `f` at `f / fps` seconds; every camera
/// with a file for the frame joins it with its static calibration.
pub fn assemble_frames(
    cameras: &[CameraSetup],
    detections: &BTreeMap<u64, BTreeMap<usize, Vec<Detection>>>,
    fps: f64,
) -> Vec<FrameObservation> {
    detections
        .iter()
        .map(|(&f, per_cam)| {
            let timestamp = Timestamp::from_secs_f64(f as f64 / fps);
            FrameObservation {
                timestamp,
                views: per_cam
                    .iter()
                    .filter_map(|(&c, dets)| {
                        let cam = cameras.get(c)?;
                        Some(View {
                            camera: c,
                            timestamp,
                            intrinsics: cam.intrinsics,
                            logged_pose: cam.pose,
                            detections: dets.clone(),
                            accuracy: cam.accuracy,
                        })
                    })
                    .collect(),
            }
        })
        .collect()
}

/// One fitted frame as written to `parameters.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameParameters {
    pub frame: usize,
    pub timestamp_s: f64,
    /// Pelvis position in the body-model frame (`world = enu_from_body_model · body`).
    pub root_translation_m: [f64; 3],
    pub joint_axis_angle_rad: Vec<[f64; 3]>,
    pub shape: Vec<f64>,
    pub cost: Option<f64>,
    pub informative_views: usize,
    pub low_confidence: bool,
}

/// One frame's joints in the world frame (`joints.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameJoints {
    pub frame: usize,
    pub joints_world_m: Vec<[f64; 3]>,
}

/// The written parameters of every frame (`frames[k]` is frame `k`).
pub fn frame_parameters(fits: &[super::FrameFit], frames: &[FrameObservation]) -> Vec<FrameParameters> {
    fits.iter()
        .zip(frames)
        .enumerate()
        .map(|(k, (f, o))| FrameParameters {
            frame: k,
            timestamp_s: o.timestamp.as_secs_f64(),
            root_translation_m: f.state.pose.root_translation_m.into(),
            joint_axis_angle_rad: f.state.pose.joint_axis_angle.iter().map(|w| (*w).into()).collect(),
            shape: f.state.shape.0.clone(),
            cost: f.cost.is_finite().then_some(f.cost),
            informative_views: f.informative_views,
            low_confidence: f.low_confidence,
        })
        .collect()
}

pub fn frame_joints(model: &aircap_body::BodyModel, fits: &[super::FrameFit]) -> Vec<FrameJoints> {
    let e = aircap_body::frames::enu_from_body_model();
    fits.iter()
        .enumerate()
        .map(|(k, f)| FrameJoints {
            frame: k,
            joints_world_m: model
                .joints(&f.state.pose, &f.state.shape)
                .iter()
                .map(|p| (e * p).into())
                .collect(),
        })
        .collect()
}

/// The calibration with each camera's mean correction over the confidently fitted frames that
/// saw it (the calibration file is static; the fit corrects it per frame).
pub fn refined_cameras(
    cameras: &[CameraSetup],
    fits: &[super::FrameFit],
    frames: &[FrameObservation],
) -> Vec<CameraSetup> {
    cameras
        .iter()
        .enumerate()
        .map(|(c, cam)| {
            let corrections: Vec<_> = fits
                .iter()
                .zip(frames)
                .filter(|(f, o)| !f.low_confidence && f.cost.is_finite() && o.views.iter().any(|v| v.camera == c))
                .filter_map(|(f, _)| f.state.cameras.get(c).copied())
                .collect();
            if corrections.is_empty() {
                return cam.clone();
            }
            let n = corrections.len() as f64;
            let mean = super::params::CameraCorrection {
                rotation_rad: corrections.iter().map(|k| k.rotation_rad).sum::<Vector3<f64>>() / n,
                translation_m: corrections.iter().map(|k| k.translation_m).sum::<Vector3<f64>>() / n,
            };
            CameraSetup {
                pose: mean.apply(&cam.pose),
                ..cam.clone()
            }
        })
        .collect()
}

/// `report.json`: what ran and how well the result matches the detections.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    pub frames: usize,
    pub low_confidence_frames: usize,
    pub cameras: usize,
    pub mode: String,
    pub refine_cameras_requested: bool,
    pub refinement_accepted: bool,
    /// Median held-out pixel error with refinement / logged cameras (the acceptance check).
    pub holdout_refined_px: Option<f64>,
    pub holdout_logged_px: Option<f64>,
    /// Median reprojection error of the final fit over all usable keypoints.
    pub median_reprojection_px: Option<f64>,
    /// `motion.bvh`: frames, frame rate and the time (s, keypoint-file clock) of its first frame.
    pub bvh_frames: usize,
    pub bvh_fps: f64,
    pub bvh_start_s: Option<f64>,
    pub note: String,
}
