//! The cooperative detection-and-tracking filter: the Kalman step of [`super::kalman`] plus a
//! time-ordered history so that late (network-delayed) measurements are inserted where they
//! belong and everything after them is replayed.

use std::collections::VecDeque;

use aircap_protocol::{MavId, PersonEstimate, Timestamp, TrackStatus};
use nalgebra::Vector3;

use super::kalman::{KfState, Observer, PersonMeasurement};
use super::params::{CdtParams, InvalidCdtParams};

/// One image's worth of measurement candidates (several boxes may come from one image; at most
/// one is used: the nearest inside the gate).
#[derive(Debug, Clone, PartialEq)]
struct Step {
    stamp: Timestamp,
    observer: Observer,
    candidates: Vec<PersonMeasurement>,
    /// Filter state after this step (`None` while no track exists).
    posterior: Option<KfState>,
    accepted: bool,
}

/// What happened to a measurement handed to the filter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeasurementOutcome {
    /// Used (possibly after replaying later ones); `reordered` when it arrived out of order.
    Accepted { reordered: bool },
    /// Outside the Mahalanobis gate (or numerically unusable).
    Gated,
    /// Older than the oldest cached step: it can no longer be inserted.
    TooLate,
    /// No candidates, or a candidate with non-finite values.
    Invalid,
}

/// Running counters, for health reporting.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CdtCounters {
    pub accepted: u64,
    pub gated: u64,
    pub too_late: u64,
    pub invalid: u64,
    pub reordered: u64,
    pub resets: u64,
}

/// Pure cooperative tracker of one person, one per MAV. No clock: every call carries time.
#[derive(Debug, Clone)]
pub struct CdtFilter {
    me: MavId,
    params: CdtParams,
    steps: VecDeque<Step>,
    /// Posterior before the oldest cached step (what replays start from).
    base: Option<KfState>,
    /// Time of the oldest step ever dropped from the cache; nothing older can be inserted.
    horizon: Option<Timestamp>,
    now: Timestamp,
    /// Output time (`now`) when a measurement was last accepted: the track is Tracking while
    /// accepted measurements keep *arriving*, whatever the pipeline latency makes their stamps.
    last_accepted_at: Option<Timestamp>,
    counters: CdtCounters,
}

impl CdtFilter {
    pub fn new(me: MavId, params: CdtParams) -> Result<Self, InvalidCdtParams> {
        params.validate()?;
        Ok(CdtFilter {
            me,
            params,
            steps: VecDeque::new(),
            base: None,
            horizon: None,
            now: Timestamp::ZERO,
            last_accepted_at: None,
            counters: CdtCounters::default(),
        })
    }

    pub fn params(&self) -> &CdtParams {
        &self.params
    }

    pub fn counters(&self) -> CdtCounters {
        self.counters
    }

    /// A measurement from this MAV's own camera (observes position + self offset).
    pub fn add_own(&mut self, m: PersonMeasurement) -> MeasurementOutcome {
        self.add_candidates(Observer::Own, vec![m])
    }

    /// A measurement from a teammate's camera (observes position).
    pub fn add_teammate(&mut self, m: PersonMeasurement) -> MeasurementOutcome {
        self.add_candidates(Observer::Teammate, vec![m])
    }

    /// Several candidates from one image (all with the same stamp); the nearest one inside the
    /// gate is used.
    pub fn add_candidates(&mut self, observer: Observer, candidates: Vec<PersonMeasurement>) -> MeasurementOutcome {
        let outcome = self.insert(observer, candidates);
        match outcome {
            MeasurementOutcome::Accepted { reordered } => {
                self.counters.accepted += 1;
                self.last_accepted_at = Some(self.now.max(self.latest().map_or(self.now, |s| s.last_update)));
                if reordered {
                    self.counters.reordered += 1;
                }
            }
            MeasurementOutcome::Gated => self.counters.gated += 1,
            MeasurementOutcome::TooLate => self.counters.too_late += 1,
            MeasurementOutcome::Invalid => self.counters.invalid += 1,
        }
        outcome
    }

    fn insert(&mut self, observer: Observer, candidates: Vec<PersonMeasurement>) -> MeasurementOutcome {
        let Some(first) = candidates.first() else {
            return MeasurementOutcome::Invalid;
        };
        let stamp = first.stamp;
        let finite = candidates.iter().all(|c| {
            c.stamp == stamp && c.position_enu_m.iter().all(|v| v.is_finite()) && c.cov_m2.iter().all(|v| v.is_finite())
        });
        if !finite {
            return MeasurementOutcome::Invalid;
        }
        if self.horizon.is_some_and(|h| stamp <= h) {
            return MeasurementOutcome::TooLate;
        }
        // Insert after any step with the same stamp, so equal stamps keep arrival order.
        let index = self.steps.partition_point(|s| s.stamp <= stamp);
        let reordered = index < self.steps.len();
        self.steps.insert(
            index,
            Step {
                stamp,
                observer,
                candidates,
                posterior: None,
                accepted: false,
            },
        );
        self.replay_from(index);
        let accepted = self.steps[index].accepted;
        self.trim();
        if accepted {
            MeasurementOutcome::Accepted { reordered }
        } else {
            MeasurementOutcome::Gated
        }
    }

    /// Re-run the filter from step `index` to the end.
    fn replay_from(&mut self, index: usize) {
        let mut state = if index == 0 {
            self.base
        } else {
            self.steps[index - 1].posterior
        };
        for k in index..self.steps.len() {
            let step = &self.steps[k];
            let (next, accepted) = apply(&self.params, state, step);
            state = next;
            let step = &mut self.steps[k];
            step.posterior = state;
            step.accepted = accepted;
        }
    }

