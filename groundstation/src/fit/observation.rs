//! What the fit sees in one frame: per camera, its intrinsics, logged pose and 2D detections.

use aircap_body::keypoints::KeypointLayout;
use aircap_protocol::Timestamp;
use aircap_protocol::camera::Intrinsics;
use aircap_protocol::frames::CameraPose;
use nalgebra::Vector2;

/// One detected keypoint: pixel and confidence in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keypoint2d {
    pub pixel_px: Vector2<f64>,
    pub confidence: f64,
}

/// One detector's output for one person in one image; `None` = keypoint not detected.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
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
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// Index of the camera in the fleet (stable over the sequence; its correction slot).
    pub camera: usize,
    /// When this image was taken (unsynchronised cameras: not the frame time).
    pub timestamp: Timestamp,
    pub intrinsics: Intrinsics,
    /// Logged extrinsics at `timestamp` (self-pose ∘ mount).
    pub logged_pose: CameraPose,
    pub detections: Vec<Detection>,
}

/// Everything observed for one fitted frame.
#[derive(Debug, Clone, PartialEq)]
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
