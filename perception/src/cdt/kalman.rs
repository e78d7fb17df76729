//! The 9-state Kalman filter step: person position (0..3), person velocity (3..6), this MAV's
//! self-localisation offset (6..9), all world ENU. Pure maths, no history.

use aircap_protocol::Timestamp;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use super::params::CdtParams;

pub type State9 = SVector<f64, 9>;
pub type Cov9 = SMatrix<f64, 9, 9>;

/// Who made a measurement decides what it observes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Observer {
    /// This MAV's camera: the measured point is shifted by this MAV's self-pose error, so it
    /// observes position + offset.
    Own,
    /// A teammate's camera: observes the position (their own offset is noise to us).
    Teammate,
}

/// A person position measured from one detection: world ENU point and covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PersonMeasurement {
    /// Capture time of the image.
    pub stamp: Timestamp,
    pub position_enu_m: Vector3<f64>,
    pub cov_m2: Matrix3<f64>,
}

/// Filter state at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KfState {
    pub t: Timestamp,
    pub x: State9,
    pub p: Cov9,
    /// Time of the last accepted measurement.
    pub last_update: Timestamp,
}

fn observation(observer: Observer) -> SMatrix<f64, 3, 9> {
    let mut h = SMatrix::<f64, 3, 9>::zeros();
    h.fixed_view_mut::<3, 3>(0, 0).copy_from(&Matrix3::identity());
    if observer == Observer::Own {
        h.fixed_view_mut::<3, 3>(0, 6).copy_from(&Matrix3::identity());
    }
    h
}

impl KfState {
    /// A fresh track seeded from a first measurement.
    pub fn initialise(params: &CdtParams, m: &PersonMeasurement, observer: Observer) -> KfState {
        let offset = Vector3::from(params.offset_prior_enu_m);
        let position = match observer {
            Observer::Own => m.position_enu_m - offset,
            Observer::Teammate => m.position_enu_m,
        };
        let mut x = State9::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(&position);
        x.fixed_rows_mut::<3>(6).copy_from(&offset);
        let mut diag = State9::zeros();
        for k in 0..3 {
            diag[k] = params.initial_position_var_m2[k];
            diag[3 + k] = params.initial_velocity_var_m2ps2[k];
            diag[6 + k] = params.initial_offset_var_m2[k];
        }
        KfState {
            t: m.stamp,
            x,
            p: Cov9::from_diagonal(&diag),
            last_update: m.stamp,
        }
    }

    /// The state propagated to `t` (unchanged when `t` is not later).
    pub fn predicted(&self, params: &CdtParams, t: Timestamp) -> KfState {
        let dt = t.seconds_since(self.t);
        if dt.is_nan() || dt <= 0.0 {
            return *self;
        }
        // v(s) = v0·e^(−λs) reaches `fraction` after `decay_time`: integrate it exactly.
        let lambda = -params.velocity_decay_fraction.ln() / params.velocity_decay_time_s;
        let (vel_keep, pos_gain) = if lambda > 1e-12 {
            let k = (-lambda * dt).exp();
            (k, (1.0 - k) / lambda)
        } else {
            (1.0, dt)
        };
        let off_keep = (-dt / params.offset_decay_time_s).exp();
        let mut f = Cov9::identity();
        for k in 0..3 {
            f[(k, 3 + k)] = pos_gain;
            f[(3 + k, 3 + k)] = vel_keep;
            f[(6 + k, 6 + k)] = off_keep;
        }
        let prior = Vector3::from(params.offset_prior_enu_m);
        let mut x = f * self.x;
        for k in 0..3 {
            x[6 + k] += prior[k] * (1.0 - off_keep);
        }
        let mut q = State9::zeros();
        for k in 0..3 {
            q[k] = params.position_noise_m2ps * dt;
            q[3 + k] = params.velocity_noise_m2ps3[k] * dt;
            q[6 + k] = params.offset_noise_m2ps * dt;
        }
        let p = f * self.p * f.transpose() + Cov9::from_diagonal(&q);
        KfState {
            t,
            x,
            p: symmetrised(&p),
            last_update: self.last_update,
        }
    }

    /// Squared Mahalanobis distance of a measurement from this (already predicted) state;
    /// `None` when the innovation covariance is singular.
    pub fn mahalanobis_sq(&self, m: &PersonMeasurement, observer: Observer) -> Option<f64> {
        let h = observation(observer);
        let s = h * self.p * h.transpose() + m.cov_m2;
        let y = m.position_enu_m - h * self.x;
        let si = s.try_inverse()?;
        let d2 = (y.transpose() * si * y)[(0, 0)];
        d2.is_finite().then_some(d2)
    }

    /// The Kalman update (Joseph form) with a measurement at this state's time.
    pub fn updated(&self, m: &PersonMeasurement, observer: Observer) -> Option<KfState> {
        let h = observation(observer);
        let s = h * self.p * h.transpose() + m.cov_m2;
        let si = s.try_inverse()?;
        let k = self.p * h.transpose() * si;
        let y = m.position_enu_m - h * self.x;
        let x = self.x + k * y;
        let ikh = Cov9::identity() - k * h;
        let p = ikh * self.p * ikh.transpose() + k * m.cov_m2 * k.transpose();
        if !x.iter().all(|v| v.is_finite()) || !p.iter().all(|v| v.is_finite()) {
            return None;
        }
        Some(KfState {
            t: self.t,
            x,
            p: symmetrised(&p),
            last_update: m.stamp.max(self.last_update),
        })
    }

    pub fn position(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(0).into()
    }
    pub fn velocity(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(3).into()
    }
    pub fn offset(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(6).into()
    }
}

fn symmetrised(p: &Cov9) -> Cov9 {
    (p + p.transpose()) * 0.5
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meas(t_s: f64, p: [f64; 3], var: f64) -> PersonMeasurement {
        PersonMeasurement {
            stamp: Timestamp::from_secs_f64(t_s),
            position_enu_m: Vector3::from(p),
            cov_m2: Matrix3::identity() * var,
        }
    }

    #[test]
    fn velocity_decays_to_the_configured_fraction() {
        let params = CdtParams::default();
        let mut s = KfState::initialise(&params, &meas(0.0, [0.0; 3], 1.0), Observer::Teammate);
        s.x[3] = 2.0;
        let later = s.predicted(&params, Timestamp::from_secs_f64(3.0));
        assert!((later.x[3] - 0.2).abs() < 1e-9, "{}", later.x[3]);
        // Position moved by the integral of the decaying velocity: 2·(1 − 0.1)/λ.
        let lambda = -(0.1f64).ln() / 3.0;
        assert!((later.x[0] - 2.0 * 0.9 / lambda).abs() < 1e-9);
        assert!(later.p[(3, 3)] > 0.0 && later.p[(0, 0)] > s.p[(0, 0)]);
    }

    #[test]
    fn own_update_splits_between_position_and_offset() {
        let params = CdtParams::default();
        let s = KfState::initialise(&params, &meas(0.0, [0.0; 3], 0.01), Observer::Teammate);
        let u = s.updated(&meas(0.0, [1.0, 0.0, 0.0], 0.01), Observer::Own).unwrap();
        // Both position (var 100) and offset (var 1) absorb part of the 1 m innovation.
        assert!(u.x[0] > 0.5 && u.x[6] > 0.0 && u.x[0] + u.x[6] > 0.99);
        assert!(
            s.mahalanobis_sq(&meas(0.0, [3.0, 0.0, 0.0], 0.01), Observer::Own)
                .unwrap()
                > 0.0
        );
    }
}
