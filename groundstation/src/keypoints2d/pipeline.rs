//! The two-stage BlazePose pipeline: person detector → rotated ROI → landmark model, or an
//! externally given person box (online SSD detector, tracker ROI) → landmark model.

use aircap_perception::{CropRect, RgbImage};
use aircap_protocol::PixelRect;

use super::detector::KeypointDetector;
use super::error::KeypointError;
use super::landmark_model::LandmarkModel;
use super::model_files::ModelFiles;
use super::pose_detector::PoseDetectorModel;
use super::roi::{POSE_ROI_SCALE, RotatedRoi};
use super::types::{PersonKeypoints, PoseDetection};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeypointConfig {
    /// ONNX Runtime intra-op threads per model.
    pub intra_threads: usize,
    /// Stage 1 score threshold; `None` = the description's (MediaPipe: 0.5).
    pub min_detection_score: Option<f64>,
    /// At most this many people per image from stage 1, best first.
    pub max_persons: usize,
    /// People whose landmark presence is below this are dropped by [`BlazePose::detect`]
    /// (MediaPipe's `min_pose_presence_confidence`).
    pub min_presence: f64,
    /// Extra landmark passes on the ROI the previous pass's auxiliary points give (MediaPipe
    /// does this from frame to frame when tracking). It straightens the crop for a leaning
    /// person and re-centres a loose box.
    pub refine_passes: usize,
}

impl Default for KeypointConfig {
    fn default() -> Self {
        KeypointConfig {
            intra_threads: 1,
            min_detection_score: None,
            max_persons: 4,
            min_presence: 0.5,
            refine_passes: 1,
        }
    }
}

/// BlazePose (detector + landmark model full) in ONNX Runtime.
#[derive(Debug)]
pub struct BlazePose {
    pub detector: PoseDetectorModel,
    pub landmarks: LandmarkModel,
    config: KeypointConfig,
}

impl BlazePose {
    pub fn load(files: &ModelFiles, config: KeypointConfig) -> Result<Self, KeypointError> {
        let detector = PoseDetectorModel::load(&files.pose_detector, &files.ort_library, config.intra_threads)?;
        let landmarks = LandmarkModel::load(&files.landmarks, &files.ort_library, config.intra_threads)?;
        Ok(BlazePose {
            detector,
            landmarks,
            config,
        })
    }

    pub fn config(&self) -> &KeypointConfig {
        &self.config
    }

    /// Stage 1 only: the people the detector finds in `crop`, best first.
    pub fn detect_people(&mut self, image: &RgbImage<'_>, crop: CropRect) -> Result<Vec<PoseDetection>, KeypointError> {
        let mut d = self.detector.detect(image, crop, self.config.min_detection_score)?;
        d.truncate(self.config.max_persons);
        Ok(d)
    }

    /// Both stages on the whole image: every detected person whose landmark presence reaches
    /// `min_presence`.
    pub fn detect(&mut self, image: &RgbImage<'_>) -> Result<Vec<PersonKeypoints>, KeypointError> {
        self.detect_in(image, CropRect::full(image.width_px, image.height_px))
    }

    /// Both stages with stage 1 on `crop` only: a small figure (the 60 px person of the
    /// formation geometry) is found when the crop around a tracker ROI or SSD box is searched,
    /// not in the whole frame squeezed into 224².
    pub fn detect_in(&mut self, image: &RgbImage<'_>, crop: CropRect) -> Result<Vec<PersonKeypoints>, KeypointError> {
        let mut out = Vec::new();
        for det in self.detect_people(image, crop)? {
            let Some(roi) = RotatedRoi::from_alignment(det.alignment_px[0], det.alignment_px[1], POSE_ROI_SCALE) else {
                continue;
            };
            let person = self.keypoints_in_roi(image, &roi, Some(det))?;
            if person.presence >= self.config.min_presence {
                out.push(person);
            }
        }
        Ok(out)
    }

    /// Stage 2 on a person box given from outside (e.g. the SSD detector's): an upright square
    /// crop around it, enlarged as MediaPipe enlarges its ROIs, then refined.
    pub fn keypoints_in_box(
        &mut self,
        image: &RgbImage<'_>,
        person_box: &PixelRect,
    ) -> Result<PersonKeypoints, KeypointError> {
        let r = person_box;
        let roi = RotatedRoi::from_box(r, POSE_ROI_SCALE)
            .ok_or(KeypointError::BadBox([r.x_min_px, r.y_min_px, r.x_max_px, r.y_max_px]))?;
        self.keypoints_in_roi(image, &roi, None)
    }

