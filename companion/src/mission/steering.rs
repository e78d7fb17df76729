//! The setpoint to fly (before the safety layer), searching and following.

use aircap_protocol::{MissionState, Severity};

use super::machine::{Mission, alert};
use super::planner::{PlannerContext, yaw_toward};
use super::types::{MissionOutput, Observation, PersonSnapshot};
use crate::safety::Setpoint;

impl Mission {
    pub(super) fn start_search(&mut self, anchor: Option<[f64; 3]>, obs: &Observation, out: &mut Vec<MissionOutput>) {
        self.search_anchor = anchor;
        self.search_since = obs.now;
        self.search_yaw0_ned_rad = obs.vehicle.map(|v| v.yaw_ned_rad).unwrap_or(0.0);
        self.go(
            MissionState::Searching,
            if anchor.is_some() { "person lost" } else { "follow" },
            out,
        );
    }

    /// The estimate, if its latest measurement is fresh enough to steer by
    /// (`mission.max_person_age_s`).
    pub(super) fn person_fresh(&self, obs: &Observation) -> Option<PersonSnapshot> {
        obs.person
            .filter(|p| obs.now.seconds_since(p.last_update) <= self.settings.mission.max_person_age_s)
    }

    /// The estimate, if not yet lost (`failsafe.person_lost_s`).
    fn person_known(&self, obs: &Observation) -> Option<PersonSnapshot> {
        obs.person
            .filter(|p| obs.now.seconds_since(p.last_update) < self.settings.failsafe.person_lost_s)
    }

    pub(super) fn update_follow(&mut self, obs: &Observation, out: &mut Vec<MissionOutput>) {
        let fresh = self.person_fresh(obs).is_some();
        let known = self.person_known(obs).is_some();
        let here = obs.vehicle.map(|v| v.position_enu_m);
        match self.state {
            MissionState::Searching if fresh => self.go(MissionState::Following, "person found", out),
            MissionState::Following if !known => {
                out.push(alert(
                    Severity::Warning,
                    "failsafe.person_lost",
                    "no person estimate: holding and searching",
                ));
                self.start_search(here, obs, out);
            }
            MissionState::Following if !fresh && self.coast_hold.is_none() => {
                out.push(alert(
                    Severity::Warning,
                    "mission.person_stale",
                    "person estimate too old to steer by: holding",
                ));
                self.coast_hold = here;
            }
            MissionState::Following if !fresh => {}
            MissionState::Following => self.coast_hold = None,
            _ => {}
        }
    }

    /// The setpoint to steer by now (before the safety layer); `None` when the autopilot
    /// flies by itself (takeoff, landing, RTL), a pilot does, or nothing is known.
    pub fn desired_setpoint(&mut self, obs: &Observation) -> Option<Setpoint> {
        if !self.wants_setpoints() {
            return None;
        }
        let v = obs.vehicle?;
        let hold = |p: [f64; 3], yaw: f64| Setpoint {
            position_enu_m: p,
            velocity_enu_mps: [0.0; 3],
            yaw_ned_rad: yaw,
        };
        match self.state {
            MissionState::Holding
            | MissionState::Failsafe
            | MissionState::Landing
            | MissionState::ReturningToLaunch => {
                Some(hold(self.hold_point.unwrap_or(v.position_enu_m), self.hold_yaw_ned_rad))
            }
            MissionState::Searching => {
                let rate = self.settings.failsafe.search_yaw_rate_deg_s.to_radians();
                let yaw = self.search_yaw0_ned_rad + rate * obs.now.seconds_since(self.search_since).max(0.0);
                let position = match self.search_anchor {
                    Some(p) => p,
                    None => {
                        let ctx = PlannerContext {
                            vehicle: &v,
                            person: None,
                            person_expected_enu_m: self.settings.mission.person_expected_enu_m,
                        };
                        self.planner
                            .desired(&ctx)
                            .map(|s| s.position_enu_m)
                            .unwrap_or(v.position_enu_m)
                    }
                };
                // Until close to the search point, face the expected area; then sweep.
                let far = (0..3)
                    .map(|k| (position[k] - v.position_enu_m[k]).powi(2))
                    .sum::<f64>()
                    .sqrt()
                    > 2.0;
                let yaw = if far && self.search_anchor.is_none() {
                    yaw_toward(&v.position_enu_m, &self.settings.mission.person_expected_enu_m).unwrap_or(yaw)
                } else {
                    yaw
                };
                if far {
                    // The sweep starts once there.
                    self.search_since = obs.now;
                    self.search_yaw0_ned_rad = yaw;
                }
                Some(hold(position, yaw))
            }
            MissionState::Following => {
                if let Some(p) = self.coast_hold {
                    // Stale estimate: wait here facing where the person was last seen.
                    let yaw = obs
                        .person
                        .and_then(|q| yaw_toward(&v.position_enu_m, &q.position_enu_m))
                        .unwrap_or(v.yaw_ned_rad);
                    return Some(hold(p, yaw));
                }
                let person = self.person_fresh(obs);
                let ctx = PlannerContext {
                    vehicle: &v,
                    person: person.as_ref(),
                    person_expected_enu_m: self.settings.mission.person_expected_enu_m,
                };
                self.planner.desired(&ctx)
            }
            _ => None,
        }
    }
}
