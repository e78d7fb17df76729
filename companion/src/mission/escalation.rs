//! A landing the control loop orders (the escalation of a hold on a silent teammate,
//! `control::silent_teammates`): LAND here, retried until obeyed, as the battery failsafe.

use aircap_protocol::MissionState;

use super::machine::{Mission, steering};
use super::types::{AutopilotRequest, MissionOutput, Observation};

impl Mission {
    /// LAND where the vehicle is, for `why`; only while we steer (otherwise nothing: the
    /// autopilot, a pilot or a landing already flies).
    pub fn land_here(&mut self, why: &str, obs: &Observation) -> Vec<MissionOutput> {
        let mut out = Vec::new();
        let Some(v) = obs.vehicle else {
            return out;
        };
        if !steering(self.state) {
            return out;
        }
        self.supersede(why, &mut out);
        self.hold_here(Some(&v));
        self.go(MissionState::Landing, why, &mut out);
        self.order_land(AutopilotRequest::Land, obs.now, &mut out);
        out
    }
}