    /// The square crop (in whole pixels, clamped to the image) around a box enlarged by
    /// `scale`, for [`BlazePose::detect_in`].
    pub fn search_crop(image: &RgbImage<'_>, person_box: &PixelRect, scale: f64) -> Option<CropRect> {
        let roi = RotatedRoi::from_box(person_box, scale)?;
        let half = 0.5 * roi.size_px;
        let x0 = (roi.centre_x_px - half + 0.5).floor().max(0.0);
        let y0 = (roi.centre_y_px - half + 0.5).floor().max(0.0);
        let x1 = (roi.centre_x_px + half + 0.5).ceil().min(image.width_px as f64);
        let y1 = (roi.centre_y_px + half + 0.5).ceil().min(image.height_px as f64);
        (x1 > x0 && y1 > y0).then_some(CropRect {
            x0_px: x0 as u32,
            y0_px: y0 as u32,
            width_px: (x1 - x0) as u32,
            height_px: (y1 - y0) as u32,
        })
    }

    /// Stage 2 on a ROI, with [`KeypointConfig::refine_passes`] extra passes; the pass with the
    /// highest presence wins.
    pub fn keypoints_in_roi(
        &mut self,
        image: &RgbImage<'_>,
        roi: &RotatedRoi,
        detection: Option<PoseDetection>,
    ) -> Result<PersonKeypoints, KeypointError> {
        let (mut best_lm, mut best_presence) = self.landmarks.run(image, roi)?;
        let mut best_roi = *roi;
        let mut next = best_lm.tracking_roi();
        for _ in 0..self.config.refine_passes {
            let Some(r) = next else { break };
            let (lm, presence) = self.landmarks.run(image, &r)?;
            next = lm.tracking_roi();
            if presence >= best_presence {
                (best_lm, best_presence, best_roi) = (lm, presence, r);
            }
        }
        let person_box = best_lm.person_box(image.width_px, image.height_px, &best_roi.bounds());
        Ok(PersonKeypoints {
            keypoints: best_lm.keypoints,
            person_box,
            roi: best_roi,
            presence: best_presence,
            detection,
        })
    }
}

impl KeypointDetector for BlazePose {
    fn model_name(&self) -> &str {
        &self.landmarks.description().name
    }

    fn layout(&self) -> aircap_body::keypoints::KeypointLayout {
        aircap_body::keypoints::KeypointLayout::MediaPipe33
    }

    fn keypoints_in_roi(&mut self, image: &RgbImage<'_>, roi: &RotatedRoi) -> Result<PersonKeypoints, KeypointError> {
        BlazePose::keypoints_in_roi(self, image, roi, None)
    }

    fn keypoints_in_box(
        &mut self,
        image: &RgbImage<'_>,
        person_box: &PixelRect,
    ) -> Result<PersonKeypoints, KeypointError> {
        BlazePose::keypoints_in_box(self, image, person_box)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_search_crop_is_the_enlarged_square_clamped_to_the_image() {
        let data = vec![0u8; 100 * 80 * 3];
        let img = RgbImage::new(100, 80, &data).unwrap();
        // A 10×20 box centred at (50, 40), doubled: a 40 px square.
        let b = PixelRect {
            x_min_px: 45.0,
            y_min_px: 30.0,
            x_max_px: 55.0,
            y_max_px: 50.0,
        };
        let c = BlazePose::search_crop(&img, &b, 2.0).unwrap();
        assert_eq!(
            c,
            CropRect {
                x0_px: 30,
                y0_px: 20,
                width_px: 41,
                height_px: 41
            }
        );
        // At the corner the square is cut by the image.
        let corner = PixelRect {
            x_min_px: 90.0,
            y_min_px: 70.0,
            x_max_px: 99.0,
            y_max_px: 79.0,
        };
        let c = BlazePose::search_crop(&img, &corner, 2.0).unwrap();
        assert_eq!((c.x0_px + c.width_px, c.y0_px + c.height_px), (100, 80));
        let nan = PixelRect {
            x_min_px: f64::NAN,
            ..b
        };
        assert!(BlazePose::search_crop(&img, &nan, 2.0).is_none());
    }
}
