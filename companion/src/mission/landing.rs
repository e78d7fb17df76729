//! LAND / RTL orders, re-sent until the vehicle obeys. A refused or unacknowledged LAND must
//! not leave the vehicle hovering in GUIDED without setpoints: until the mode shows LAND /
//! RTL (or the vehicle disarms) the machine holds position (setpoints) and asks again; an
//! RTL refused [`RTL_ATTEMPTS`] times becomes a LAND.

use aircap_protocol::{FlightMode, MissionState, Severity, Timestamp};

use super::machine::{Mission, alert};
use super::types::{AutopilotRequest, MissionOutput, Observation, RequestFailure, VehicleSnapshot};

/// Wait between a refused/unanswered order and the next.
pub(super) const LAND_RETRY_S: f64 = 1.0;
/// An accepted order whose mode has not shown after this long is sent again (heartbeats
/// come at ≈ 1 Hz).
pub(super) const LAND_CONFIRM_S: f64 = 3.0;
pub(super) const RTL_ATTEMPTS: u32 = 3;
/// N7: LANDs re-sent because the mode became GUIDED, at most this many in
/// [`LAND_REGRAB_WINDOW_S`]; then someone else commands the vehicle (another GCS, a pilot's
/// mode switch set to GUIDED): a handover, said as Critical.
pub(super) const LAND_REGRABS: usize = 2;
pub(super) const LAND_REGRAB_WINDOW_S: f64 = 30.0;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct LandOrder {
    pub req: AutopilotRequest,
    pub attempts: u32,
    /// A request is out and its result not back.
    pub awaiting: bool,
    /// When to send again if the vehicle has not obeyed.
    pub next_at: Timestamp,
    /// The vehicle shows the mode (or disarmed).
    pub obeyed: bool,
    /// We ordered it (false: the autopilot's or a pilot's LAND/RTL that the mission follows).
    pub ours: bool,
}

pub(super) fn target_mode(req: AutopilotRequest) -> FlightMode {
    match req {
        AutopilotRequest::ReturnToLaunch => FlightMode::Rtl,
        _ => FlightMode::Land,
    }
}

impl Mission {
    /// Send a LAND or RTL and keep at it until obeyed.
    pub(super) fn order_land(&mut self, req: AutopilotRequest, now: Timestamp, out: &mut Vec<MissionOutput>) {
        self.send_land(req, out);
        self.control = super::handover::Control::Off;
        self.land = Some(LandOrder {
            req,
            attempts: 1,
            awaiting: true,
            next_at: now.plus_secs(LAND_CONFIRM_S),
            obeyed: false,
            ours: true,
        });
    }

    /// Send one LAND/RTL request (its result is counted back, N6).
    fn send_land(&mut self, req: AutopilotRequest, out: &mut Vec<MissionOutput>) {
        out.push(MissionOutput::Autopilot(req));
        self.lands_in_flight += 1;
    }

    /// A LAND/RTL cancelled by a newer request of ours (N6): when no other attempt is out,
    /// the order no longer waits (asked again after [`LAND_RETRY_S`] if not obeyed).
    pub(super) fn on_land_cancelled(&mut self, req: AutopilotRequest, obs: &Observation) {
        if self.lands_in_flight > 0 {
            return;
        }
        if let Some(o) = self.land.as_mut().filter(|o| o.req == req && o.awaiting) {
            o.awaiting = false;
            o.next_at = obs.now.plus_secs(LAND_RETRY_S);
        }
    }

    /// Follow a LAND/RTL the autopilot (its failsafe) or a pilot chose: tracked like an order
    /// that was obeyed, so that a later switch to another mode is a handover and the battery
    /// failsafe knows the landing is under way (S3). Nothing is sent.
    pub(super) fn follow_land(&mut self, mode: FlightMode, why: &str, out: &mut Vec<MissionOutput>) {
        let (req, state) = if mode == FlightMode::Land {
            (AutopilotRequest::Land, MissionState::Landing)
        } else {
            (AutopilotRequest::ReturnToLaunch, MissionState::ReturningToLaunch)
        };
        self.control = super::handover::Control::Off;
        self.go(state, why, out);
        self.land = Some(LandOrder {
            req,
            attempts: 0,
            awaiting: false,
            next_at: self.last_now,
            obeyed: true,
            ours: false,
        });
    }

