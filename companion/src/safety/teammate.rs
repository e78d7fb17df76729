//! What the safety layer knows about a teammate, and how far it can trust it now.
//!
//! A teammate's shared state is old when it is used (its rate, the link's latency, losses)
//! and may stop coming at all (its companion or link died while its autopilot keeps flying).
//! So the state is never used raw and never forgotten while the teammate may be airborne: its
//! position is extrapolated with its shared velocity, and the region it may have reached since
//! is a sphere about that point that grows with the age (bounded acceleration, bounded speed).
//! A teammate that is not running this filter on its own setpoints (takeoff, Land/RTL, a
//! failsafe, a pilot, a crashed companion) takes no share of the gap: see `closing.rs`.

use aircap_protocol::{FlightMode, MissionState, Timestamp, VehicleState};
use nalgebra::Vector3;

use super::limits::Limits;

/// The position error counted per σ of the teammate's reported horizontal position
/// uncertainty. One σ, not more: two receivers of the same kind see the same satellites and
/// atmosphere, so their relative error is smaller than either's absolute σ, and the companion
/// reports a pessimistic 2.5 m when the autopilot gives no accuracy.
pub const SIGMA_K: f64 = 1.0;

/// A teammate's latest shared state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Teammate {
    pub position_enu_m: [f64; 3],
    pub velocity_enu_mps: [f64; 3],
    /// 1σ horizontal position uncertainty it reported (larger axis), m; 0 when unknown.
    pub position_sigma_m: f64,
    /// Time of the state (the teammate's autopilot estimate).
    pub stamp: Timestamp,
    /// Armed when last heard: it may be flying. Such a teammate is never dropped; while it is
    /// silent (state older than `teammate_stale_s`) the filter holds.
    pub airborne: bool,
    /// Its companion streams setpoints through this same filter (guided mode, a mission state
    /// that steers): it keeps its half of every gap. Otherwise this MAV takes the whole gap.
    pub filtered: bool,
}

impl Teammate {
    /// A teammate hovering at `position_enu_m`, airborne and running the filter (as every
    /// companion in formation does).
    pub fn hovering(position_enu_m: [f64; 3], stamp: Timestamp) -> Self {
        Teammate {
            position_enu_m,
            velocity_enu_mps: [0.0; 3],
            position_sigma_m: 0.0,
            stamp,
            airborne: true,
            filtered: true,
        }
    }

    /// From the teammate's shared state and the mission state of its latest heartbeat
    /// (`None`: none heard, counted as not filtering). Filtering needs both: the autopilot in
    /// the guided mode (a pilot's or a failsafe's mode change shows there at the state's rate)
    /// and a mission that steers (not taking off or landing).
    pub fn from_shared(s: &VehicleState, mission: Option<MissionState>) -> Self {
        let c = &s.position_cov_m2;
        let var = c[0][0].max(c[1][1]);
        let steering = matches!(
            mission,
            Some(MissionState::Following | MissionState::Holding | MissionState::Searching)
        );
        Teammate {
            position_enu_m: s.position_enu_m,
            velocity_enu_mps: s.velocity_enu_mps,
            position_sigma_m: if var.is_finite() && var > 0.0 { var.sqrt() } else { 0.0 },
            stamp: s.stamp,
            airborne: s.autopilot.armed,
            filtered: s.autopilot.armed && s.autopilot.mode == FlightMode::Guided && steering,
        }
    }

    /// How the filter sees this teammate at `now`; `None` when its position is not finite.
    pub fn view(&self, now: Timestamp, l: &Limits) -> Option<MateView> {
        let p = Vector3::from(self.position_enu_m);
        if !p.iter().all(|x| x.is_finite()) {
            return None;
        }
        let u = Vector3::from(self.velocity_enu_mps);
        let u = if u.iter().all(|x| x.is_finite()) {
            u
        } else {
            Vector3::zeros()
        };
        let age_s = now.seconds_since(self.stamp);
        // A state from the future is a clock skew: as uncertain as one that old.
        let age_s = if age_s.is_finite() { age_s.abs() } else { f64::INFINITY };
        let silent = age_s > l.teammate_stale_s;
        let sigma = if self.position_sigma_m.is_finite() {
            self.position_sigma_m.max(0.0)
        } else {
            0.0
        };
        if !self.airborne {
            // On the ground, disarmed: it stays where it was.
            return Some(MateView {
                position_enu_m: p,
                velocity_enu_mps: Vector3::zeros(),
                sigma_m: SIGMA_K * sigma,
                unknown_m: 0.0,
                cooperative: false,
                silent: false,
            });
        }
        let age = age_s.min(1e6);
        // Constant velocity since the stamp; what it may have done besides: accelerate at up
        // to the fleet's limit, and never faster than the speed limit either way.
        let a = l.max_acceleration_mps2;
        let reach_v = l.max_horizontal_speed_mps.hypot(l.max_vertical_speed_mps) + u.norm();
        let unknown_m = (0.5 * a * age * age).min(reach_v * age);
        Some(MateView {
            position_enu_m: p + u * age,
            velocity_enu_mps: u,
            sigma_m: SIGMA_K * sigma,
            unknown_m,
            cooperative: self.filtered && !silent,
            silent,
        })
    }
}

