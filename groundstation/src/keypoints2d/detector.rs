//! The shape every 2D keypoint detector family shares: one person's crop in (a [`RotatedRoi`]
//! or a person box), that person's keypoints out in full-image pixels with per-keypoint
//! confidence, in the family's own layout. BlazePose ([`super::BlazePose`], MediaPipe-33) and
//! MoveNet ([`super::MoveNet`], COCO-17) implement it, so the offline job runs any list of them
//! on the same ROIs.

use aircap_body::keypoints::KeypointLayout;
use aircap_perception::RgbImage;
use aircap_protocol::PixelRect;

use super::error::KeypointError;
use super::roi::RotatedRoi;
use super::types::PersonKeypoints;

pub trait KeypointDetector {
    /// The model's name from its description (provenance; part of a cache key).
    fn model_name(&self) -> &str;

    /// The layout of [`PersonKeypoints::keypoints`].
    fn layout(&self) -> KeypointLayout;

    /// The person in `roi` (the detector samples that square, rotated crop).
    fn keypoints_in_roi(&mut self, image: &RgbImage<'_>, roi: &RotatedRoi) -> Result<PersonKeypoints, KeypointError>;

    /// The person in an externally given box (the online SSD detector's, a tracker ROI): an
    /// upright square crop around it, enlarged by the family's margin.
    fn keypoints_in_box(
        &mut self,
        image: &RgbImage<'_>,
        person_box: &PixelRect,
    ) -> Result<PersonKeypoints, KeypointError>;
}
