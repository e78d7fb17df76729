//! The landed state the autopilot reports (EXTENDED_SYS_STATE.landed_state), as its land
//! detector sees it, not the simulator's truth.
//!
//! Real autopilots stay ON_GROUND for a while after accepting a NAV_TAKEOFF: the motors spool
//! up first (ArduCopter MOT_SPOOL_TIME 0.5 s, its `land_complete` clears only once the
//! throttle leaves idle; PX4's land detector needs thrust above hover and the MPC_TKO_RAMP_T
//! ramp before it says airborne). During a takeoff's climb both report TAKEOFF (ArduCopter
//! `flightmode->is_taking_off()`, PX4 AUTO.TAKEOFF), during a landing descent LANDING, else
//! IN_AIR. The companion's rules for this lag (ON_GROUND after a NAV_TAKEOFF may be flying;
//! vertical-speed noise while ON_GROUND is no climb) are flown against this model.

use super::autopilot::Personality;

/// MAV_LANDED_STATE as the simulated autopilot reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LandedState {
    OnGround,
    Takeoff,
    InAir,
    Landing,
}

/// Height above the ground it stood on at which the detector sees a lift-off.
pub const LIFTOFF_M: f64 = 0.3;

/// How long the detector says ON_GROUND at least after a takeoff began (spool-up).
pub fn spool_up_s(p: Personality) -> f64 {
    match p {
        Personality::ArduPilot => 0.5,
        Personality::Px4 => 1.0,
    }
}

/// What the detector sees of the autopilot and the airframe at one step.
#[derive(Debug, Clone, Copy)]
pub struct LandInputs {
    pub now_s: f64,
    pub armed: bool,
    /// The autopilot's own landed flag (set on touchdown, cleared by a takeoff or lift-off).
    pub landed: bool,
    /// A takeoff's climb (GUIDED NAV_TAKEOFF, PX4 AUTO.TAKEOFF).
    pub taking_off: bool,
    /// A landing descent (LAND, RTL's final descent).
    pub landing: bool,
    pub height_m: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandDetector {
    state: LandedState,
    spool_up_s: f64,
    ground_height_m: f64,
    /// When the autopilot left its landed flag (the takeoff began), while still ON_GROUND.
    leaving_since_s: Option<f64>,
}

impl LandDetector {
    pub fn new(p: Personality) -> Self {
        LandDetector {
            state: LandedState::OnGround,
            spool_up_s: spool_up_s(p),
            ground_height_m: 0.0,
            leaving_since_s: None,
        }
    }

    pub fn state(&self) -> LandedState {
        self.state
    }

    pub fn update(&mut self, i: &LandInputs) -> LandedState {
        if !i.armed || i.landed {
            self.state = LandedState::OnGround;
            self.ground_height_m = i.height_m;
            self.leaving_since_s = None;
            return self.state;
        }
        if self.state == LandedState::OnGround {
            let since = *self.leaving_since_s.get_or_insert(i.now_s);
            if i.now_s - since < self.spool_up_s || i.height_m - self.ground_height_m < LIFTOFF_M {
                return self.state;
            }
            self.leaving_since_s = None;
        }
        self.state = if i.landing {
            LandedState::Landing
        } else if i.taking_off {
            LandedState::Takeoff
        } else {
            LandedState::InAir
        };
        self.state
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inp(now_s: f64, landed: bool, taking_off: bool, landing: bool, height_m: f64) -> LandInputs {
        LandInputs {
            now_s,
            armed: true,
            landed,
            taking_off,
            landing,
            height_m,
        }
    }

    #[test]
    fn on_ground_through_spool_up_then_takeoff_in_air_landing_on_ground() {
        for p in [Personality::ArduPilot, Personality::Px4] {
            let mut d = LandDetector::new(p);
            assert_eq!(d.update(&inp(0.0, true, false, false, 10.0)), LandedState::OnGround);
            // The takeoff is accepted and the vehicle rises at once: still spooling up.
            assert_eq!(d.update(&inp(0.1, false, true, false, 10.5)), LandedState::OnGround);
            let t = 0.1 + spool_up_s(p);
            assert_eq!(
                d.update(&inp(t - 0.01, false, true, false, 10.5)),
                LandedState::OnGround
            );
            assert_eq!(
                d.update(&inp(t, false, true, false, 10.5)),
                LandedState::Takeoff,
                "{p:?}"
            );
            assert_eq!(d.update(&inp(t + 5.0, false, false, false, 18.0)), LandedState::InAir);
            assert_eq!(d.update(&inp(t + 6.0, false, false, true, 12.0)), LandedState::Landing);
            assert_eq!(d.update(&inp(t + 9.0, true, false, true, 10.0)), LandedState::OnGround);
        }
    }

    #[test]
    fn no_lift_off_below_the_threshold_and_disarmed_is_on_the_ground() {
        let mut d = LandDetector::new(Personality::Px4);
        d.update(&inp(0.0, true, false, false, 0.0));
        // Motors up for 5 s but only 0.2 m (ground effect, EKF drift): ON_GROUND.
        assert_eq!(d.update(&inp(0.1, false, true, false, 0.0)), LandedState::OnGround);
        assert_eq!(d.update(&inp(5.0, false, true, false, 0.2)), LandedState::OnGround);
        assert_eq!(d.update(&inp(5.1, false, true, false, LIFTOFF_M)), LandedState::Takeoff);
        let mut off = inp(6.0, false, false, false, 5.0);
        off.armed = false;
        assert_eq!(d.update(&off), LandedState::OnGround);
    }
}
