//! The reference motion for evaluation: the hil's `truth.mcap` (`aircap-hil --truth-record`):
//! the person's pose and joints, the vehicles' true states and every camera shutter (rendered
//! or dropped). Any rate: the job interpolates to its own frame times.

use std::collections::BTreeMap;
use std::ops::ControlFlow;
use std::path::Path;

use aircap_body::BodyPose;
use aircap_body::frames::enu_from_body_model;
use aircap_protocol::{MavId, PersonTruth, Timestamp, VehicleTruth};
use nalgebra::Vector3;
use serde::Deserialize;

use super::error::OfflineError;
use super::mcap_stream::{Skipped, for_each_message};

pub const PERSON_TOPIC: &str = "/truth/person";
pub const VEHICLE_TOPIC: &str = "/truth/vehicle";
pub const CAPTURE_TOPIC: &str = "/truth/capture";

#[derive(Debug, Clone, Copy, Deserialize)]
pub struct CaptureRecord {
    pub mav: MavId,
    pub seq: u64,
    pub stamp: Timestamp,
    pub rendered: bool,
}

/// Per MAV: shutters simulated and frames rendered (the rest were dropped at capture).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CaptureCounts {
    pub shutters: u64,
    pub rendered: u64,
}

#[derive(Debug, Clone, Default)]
pub struct Reference {
    /// Sorted by time.
    pub person: Vec<PersonTruth>,
    pub vehicles: BTreeMap<MavId, Vec<VehicleTruth>>,
    pub captures: BTreeMap<MavId, CaptureCounts>,
    pub capture_records: BTreeMap<MavId, Vec<CaptureRecord>>,
    pub skipped: Vec<Skipped>,
}

/// The person's truth at one instant, interpolated.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthSample {
    pub root_enu_m: Vector3<f64>,
    pub joints_enu_m: Vec<Vector3<f64>>,
    /// The pose in the body-model frame (for e_jp / e_ja), from the nearer sample.
    pub pose: BodyPose,
    pub shape: Vec<f64>,
}

impl Reference {
    pub fn load(path: &Path) -> Result<Reference, OfflineError> {
        let mut r = Reference::default();
        let end = for_each_message(path, |m| {
            let bad = |e: serde_json::Error| Skipped {
                file: path.to_path_buf(),
                channel: Some(m.topic.clone()),
                time: Some(m.log_time),
                reason: format!("undecodable JSON: {e}"),
            };
            match m.topic.as_str() {
                PERSON_TOPIC => match serde_json::from_slice::<PersonTruth>(&m.data) {
                    Ok(p) => r.person.push(p),
                    Err(e) => r.skipped.push(bad(e)),
                },
                VEHICLE_TOPIC => match serde_json::from_slice::<VehicleTruth>(&m.data) {
                    Ok(v) => r.vehicles.entry(v.mav).or_default().push(v),
                    Err(e) => r.skipped.push(bad(e)),
                },
                CAPTURE_TOPIC => match serde_json::from_slice::<CaptureRecord>(&m.data) {
                    Ok(c) => r.capture_records.entry(c.mav).or_default().push(c),
                    Err(e) => r.skipped.push(bad(e)),
                },
                _ => {}
            }
            ControlFlow::Continue(())
        })?;
        r.skipped.extend(end.damaged);
        if r.person.is_empty() {
            return Err(OfflineError::Reference {
                path: path.to_path_buf(),
                reason: format!("no person truth on {PERSON_TOPIC}"),
            });
        }
        r.person.sort_by_key(|p| p.stamp);
        for recs in r.capture_records.values_mut() {
            recs.sort_by_key(|c| c.stamp);
        }
        Ok(r)
    }

    /// Shutters and rendered frames of a MAV within `[from, to]`.
    pub fn captures_between(&self, mav: MavId, from: Timestamp, to: Timestamp) -> CaptureCounts {
        let mut c = CaptureCounts::default();
        for r in self.capture_records.get(&mav).into_iter().flatten() {
            if r.stamp >= from && r.stamp <= to {
                c.shutters += 1;
                c.rendered += r.rendered as u64;
            }
        }
        c
    }

    /// The truth at `t`, linear between the samples around it; `None` farther than
    /// `max_gap_s` from both (outside the reference, or in a hole of it).
    pub fn at(&self, t: Timestamp, max_gap_s: f64) -> Option<TruthSample> {
        let i = self.person.partition_point(|p| p.stamp <= t);
        let a = i.checked_sub(1).and_then(|k| self.person.get(k));
        let b = self.person.get(i);
        let (a, b, k) = match (a, b) {
            (Some(a), Some(b)) => {
                let span = b.stamp.seconds_since(a.stamp);
                if span > 2.0 * max_gap_s {
                    return None;
                }
                (
                    a,
                    b,
                    if span > 0.0 {
                        t.seconds_since(a.stamp) / span
                    } else {
                        0.0
                    },
                )
            }
            (Some(a), None) if t.seconds_since(a.stamp) <= max_gap_s => (a, a, 0.0),
            (None, Some(b)) if b.stamp.seconds_since(t) <= max_gap_s => (b, b, 0.0),
            _ => return None,
        };
        let lerp = |x: &[f64; 3], y: &[f64; 3]| Vector3::from(*x).lerp(&Vector3::from(*y), k);
        let joints: Vec<Vector3<f64>> = a
            .joints_enu_m
            .iter()
            .zip(&b.joints_enu_m)
            .map(|(x, y)| lerp(x, y))
            .collect();
        let near = if k < 0.5 { a } else { b };
        Some(TruthSample {
            root_enu_m: lerp(&a.root_position_enu_m, &b.root_position_enu_m),
            joints_enu_m: joints,
            pose: body_pose_of(near, lerp(&a.root_position_enu_m, &b.root_position_enu_m)),
            shape: near.shape.clone(),
        })
    }
}

/// The truth as a pose of the body model (body-model frame: the fit's parameterisation).
fn body_pose_of(p: &PersonTruth, root_enu_m: Vector3<f64>) -> BodyPose {
    let e = enu_from_body_model();
    let mut pose = BodyPose::rest(p.pose_axis_angle.len().max(1));
    for (j, w) in p.pose_axis_angle.iter().enumerate() {
        pose.joint_axis_angle[j] = Vector3::from(*w);
    }
    if let Some(r) = p.root_orientation.to_rot() {
        pose.joint_axis_angle[0] = (e.inverse() * r).scaled_axis();
    }
    pose.root_translation_m = e.inverse() * root_enu_m;
    pose
}
