//! Scheduled faults: pure queries "what is wrong with MAV m at time t".

use nalgebra::Vector3;

use crate::scenario::{FaultConfig, FaultKind};

#[derive(Debug, Clone, Default)]
pub struct FaultSchedule {
    faults: Vec<FaultConfig>,
}

impl FaultSchedule {
    pub fn new(faults: Vec<FaultConfig>) -> Self {
        FaultSchedule { faults }
    }

    fn active(&self, kind: FaultKind, mav: Option<u16>, t_s: f64) -> impl Iterator<Item = &FaultConfig> {
        self.faults.iter().filter(move |f| {
            let permanent = f.kind == FaultKind::VehicleFailure && f.duration_s <= 0.0;
            f.kind == kind
                && (kind == FaultKind::WindGust || f.mav == mav)
                && t_s >= f.start_s
                && (permanent || t_s < f.start_s + f.duration_s)
        })
    }

    /// GPS position jump (ENU, metres) currently applied to MAV `mav`.
    pub fn gps_glitch_enu_m(&self, mav: u16, t_s: f64) -> Vector3<f64> {
        self.active(FaultKind::GpsGlitch, Some(mav), t_s)
            .map(|f| Vector3::from(f.vector))
            .sum()
    }

    pub fn gps_lost(&self, mav: u16, t_s: f64) -> bool {
        self.active(FaultKind::GpsLoss, Some(mav), t_s).next().is_some()
    }

    /// The MAVLink link of `mav` carries nothing (both directions).
    pub fn link_down(&self, mav: u16, t_s: f64) -> bool {
        self.active(FaultKind::LinkDrop, Some(mav), t_s).next().is_some()
    }

    /// Probability that one MAVLink packet of `mav` is lost.
    pub fn packet_loss_probability(&self, mav: u16, t_s: f64) -> f64 {
        self.active(FaultKind::PacketLoss, Some(mav), t_s)
            .map(|f| f.probability)
            .fold(0.0, f64::max)
    }

    /// Extra wind from scheduled gusts (ENU, m/s), with smooth 1-cosine onset and decay.
    pub fn gust_enu_mps(&self, t_s: f64) -> Vector3<f64> {
        self.active(FaultKind::WindGust, None, t_s)
            .map(|f| {
                let u = ((t_s - f.start_s) / f.duration_s).clamp(0.0, 1.0);
                Vector3::from(f.vector) * (0.5 - 0.5 * (std::f64::consts::TAU * u).cos())
            })
            .sum()
    }

    /// The vehicle has failed and must land (permanent when the fault has no duration).
    pub fn vehicle_failed(&self, mav: u16, t_s: f64) -> bool {
        self.active(FaultKind::VehicleFailure, Some(mav), t_s).next().is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fault(kind: FaultKind, mav: Option<u16>, start_s: f64, duration_s: f64) -> FaultConfig {
        FaultConfig {
            kind,
            mav,
            start_s,
            duration_s,
            vector: [3.0, 0.0, 0.0],
            probability: 0.3,
        }
    }

    #[test]
    fn windows_and_targets() {
        let s = FaultSchedule::new(vec![
            fault(FaultKind::GpsGlitch, Some(2), 10.0, 5.0),
            fault(FaultKind::LinkDrop, Some(1), 1.0, 1.0),
            fault(FaultKind::VehicleFailure, Some(3), 20.0, 0.0),
            fault(FaultKind::WindGust, None, 0.0, 4.0),
            fault(FaultKind::PacketLoss, Some(1), 0.0, 100.0),
        ]);
        assert_eq!(s.gps_glitch_enu_m(2, 12.0), Vector3::new(3.0, 0.0, 0.0));
        assert_eq!(s.gps_glitch_enu_m(2, 15.0), Vector3::zeros());
        assert_eq!(s.gps_glitch_enu_m(1, 12.0), Vector3::zeros());
        assert!(s.link_down(1, 1.5) && !s.link_down(1, 2.0) && !s.link_down(2, 1.5));
        assert!(!s.vehicle_failed(3, 19.9) && s.vehicle_failed(3, 1e6));
        assert!((s.gust_enu_mps(2.0).x - 3.0).abs() < 1e-12 && s.gust_enu_mps(0.0).x.abs() < 1e-12);
        assert_eq!(s.packet_loss_probability(1, 5.0), 0.3);
        assert_eq!(s.packet_loss_probability(2, 5.0), 0.0);
    }
}
