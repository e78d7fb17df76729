//! The perception loop's pure core, one per MAV: the pose history, the CDT filter and the
//! projections between them. No I/O, no clock, no tokio: the task (`super::task`) feeds it
//! messages and publishes what it returns; tests drive it directly.
//!
//! Self-offset correction (the original's feedback of the CDT offset into the self-pose):
//! own boxes are projected from the *believed* camera pose, because the filter models own
//! measurements as position + offset; the detections published to teammates and the ROI use
//! the *corrected* camera pose (believed position − offset), since teammates treat our
//! measurements as observing the position only.

use std::collections::BTreeMap;

use aircap_protocol::frames::{CameraMount, CameraPose};
use aircap_protocol::{CameraCalibration, CameraFrame, MavId, PersonDetections, PersonEstimate, VehicleState};
use nalgebra::{Matrix3, Vector3};

use aircap_perception::cdt::{CdtFilter, InvalidCdtParams, MeasurementOutcome, Observer, PersonMeasurement};
pub use aircap_perception::projection::pose_uncertainty;
use aircap_perception::projection::{PersonModel, PoseUncertainty, box_to_point, point_to_roi};
use aircap_perception::roi::RoiFeedback;

use super::task_config::PerceptionConfig;
use super::worker::DetectionJob;
use crate::camera::CapturedFrame;
use crate::camera::pose_history::{PoseHistory, PoseLookupError, PoseSample};

/// Counters for health reporting.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LoopCounters {
    pub frames_without_pose: u64,
    pub own_boxes_unprojectable: u64,
    pub teammate_detections_without_calibration: u64,
    pub teammate_boxes_unprojectable: u64,
    pub bad_states: u64,
}

/// What a self-pose message produces.
#[derive(Debug, Clone, PartialEq)]
pub struct StateOutput {
    pub estimate: PersonEstimate,
    /// Where the person appears now (`None`: no track, or the person behind the camera); for
    /// the record: the detector uses the ROI predicted for each image's own capture time.
    pub roi: Option<RoiFeedback>,
}

pub struct PerceptionCore {
    me: MavId,
    calibration: CameraCalibration,
    person: PersonModel,
    roi_sigma_scale: f64,
    filter: CdtFilter,
    history: PoseHistory,
    /// Latest own position covariance (antenna), world ENU.
    own_position_cov_m2: Option<Matrix3<f64>>,
    teammate_calibrations: BTreeMap<MavId, CameraCalibration>,
    counters: LoopCounters,
}

fn finite_cov(c: &[[f64; 3]; 3]) -> Option<Matrix3<f64>> {
    let m = Matrix3::from_fn(|r, k| c[r][k]);
    (m.iter().all(|v| v.is_finite()) && (0..3).all(|i| m[(i, i)] >= 0.0)).then_some(m)
}

impl PerceptionCore {
    pub fn new(me: MavId, calibration: CameraCalibration, cfg: &PerceptionConfig) -> Result<Self, InvalidCdtParams> {
        Ok(PerceptionCore {
            me,
            calibration,
            person: cfg.person,
            roi_sigma_scale: cfg.roi_sigma_scale,
            filter: CdtFilter::new(me, cfg.cdt.clone())?,
            history: PoseHistory::new(cfg.pose_history_s, cfg.max_pose_extrapolation_s),
            own_position_cov_m2: None,
            teammate_calibrations: BTreeMap::new(),
            counters: LoopCounters::default(),
        })
    }

    pub fn me(&self) -> MavId {
        self.me
    }

    pub fn filter(&self) -> &CdtFilter {
        &self.filter
    }

    pub fn counters(&self) -> LoopCounters {
        self.counters
    }

    /// A teammate's camera calibration (latest wins).
    pub fn set_teammate_calibration(&mut self, c: CameraCalibration) {
        self.teammate_calibrations.insert(c.mav, c);
    }

    /// An own self-pose message: remember the pose, advance the filter, return the estimate to
    /// publish and the ROI to feed back. `None` for a state of another MAV or with a bad attitude.
    pub fn on_state(&mut self, s: &VehicleState) -> Option<StateOutput> {
        let Some(enu_from_frd) = s.attitude.to_rot().filter(|_| s.mav == self.me) else {
            self.counters.bad_states += 1;
            return None;
        };
        let position_enu_m = Vector3::from(s.position_enu_m);
        if !position_enu_m.iter().all(|v| v.is_finite()) {
            self.counters.bad_states += 1;
            return None;
        }
        self.history.push(PoseSample {
            stamp: s.stamp,
            position_enu_m,
            enu_from_frd,
        });
        self.own_position_cov_m2 = finite_cov(&s.position_cov_m2);
        self.filter.predict_to(s.stamp);
        let pose = self
            .calibration
            .mount
            .camera_pose(&self.filter.corrected_position_enu_m(&position_enu_m), &enu_from_frd);
        let roi = self.roi_at(s.stamp, &pose);
        Some(StateOutput {
            estimate: self.filter.estimate(),
            roi,
        })
    }

