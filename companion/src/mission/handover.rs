//! Who flies: the companion (the autopilot in its guided mode, GUIDED / OFFBOARD) or a pilot
//! (RC, another ground station) in any other mode.
//!
//! Our control is *requested* (a SetGuided went out) until the HEARTBEAT shows the guided
//! mode, then *held*. A mode change while held that we did not ask for is a pilot taking
//! over: the machine hands over (`PilotControl`, nothing sent) and stays handed over until
//! the operator re-engages (Hold, Follow, GoTo). LAND/RTL chosen by the pilot or by the
//! autopilot's own failsafe are followed (Landing / ReturningToLaunch), not fought.

use aircap_protocol::{AckResult, FlightMode, MissionState, Severity, Timestamp};

use super::machine::{Mission, alert, steering};
use super::types::{AutopilotRequest, MissionOutput, Observation, RequestFailure, VehicleSnapshot};
use crate::autopilot::family::autopilot_takeoff_mode;

/// A guided-mode request not visible in the HEARTBEAT after this long is sent again (PX4
/// needs ≥ 1.2 s of setpoints first, heartbeats come at ≈ 1 Hz).
pub(super) const GUIDED_CONFIRM_S: f64 = 4.0;
/// … this many times; then the autopilot keeps flying by itself and we hand over.
pub(super) const GUIDED_ATTEMPTS: u32 = 3;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Control {
    /// Not steering (on the ground, the autopilot climbs/lands by itself, or handed over).
    Off,
    /// SetGuided sent (`attempts` so far) at `at`; the mode is not yet the guided one.
    /// `custom_mode`: the raw mode when we asked; another change meanwhile is not ours.
    Requested {
        at: Timestamp,
        attempts: u32,
        custom_mode: Option<u32>,
    },
    /// The vehicle is in the guided mode under our control.
    Held,
}

impl Mission {
    /// Take (or keep) control: nothing to do when the vehicle is already in the guided mode.
    pub(super) fn engage(&mut self, v: Option<&VehicleSnapshot>, now: Timestamp, out: &mut Vec<MissionOutput>) {
        match v {
            Some(v) if v.mode == FlightMode::Guided => self.control = Control::Held,
            _ => {
                let attempts = match self.control {
                    Control::Requested { attempts, .. } => attempts,
                    _ => 0,
                };
                self.control = Control::Requested {
                    at: now,
                    attempts: attempts + 1,
                    custom_mode: v.map(|v| v.custom_mode),
                };
                out.push(MissionOutput::Autopilot(AutopilotRequest::SetGuided));
            }
        }
    }

    /// A pilot (or the autopilot) flies in `mode`: stop steering and say so.
    pub(super) fn hand_over(&mut self, mode: FlightMode, why: &str, out: &mut Vec<MissionOutput>) {
        self.control = Control::Off;
        self.finish_pending(
            AckResult::Failed {
                reason: format!("{why} (mode {mode:?})"),
            },
            out,
        );
        out.push(alert(
            Severity::Warning,
            "mission.pilot_control",
            format!("{why}: mode {mode:?}; the companion sends nothing until the operator re-engages"),
        ));
        self.go(MissionState::PilotControl, why, out);
    }

    /// Each tick while we steer: confirm our control or notice a takeover.
    pub(super) fn handover_tick(&mut self, obs: &Observation, v: &VehicleSnapshot, out: &mut Vec<MissionOutput>) {
        let ours = steering(self.state) || self.state == MissionState::Failsafe && self.wants_setpoints();
        if !ours {
            return;
        }
        match (self.control, v.mode) {
            (_, FlightMode::Guided) => self.control = Control::Held,
            (Control::Held, FlightMode::Land) => self.follow_land(v.mode, "autopilot switched to LAND", out),
            (Control::Held, FlightMode::Rtl) => self.follow_land(v.mode, "autopilot switched to RTL", out),
            (Control::Held, mode) => self.hand_over(mode, "the pilot took over", out),
            // While our request is pending: the autopilot's own LAND/RTL (a failsafe) is
            // followed, never answered with another SetGuided …
            // Only a *switch* to LAND/RTL after we asked: a LAND/RTL that was already the mode
            // when we asked (Hold during an obeyed landing) is what our request replaces, and the
            // 1 Hz HEARTBEAT still shows it for a while (review S2).
            (Control::Requested { custom_mode, .. }, FlightMode::Land | FlightMode::Rtl)
                if custom_mode != Some(v.custom_mode) =>
            {
                self.follow_land(v.mode, "the autopilot switched to LAND/RTL", out)
            }
            // … and any other mode change we did not ask for is a pilot (PX4 AUTO.LOITER →
            // POSCTL maps Loiter → Loiter: the raw number shows it). PX4 finishing its
            // AUTO.TAKEOFF into AUTO.LOITER is the autopilot's own.
            (
                Control::Requested {
                    custom_mode: Some(c0), ..
                },
                mode,
            ) if v.custom_mode != c0
                && !(autopilot_takeoff_mode(obs.autopilot_family, c0)
                    && autopilot_takeoff_mode(obs.autopilot_family, v.custom_mode)) =>
            {
                self.hand_over(
                    mode,
                    "the pilot changed the mode while our guided mode was pending",
                    out,
                )
            }
            (Control::Requested { at, attempts, .. }, mode) if obs.now.seconds_since(at) > GUIDED_CONFIRM_S => {
                if attempts < GUIDED_ATTEMPTS {
                    self.engage(Some(v), obs.now, out);
                } else {
                    self.hand_over(mode, "the guided mode was not entered", out);
                }
            }
            (Control::Off, _) => self.engage(Some(v), obs.now, out),
            _ => {}
        }
    }

    /// SetGuided's result: judged by the mode the vehicle shows.
    pub(super) fn on_guided_result(
        &mut self,
        result: Result<(), RequestFailure>,
        obs: &Observation,
        out: &mut Vec<MissionOutput>,
    ) {
        let Control::Requested { .. } = self.control else {
            return;
        };
        match (result, obs.vehicle) {
            (_, Some(v)) if v.mode == FlightMode::Guided => self.control = Control::Held,
            // Accepted, or unknown: the heartbeat will tell (handover_tick re-asks).
            (Ok(()), _) => {}
            (Err(e), _) if e.maybe_executed => {}
            // PX4 TEMPORARILY_REJECTED (e.g. OFFBOARD before it saw enough setpoints): not a
            // pilot; handover_tick asks again after GUIDED_CONFIRM_S, up to GUIDED_ATTEMPTS.
            (Err(e), _) if e.transient => {
                tracing::info!(%e, "guided mode temporarily rejected; asking again");
            }
            (Err(e), v) => {
                out.push(alert(
                    Severity::Warning,
                    "mission.guided_refused",
                    format!("guided mode refused: {e}"),
                ));
                if steering(self.state) {
                    self.hand_over(
                        v.map_or(FlightMode::Other, |v| v.mode),
                        "the guided mode was refused",
                        out,
                    );
                } else {
                    self.control = Control::Off;
                }
            }
        }
    }
}
