//! What the keypoint detector returns: per person, 33 keypoints in the MediaPipe layout
//! (full-image pixels, protocol convention: the centre of the top-left pixel is (0, 0)).

use aircap_body::keypoints::KeypointLayout;
use aircap_protocol::PixelRect;

use super::roi::RotatedRoi;

pub use aircap_perception::landmark_description::MEDIAPIPE33_LEN;

/// The MediaPipe-33 keypoint names in output order (as `aircap_body` spells them).
pub fn mediapipe33_names() -> &'static [&'static str] {
    KeypointLayout::MediaPipe33.names()
}

/// One 2D keypoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keypoint2d {
    pub x_px: f64,
    pub y_px: f64,
    /// In 0..1: sigmoid(visibility) × sigmoid(presence) of the landmark model, i.e. the chance
    /// that the point is inside the crop and not occluded.
    pub confidence: f64,
}

/// The person detector's output (stage 1), full-image pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseDetection {
    /// The detector's box. BlazePose's detector is a face-detector proxy: this is the *face*
    /// box, not the body's.
    pub face_box: PixelRect,
    /// Hip centre, a point on the circle circumscribing the body, shoulder centre, a point on
    /// the circle circumscribing the upper body (the model's alignment keypoints).
    pub alignment_px: [[f64; 2]; 4],
    pub score: f64,
}

impl PoseDetection {
    pub fn hip_centre_px(&self) -> [f64; 2] {
        self.alignment_px[0]
    }

    /// Radius of the circle circumscribing the whole body, pixels.
    pub fn body_radius_px(&self) -> f64 {
        let [a, b] = [self.alignment_px[0], self.alignment_px[1]];
        (b[0] - a[0]).hypot(b[1] - a[1])
    }
}

/// One person's keypoints.
#[derive(Debug, Clone, PartialEq)]
pub struct PersonKeypoints {
    /// [`MEDIAPIPE33_LEN`] keypoints in the order of [`mediapipe33_names`].
    pub keypoints: Vec<Keypoint2d>,
    /// The box of the keypoints the model says are present (presence ≥ ½), clipped to the
    /// image; the whole ROI's box when none are.
    pub person_box: PixelRect,
    /// The rotated square crop the landmark model saw.
    pub roi: RotatedRoi,
    /// The landmark model's probability that a person is in the crop.
    pub presence: f64,
    /// Stage 1's detection; `None` when the caller gave the box.
    pub detection: Option<PoseDetection>,
}
