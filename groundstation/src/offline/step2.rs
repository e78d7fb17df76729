//! Paper Step 2, offline: the person detector on every recorded frame, every box projected to
//! a 3D body-centre measurement from its MAV's believed camera pose, then the fleet filter
//! and RTS smoother ([`super::fleet_smoother`]) over the whole session. Gives the refined
//! person track, an ROI for every image and offset-corrected camera extrinsics.

use aircap_perception::cdt::CdtParams;
use aircap_perception::projection::pose_uncertainty;
use aircap_perception::projection::{PersonModel, box_to_point, point_to_roi};
use aircap_protocol::frames::CameraPose;
use aircap_protocol::{BoxDetection, CameraCalibration, PixelRect, Timestamp};
use nalgebra::Matrix3;

use super::fleet_smoother::{FleetMeasurement, TrackPoint, smooth};
use super::poses::corrected;

/// One recorded image after the detector: its believed camera pose and person boxes.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectedImage {
    pub mav_index: usize,
    pub stamp: Timestamp,
    pub believed_pose: CameraPose,
    pub antenna_cov_m2: Matrix3<f64>,
    pub boxes: Vec<BoxDetection>,
}

/// Step 2's result for one image.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RefinedImage {
    pub mav_index: usize,
    pub stamp: Timestamp,
    /// Camera extrinsics with the smoothed self-localisation offset removed.
    pub corrected_pose: CameraPose,
    pub believed_pose: CameraPose,
    /// Where the person is in this image (the smoothed track projected, ±2σ); `None`
    /// without a track or with the person behind the camera.
    pub roi: Option<PixelRect>,
    /// The detector box the keypoint model should crop: the best box whose centre lies in the
    /// ROI, else the ROI's tight core (head-to-feet, σ = 0).
    pub person_box: Option<PixelRect>,
    pub filtered: Option<TrackPoint>,
    pub smoothed: Option<TrackPoint>,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Step2Result {
    pub images: Vec<RefinedImage>,
    pub measurements: usize,
    pub accepted: usize,
    pub gated: usize,
    pub unprojectable: usize,
}

/// Runs the projection, filter, smoother and ROI prediction over all detected images.
pub fn refine(
    calibrations: &[CameraCalibration],
    images: &[DetectedImage],
    params: &CdtParams,
    person: &PersonModel,
    roi_sigma_scale: f64,
) -> Step2Result {
    let mut groups = Vec::new();
    let mut unprojectable = 0;
    for im in images {
        let cal = &calibrations[im.mav_index];
        let unc = pose_uncertainty(&im.believed_pose, &cal.mount, Some(im.antenna_cov_m2));
        let mut group: Vec<FleetMeasurement> = Vec::new();
        for b in &im.boxes {
            match box_to_point(&cal.intrinsics, &im.believed_pose, &unc, person, b) {
                Ok(p) => group.push(FleetMeasurement {
                    stamp: im.stamp,
                    mav_index: im.mav_index,
                    position_enu_m: p.centre_enu_m,
                    cov_m2: p.cov_m2,
                }),
                Err(_) => unprojectable += 1,
            }
        }
        if !group.is_empty() {
            groups.push(group);
        }
    }
    let measurements = groups.iter().map(Vec::len).sum();
    let queries: Vec<Timestamp> = images.iter().map(|i| i.stamp).collect();
    let (filtered, smoothed, accepted, gated) = smooth(params, calibrations.len(), &groups, &queries);
    let refined = images
        .iter()
        .zip(filtered)
        .zip(smoothed)
        .map(|((im, f), s)| {
            let cal = &calibrations[im.mav_index];
            let offset = s
                .as_ref()
                .and_then(|s| s.offsets_enu_m.get(im.mav_index).copied())
                .unwrap_or_default();
            let corrected_pose = corrected(&im.believed_pose, &offset);
            let roi_of = |scale: f64| {
                s.as_ref().filter(|s| s.supported).and_then(|s| {
                    point_to_roi(
                        &cal.intrinsics,
                        &corrected_pose,
                        person,
                        &s.position_enu_m,
                        &s.position_cov_m2,
                        scale,
                    )
                    .map(|r| r.rect)
                })
            };
            let roi = roi_of(roi_sigma_scale).map(|r| clip(&r, cal));
            let person_box = roi.and_then(|roi| {
                let inside = |b: &&BoxDetection| {
                    let (cx, cy) = (
                        0.5 * (b.rect.x_min_px + b.rect.x_max_px),
                        0.5 * (b.rect.y_min_px + b.rect.y_max_px),
                    );
                    cx >= roi.x_min_px && cx <= roi.x_max_px && cy >= roi.y_min_px && cy <= roi.y_max_px
                };
                im.boxes
                    .iter()
                    .filter(inside)
                    .max_by(|a, b| a.score.total_cmp(&b.score))
                    .map(|b| b.rect)
                    .or_else(|| roi_of(0.0).map(|r| clip(&r, cal)))
            });
            RefinedImage {
                mav_index: im.mav_index,
                stamp: im.stamp,
                corrected_pose,
                believed_pose: im.believed_pose,
                roi,
                person_box,
                filtered: f,
                smoothed: s,
            }
        })
        .collect();
    Step2Result {
        images: refined,
        measurements,
        accepted,
        gated,
        unprojectable,
    }
}

fn clip(r: &PixelRect, cal: &CameraCalibration) -> PixelRect {
    let (w, h) = (cal.intrinsics.width_px as f64, cal.intrinsics.height_px as f64);
    PixelRect {
        x_min_px: r.x_min_px.clamp(0.0, w),
        y_min_px: r.y_min_px.clamp(0.0, h),
        x_max_px: r.x_max_px.clamp(0.0, w),
        y_max_px: r.y_max_px.clamp(0.0, h),
    }
}
