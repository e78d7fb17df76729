//! The MAV pose history and its interpolation at a camera's capture time (pure).

use std::collections::VecDeque;

use aircap_protocol::Timestamp;
use aircap_protocol::frames::{CameraMount, CameraPose, Rot};
use nalgebra::Vector3;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseSample {
    pub stamp: Timestamp,
    pub position_enu_m: Vector3<f64>,
    pub enu_from_frd: Rot,
}

#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum PoseLookupError {
    #[error("no vehicle pose yet")]
    Empty,
    #[error("capture time {stamp} is {by_s:.3} s before the oldest pose kept")]
    TooOld { stamp: Timestamp, by_s: f64 },
    #[error("capture time {stamp} is {by_s:.3} s after the newest pose (more than the extrapolation limit)")]
    TooNew { stamp: Timestamp, by_s: f64 },
}

/// A time-ordered window of vehicle poses.
#[derive(Debug, Clone)]
pub struct PoseHistory {
    samples: VecDeque<PoseSample>,
    keep_s: f64,
    /// How far past the newest sample a lookup may hold that sample.
    max_extrapolation_s: f64,
}

impl PoseHistory {
    pub fn new(keep_s: f64, max_extrapolation_s: f64) -> Self {
        PoseHistory {
            samples: VecDeque::new(),
            keep_s,
            max_extrapolation_s,
        }
    }

    pub fn len(&self) -> usize {
        self.samples.len()
    }

    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// Add a sample; out-of-order samples are inserted in place, duplicates replace.
    pub fn push(&mut self, s: PoseSample) {
        let idx = self.samples.partition_point(|x| x.stamp < s.stamp);
        if self.samples.get(idx).is_some_and(|x| x.stamp == s.stamp) {
            self.samples[idx] = s;
        } else {
            self.samples.insert(idx, s);
        }
        if let Some(newest) = self.samples.back().map(|x| x.stamp) {
            while self
                .samples
                .front()
                .is_some_and(|x| newest.seconds_since(x.stamp) > self.keep_s)
            {
                self.samples.pop_front();
            }
        }
    }

    /// The vehicle pose at `t`: linear in position, spherical-linear in attitude.
    pub fn at(&self, t: Timestamp) -> Result<PoseSample, PoseLookupError> {
        let first = self.samples.front().ok_or(PoseLookupError::Empty)?;
        let last = self.samples.back().ok_or(PoseLookupError::Empty)?;
        if t < first.stamp {
            return Err(PoseLookupError::TooOld {
                stamp: t,
                by_s: first.stamp.seconds_since(t),
            });
        }
        if t >= last.stamp {
            let by_s = t.seconds_since(last.stamp);
            return if by_s <= self.max_extrapolation_s {
                Ok(PoseSample { stamp: t, ..*last })
            } else {
                Err(PoseLookupError::TooNew { stamp: t, by_s })
            };
        }
        let i = self.samples.partition_point(|x| x.stamp <= t);
        let (a, b) = (&self.samples[i - 1], &self.samples[i]);
        let span = b.stamp.seconds_since(a.stamp);
        let f = if span > 0.0 {
            t.seconds_since(a.stamp) / span
        } else {
            0.0
        };
        let position_enu_m = a.position_enu_m + (b.position_enu_m - a.position_enu_m) * f;
        let enu_from_frd = a
            .enu_from_frd
            .try_slerp(&b.enu_from_frd, f, 1e-9)
            .unwrap_or(if f < 0.5 { a.enu_from_frd } else { b.enu_from_frd });
        Ok(PoseSample {
            stamp: t,
            position_enu_m,
            enu_from_frd,
        })
    }

    /// The camera pose at `t` through the fixed mount.
    pub fn camera_pose_at(&self, t: Timestamp, mount: &CameraMount) -> Result<CameraPose, PoseLookupError> {
        let p = self.at(t)?;
        Ok(mount.camera_pose(&p.position_enu_m, &p.enu_from_frd))
    }
}