    pub(super) fn on_land_result(
        &mut self,
        req: AutopilotRequest,
        result: Result<(), RequestFailure>,
        obs: &Observation,
        out: &mut Vec<MissionOutput>,
    ) {
        if self.lands_in_flight > 0 {
            // An older attempt's answer: the newer attempt's result decides (N6).
            return;
        }
        let Some(order) = self.land.as_mut().filter(|o| o.req == req) else {
            if let Err(e) = result {
                out.push(alert(
                    Severity::Warning,
                    "autopilot.request_failed",
                    format!("{req:?}: {e}"),
                ));
            }
            return;
        };
        order.awaiting = false;
        match result {
            Ok(()) => order.next_at = obs.now.plus_secs(LAND_CONFIRM_S),
            Err(e) => {
                order.next_at = obs.now.plus_secs(LAND_RETRY_S);
                let obeyed = obs.vehicle.is_some_and(|v| v.mode == target_mode(req) || !v.armed);
                if !obeyed {
                    out.push(alert(
                        Severity::Critical,
                        "mission.land_refused",
                        format!("{req:?} (attempt {}): {e}; asking again", order.attempts),
                    ));
                }
            }
        }
    }

    pub(super) fn landing_tick(&mut self, obs: &Observation, v: &VehicleSnapshot, out: &mut Vec<MissionOutput>) {
        if !matches!(self.state, MissionState::Landing | MissionState::ReturningToLaunch) {
            return;
        }
        let Some(mut order) = self.land else { return };
        if v.mode == target_mode(order.req) || !v.armed {
            order.obeyed = true;
            self.land = Some(order);
            return;
        }
        if order.obeyed {
            // The vehicle obeyed, then left the mode: the autopilot's own RTL→LAND (or
            // LAND→RTL) is followed; any other mode is a pilot (RC, another GCS) taking over,
            // never fought with another LAND.
            match v.mode {
                FlightMode::Land | FlightMode::Rtl => {
                    let (req, state) = if v.mode == FlightMode::Land {
                        (AutopilotRequest::Land, MissionState::Landing)
                    } else {
                        (AutopilotRequest::ReturnToLaunch, MissionState::ReturningToLaunch)
                    };
                    self.go(state, "the autopilot changed the landing mode", out);
                    self.land = Some(LandOrder { req, ..order });
                }
                // GUIDED after a LAND of ours is only ever ours (a SET_MODE racing the LAND)
                // or a GCS's, never a pilot's stick: ask again instead of leaving the vehicle
                // hovering in GUIDED with nothing steering it (s2).
                FlightMode::Guided if order.ours => {
                    self.land_regrabs
                        .retain(|t| obs.now.seconds_since(*t) < LAND_REGRAB_WINDOW_S);
                    if self.land_regrabs.len() >= LAND_REGRABS {
                        // N7: GUIDED again after two re-sends: not a race of ours.
                        out.push(alert(
                            Severity::Critical,
                            "mission.land_contested",
                            format!(
                                "{:?} overridden by GUIDED {} times in {LAND_REGRAB_WINDOW_S} s: someone else commands the vehicle; handing over",
                                order.req,
                                LAND_REGRABS + 1
                            ),
                        ));
                        self.land_regrabs.clear();
                        self.hand_over(v.mode, "GUIDED over our landing again", out);
                        return;
                    }
                    self.land_regrabs.push(obs.now);
                    out.push(alert(
                        Severity::Warning,
                        "mission.land_again",
                        format!("{:?} was obeyed, then the mode became GUIDED: asking again", order.req),
                    ));
                    self.hold_here(Some(v));
                    self.send_land(order.req, out);
                    self.land = Some(LandOrder {
                        attempts: order.attempts + 1,
                        awaiting: true,
                        next_at: obs.now.plus_secs(LAND_CONFIRM_S),
                        obeyed: false,
                        ..order
                    });
                }
                mode => self.hand_over(mode, "the pilot took over from the landing", out),
            }
            return;
        }
        // A disarm in flight (the S4 Abort) is not cancelled by a LAND: its result first.
        if order.awaiting || obs.now < order.next_at || self.disarms_in_flight > 0 {
            self.land = Some(order);
            return;
        }
        if order.req == AutopilotRequest::ReturnToLaunch && order.attempts >= RTL_ATTEMPTS {
            out.push(alert(
                Severity::Critical,
                "mission.rtl_refused",
                format!("RTL not obeyed after {} attempts: landing here", order.attempts),
            ));
            self.go(MissionState::Landing, "RTL refused", out);
            self.order_land(AutopilotRequest::Land, obs.now, out);
            return;
        }
        order.attempts += 1;
        order.awaiting = true;
        order.next_at = obs.now.plus_secs(LAND_CONFIRM_S);
        self.send_land(order.req, out);
        self.land = Some(order);
    }
}