/// A teammate as the filter uses it at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MateView {
    /// Extrapolated to now with its shared velocity.
    pub position_enu_m: Vector3<f64>,
    pub velocity_enu_mps: Vector3<f64>,
    /// `SIGMA_K`·σ of its reported position, m: like `unknown_m`, kept clear of but not
    /// fled from.
    pub sigma_m: f64,
    /// How far it may be from the extrapolated point because of the state's age, m.
    pub unknown_m: f64,
    /// It keeps its half of the gap (filtered and not silent).
    pub cooperative: bool,
    /// Airborne and not heard for longer than `teammate_stale_s`.
    pub silent: bool,
}

#[cfg(test)]
mod tests {
    use aircap_protocol::MavId;
    use aircap_protocol::fixtures::vehicle_state;
    use aircap_protocol::frames::Quat;

    use super::*;
    use crate::safety::Fence;

    fn limits() -> Limits {
        Limits {
            fence: Fence::Cylinder { radius_m: 40.0 },
            min_altitude_m: 2.0,
            max_altitude_m: 20.0,
            max_horizontal_speed_mps: 5.0,
            max_vertical_speed_mps: 1.0,
            max_acceleration_mps2: 3.0,
            min_separation_m: 3.0,
            teammate_stale_s: 0.5,
            plan_stale_s: 1.0,
        }
    }

    #[test]
    fn filtering_needs_armed_guided_and_a_steering_mission() {
        let t0 = Timestamp::from_secs_f64(10.0);
        let mut s = vehicle_state(MavId(2), t0, [1.0, 2.0, 8.0], Quat::IDENTITY);
        s.velocity_enu_mps = [1.0, 0.0, 0.0];
        let t = Teammate::from_shared(&s, Some(MissionState::Following));
        assert!(t.filtered && t.airborne);
        assert_eq!(t.velocity_enu_mps, [1.0, 0.0, 0.0]);
        assert!(
            (t.position_sigma_m - 0.5).abs() < 1e-12,
            "horizontal σ: {}",
            t.position_sigma_m
        );
        for m in [
            None,
            Some(MissionState::TakingOff),
            Some(MissionState::Landing),
            Some(MissionState::PilotControl),
        ] {
            assert!(!Teammate::from_shared(&s, m).filtered, "{m:?}");
        }
        for mode in [FlightMode::Land, FlightMode::Rtl, FlightMode::Loiter, FlightMode::Auto] {
            s.autopilot.mode = mode;
            assert!(
                !Teammate::from_shared(&s, Some(MissionState::Following)).filtered,
                "{mode:?}"
            );
        }
        s.autopilot.mode = FlightMode::Guided;
        s.autopilot.armed = false;
        let t = Teammate::from_shared(&s, Some(MissionState::Following));
        assert!(!t.filtered && !t.airborne);
    }

    #[test]
    fn an_old_state_is_extrapolated_and_grows_never_dropped() {
        let l = limits();
        let t0 = Timestamp::from_secs_f64(10.0);
        let t = Teammate {
            velocity_enu_mps: [2.0, 0.0, 0.0],
            ..Teammate::hovering([0.0, 0.0, 8.0], t0)
        };
        let v = t.view(t0.plus_secs(0.3), &l).unwrap();
        assert!((v.position_enu_m - Vector3::new(0.6, 0.0, 8.0)).norm() < 1e-9);
        // Bounded acceleration since the stamp: ½·3·0.3².
        assert!((v.unknown_m - 0.135).abs() < 1e-9, "{}", v.unknown_m);
        assert!(v.cooperative && !v.silent);
        // Silent for 10 s: still there, not cooperating, its sphere bounded by the speeds.
        let v = t.view(t0.plus_secs(10.0), &l).unwrap();
        assert!(v.silent && !v.cooperative);
        let reach = 5.0f64.hypot(1.0) + 2.0;
        assert!((v.unknown_m - reach * 10.0).abs() < 1e-9, "{}", v.unknown_m);
        // Landed: stays put, no growth, no hold.
        let landed = Teammate {
            airborne: false,
            filtered: false,
            ..t
        };
        let v = landed.view(t0.plus_secs(10.0), &l).unwrap();
        assert!(!v.silent && v.unknown_m == 0.0 && v.position_enu_m == Vector3::new(0.0, 0.0, 8.0));
        // Not finite: not usable.
        let bad = Teammate::hovering([f64::NAN, 0.0, 8.0], t0);
        assert!(bad.view(t0, &l).is_none());
    }
}