    fn trim(&mut self) {
        while self.steps.len() > self.params.history_len {
            if let Some(old) = self.steps.pop_front() {
                self.base = old.posterior;
                self.horizon = Some(old.stamp);
            }
        }
    }

    fn latest(&self) -> Option<KfState> {
        match self.steps.back() {
            Some(s) => s.posterior,
            None => self.base,
        }
    }

    /// Advance the output time to `t` (never backwards); drops the track when it has had no
    /// accepted measurement for `reset_after_s`.
    pub fn predict_to(&mut self, t: Timestamp) {
        self.now = self.now.max(t);
        if let Some(s) = self.latest()
            && self.now.seconds_since(s.last_update) > self.params.reset_after_s
        {
            self.steps.clear();
            self.base = None;
            self.last_accepted_at = None;
            self.horizon = Some(self.now.plus_secs(-self.params.reset_after_s));
            self.counters.resets += 1;
        }
    }

    /// Current output time (the latest of `predict_to` calls).
    pub fn now(&self) -> Timestamp {
        self.now
    }

    /// The track state predicted to the output time; `None` while searching.
    pub fn state(&self) -> Option<KfState> {
        let s = self.latest()?;
        let t = self.now.max(s.t);
        Some(s.predicted(&self.params, t))
    }

    /// The track state at `t`, which may lie in the cached past: the posterior of the latest
    /// step not after `t`, predicted to `t` (for the ROI of an image taken at `t`). `None`
    /// while searching or when `t` is older than the cache.
    pub fn state_at(&self, t: Timestamp) -> Option<KfState> {
        let index = self.steps.partition_point(|s| s.stamp <= t);
        let before = if index == 0 {
            if self.horizon.is_some_and(|h| t < h) {
                return None;
            }
            self.base
        } else {
            self.steps[index - 1].posterior
        };
        before.map(|s| s.predicted(&self.params, t))
    }

    /// This MAV's estimated self-localisation error (believed − true position), world ENU;
    /// zero (the prior) without a track.
    pub fn self_offset_enu_m(&self) -> Vector3<f64> {
        self.state()
            .map(|s| s.offset())
            .unwrap_or_else(|| Vector3::from(self.params.offset_prior_enu_m))
    }

    /// A believed (autopilot) position corrected by the estimated offset.
    pub fn corrected_position_enu_m(&self, believed_enu_m: &Vector3<f64>) -> Vector3<f64> {
        believed_enu_m - self.self_offset_enu_m()
    }

    /// The estimate at the output time, as published.
    pub fn estimate(&self) -> PersonEstimate {
        let Some(s) = self.state() else {
            let prior = self.params.offset_prior_enu_m;
            let mut covariance = [[0.0; 6]; 6];
            for (k, row) in covariance.iter_mut().enumerate() {
                row[k] = if k < 3 {
                    self.params.initial_position_var_m2[k]
                } else {
                    self.params.initial_velocity_var_m2ps2[k - 3]
                };
            }
            return PersonEstimate {
                producer: self.me,
                stamp: self.now,
                status: TrackStatus::Searching,
                position_enu_m: [0.0; 3],
                velocity_enu_mps: [0.0; 3],
                covariance,
                self_offset_enu_m: prior,
                last_update: Timestamp::ZERO,
            };
        };
        let mut covariance = [[0.0; 6]; 6];
        for (r, row) in covariance.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = s.p[(r, c)];
            }
        }
        let arrived = self.last_accepted_at.unwrap_or(s.last_update);
        let status = if s.t.seconds_since(arrived) > self.params.coasting_after_s {
            TrackStatus::Coasting
        } else {
            TrackStatus::Tracking
        };
        PersonEstimate {
            producer: self.me,
            stamp: s.t,
            status,
            position_enu_m: s.position().into(),
            velocity_enu_mps: s.velocity().into(),
            covariance,
            self_offset_enu_m: s.offset().into(),
            last_update: s.last_update,
        }
    }
}

/// One step of the filter: predict to the step's time, then use the nearest gated candidate.
fn apply(params: &CdtParams, state: Option<KfState>, step: &Step) -> (Option<KfState>, bool) {
    // A track without updates for too long is gone, also during replay.
    let live = state.filter(|s| step.stamp.seconds_since(s.last_update) <= params.reset_after_s);
    let Some(prior) = live else {
        let first = &step.candidates[0];
        let seeded = KfState::initialise(params, first, step.observer);
        return match seeded.updated(first, step.observer) {
            Some(s) => (Some(s), true),
            None => (None, false),
        };
    };
    let predicted = prior.predicted(params, step.stamp);
    let gate_sq = params.gate_sigma * params.gate_sigma;
    let gated = step.observer == Observer::Own || params.gate_teammates;
    let best = step
        .candidates
        .iter()
        .filter_map(|c| predicted.mahalanobis_sq(c, step.observer).map(|d2| (d2, c)))
        .filter(|(d2, _)| !gated || *d2 <= gate_sq)
        .min_by(|a, b| a.0.total_cmp(&b.0));
    match best.and_then(|(_, c)| predicted.updated(c, step.observer)) {
        Some(s) => (Some(s), true),
        // Rejected: the step still advances time so later replays start from here.
        None => (Some(predicted), false),
    }
}
