//! What the fit sees in one frame: per camera, its intrinsics, logged pose and 2D detections.

use aircap_body::keypoints::KeypointLayout;
use aircap_protocol::Timestamp;
use aircap_protocol::camera::Intrinsics;
use aircap_protocol::frames::CameraPose;
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// Serialises a [`KeypointLayout`] as its id (`coco17`, `body25`, `halpe26`, `mediapipe33`).
mod layout_id {
    use aircap_body::keypoints::KeypointLayout;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(l: &KeypointLayout, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(l.id())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<KeypointLayout, D::Error> {
        let id = String::deserialize(d)?;
        KeypointLayout::from_id(&id).ok_or_else(|| serde::de::Error::custom(format!("unknown keypoint layout {id:?}")))
    }
}

/// Reported 1-σ accuracy of a logged camera pose, per axis (e.g. from the autopilot's GPS/EKF
/// estimate): position in metres, orientation in radians. It weights that camera's extrinsic prior.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseAccuracy {
    pub position_sigma_m: f64,
    pub rotation_sigma_rad: f64,
}

/// One detected keypoint: pixel and confidence in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Keypoint2d {
    pub pixel_px: Vector2<f64>,
    pub confidence: f64,
}

/// One detector's output for one person in one image; `None` = keypoint not detected.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    #[serde(with = "layout_id")]
    pub layout: KeypointLayout,
    pub keypoints: Vec<Option<Keypoint2d>>,
}

impl Detection {
    /// Keypoints that count (finite pixel, confidence above `min_confidence`).
    pub fn usable(&self, min_confidence: f64) -> usize {
        self.keypoints
            .iter()
            .flatten()
            .filter(|k| k.confidence > min_confidence && k.pixel_px.iter().all(|v| v.is_finite()))
            .count()
    }
}

/// One camera's image at (or near) the frame time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct View {
    /// Index of the camera in the fleet (stable over the sequence; its correction slot).
    pub camera: usize,
    /// When this image was taken (unsynchronised cameras: not the frame time).
    pub timestamp: Timestamp,
    pub intrinsics: Intrinsics,
    /// Logged extrinsics at `timestamp` (self-pose ∘ mount).
    pub logged_pose: CameraPose,
    pub detections: Vec<Detection>,
    /// Reported accuracy of `logged_pose`; `None`: the config's default accuracy.
    #[serde(default)]
    pub accuracy: Option<PoseAccuracy>,
}

/// Everything observed for one fitted frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameObservation {
    pub timestamp: Timestamp,
    pub views: Vec<View>,
}

impl FrameObservation {
    /// Views with at least `min_keypoints` usable keypoints.
    pub fn informative_views(&self, min_keypoints: usize, min_confidence: f64) -> usize {
        self.views
            .iter()
            .filter(|v| v.detections.iter().map(|d| d.usable(min_confidence)).sum::<usize>() >= min_keypoints)
            .count()
    }

    /// Total usable keypoints over all views and detectors.
    pub fn num_keypoints(&self, min_confidence: f64) -> usize {
        self.views
            .iter()
            .flat_map(|v| &v.detections)
            .map(|d| d.usable(min_confidence))
            .sum()
    }
}