    /// Where the tracked person should appear at `t` seen from `pose`: the track at `t` (in
    /// the cached past for an image that waited in the pipeline, so the ROI does not run ahead
    /// of the image), projected with its uncertainty.
    fn roi_at(&self, t: aircap_protocol::Timestamp, pose: &CameraPose) -> Option<RoiFeedback> {
        let st = self.filter.state_at(t)?;
        let cov = st.p.fixed_view::<3, 3>(0, 0).into_owned();
        point_to_roi(
            &self.calibration.intrinsics,
            pose,
            &self.person,
            &st.position(),
            &cov,
            self.roi_sigma_scale,
        )
        .map(|r| RoiFeedback { stamp: t, rect: r.rect })
    }

    /// The detector job for a captured frame: the believed camera pose at its capture time and
    /// the ROI for that time (from the offset-corrected pose).
    pub fn job_for(&mut self, f: CapturedFrame) -> Result<DetectionJob, PoseLookupError> {
        let pose = self
            .history
            .camera_pose_at(f.stamp, &self.calibration.mount)
            .inspect_err(|_| self.counters.frames_without_pose += 1)?;
        let mut corrected = pose;
        corrected.position_enu_m -= self.filter.self_offset_enu_m();
        let roi = self.roi_at(f.stamp, &corrected);
        Ok(DetectionJob {
            roi,
            frame: CameraFrame {
                mav: self.me,
                stamp: f.stamp,
                seq: f.seq,
                width_px: f.width_px,
                height_px: f.height_px,
                encoding: f.encoding,
                data: f.data,
                truth: f.truth,
            },
            camera_pose: pose,
        })
    }

    /// Own detections (camera pose = believed pose at capture): update the filter and return
    /// the message to publish, whose camera pose is corrected by the current offset estimate.
    pub fn on_own_detections(&mut self, d: PersonDetections) -> (PersonDetections, Option<MeasurementOutcome>) {
        let outcome = d.camera_pose.to_camera_pose().and_then(|pose| {
            let unc = pose_uncertainty(&pose, &self.calibration.mount, self.own_position_cov_m2);
            let points = self.project(&self.calibration.intrinsics.clone(), &pose, &unc, &d, true);
            (!points.is_empty()).then(|| self.filter.add_candidates(Observer::Own, points))
        });
        let mut out = d;
        if let Some(mut pose) = out.camera_pose.to_camera_pose() {
            pose.position_enu_m -= self.filter.self_offset_enu_m();
            out.camera_pose = pose.to_wire();
        }
        (out, outcome)
    }

    /// A teammate's detections, projected with its calibration (needed) and position
    /// covariance from its latest state (typical figures without one).
    pub fn on_teammate_detections(
        &mut self,
        d: &PersonDetections,
        state: Option<&VehicleState>,
    ) -> Option<MeasurementOutcome> {
        if d.mav == self.me {
            return None;
        }
        let Some(calib) = self.teammate_calibrations.get(&d.mav).cloned() else {
            self.counters.teammate_detections_without_calibration += 1;
            return None;
        };
        let pose = d.camera_pose.to_camera_pose()?;
        let cov = state.and_then(|s| finite_cov(&s.position_cov_m2));
        let unc = pose_uncertainty(&pose, &calib.mount, cov);
        let points = self.project(&calib.intrinsics, &pose, &unc, d, false);
        (!points.is_empty()).then(|| self.filter.add_candidates(Observer::Teammate, points))
    }

    fn project(
        &mut self,
        intr: &aircap_protocol::camera::Intrinsics,
        pose: &CameraPose,
        unc: &PoseUncertainty,
        d: &PersonDetections,
        own: bool,
    ) -> Vec<PersonMeasurement> {
        let mut out = Vec::with_capacity(d.detections.len());
        for b in &d.detections {
            match box_to_point(intr, pose, unc, &self.person, b) {
                Ok(p) => out.push(PersonMeasurement {
                    stamp: d.image_stamp,
                    position_enu_m: p.centre_enu_m,
                    cov_m2: p.cov_m2,
                }),
                Err(_) if own => self.counters.own_boxes_unprojectable += 1,
                Err(_) => self.counters.teammate_boxes_unprojectable += 1,
            }
        }
        out
    }
}
