//! What ends a hold on a silent teammate (review s7 m1), pure: the operator's "forget MAV n"
//! and, failing that, an escalation after `failsafe.teammate_silent_escalate_s`.
//!
//! Why LAND here is the escalation. A silent teammate's autopilot has stopped flying our
//! reference: ArduPilot Guided holds its last target after `GUID_TIMEOUT`, PX4 takes its
//! offboard-loss action after `COM_OF_LOSS_T` (Hold, Land at its own spot, or RTL, which
//! first climbs where it is). Hovering on is no answer: the batteries end it with each
//! autopilot's own failsafe RTL, all at one default altitude (AP `RTL_ALT`, PX4
//! `RTL_RETURN_ALT`), staggered only by chance. A LAND (AP LAND / PX4 AUTO.LAND) descends
//! vertically: away from the RTL layers above the formation and, when this MAV is
//! horizontally clear of the teammate's last position by the separation plus its σ, without
//! closing on it. When it is not clear (the teammate last seen below or above us) the MAV
//! keeps holding and the operator is told: only they can know where it went.

use aircap_protocol::{Alert, MavId, Severity};
use nalgebra::Vector2;

use crate::safety::{Limits, Teammate};

/// What [`SilentTeammates::tick`] asks of the control loop.
#[derive(Debug, Clone, PartialEq)]
pub enum Escalation {
    /// Critical alert and LAND here.
    Land(Alert),
    /// Critical alert; keep holding (not horizontally clear of the silent teammate).
    KeepHolding(Alert),
}

#[derive(Debug, Clone, Default)]
pub struct SilentTeammates {
    /// Teammates the operator declared gone, with the receipt time of their last record:
    /// ignored until a newer state arrives.
    forgotten: Vec<(MavId, f64)>,
    /// Since when (receipt clock, s) the safety layer holds for a silent teammate.
    holding_since_s: Option<f64>,
    escalated: bool,
    /// The teammates and the receipt clock of the last tick (for the operator's command).
    last: Vec<Teammate>,
    last_now_s: f64,
}

impl SilentTeammates {
    /// The teammates that count this tick: the forgotten ones are left out until heard
    /// again (a state received after the command); a teammate heard again is remembered no
    /// more, with an alert.
    pub fn counted(&mut self, mates: &[Teammate], receipt_now_s: f64) -> (Vec<Teammate>, Vec<Alert>) {
        let mut alerts = Vec::new();
        self.forgotten.retain(|(id, at_s)| {
            let back = mates.iter().any(|t| t.mav == Some(*id) && t.received_s > *at_s);
            if back {
                alerts.push(Alert {
                    severity: Severity::Warning,
                    code: "safety.teammate_back".into(),
                    text: format!("{id} heard again after it was forgotten: kept clear of again"),
                });
            }
            !back
        });
        let counted: Vec<Teammate> = mates
            .iter()
            .filter(|t| !t.mav.is_some_and(|id| self.forgotten.iter().any(|(f, _)| *f == id)))
            .copied()
            .collect();
        self.last = mates.to_vec();
        self.last_now_s = receipt_now_s;
        (counted, alerts)
    }

    /// The operator's `ForgetTeammate`: `Ok` when `mav` was silent (it is forgotten),
    /// `Err(reason)` otherwise.
    pub fn forget(&mut self, mav: MavId, me: MavId, l: &Limits) -> Result<(), String> {
        if mav == me {
            return Err(format!("{mav} is this MAV"));
        }
        let Some(t) = self.last.iter().find(|t| t.mav == Some(mav)) else {
            return Err(format!("{mav} was never heard here"));
        };
        let silent = t.view(self.last_now_s, l).is_none_or(|v| v.silent);
        if !silent {
            return Err(format!("{mav} is heard: not forgotten"));
        }
        if !self.forgotten.iter().any(|(f, _)| *f == mav) {
            self.forgotten.push((mav, t.received_s));
        }
        Ok(())
    }

    /// Not steering: no hold, no escalation pending.
    pub fn reset(&mut self) {
        self.holding_since_s = None;
        self.escalated = false;
    }

    /// One steering tick: `holding` whether the safety layer held for a silent teammate,
    /// `own_enu_m` this vehicle. Escalates once per hold, after `escalate_s`.
    pub fn tick(
        &mut self,
        holding: bool,
        own_enu_m: Option<[f64; 3]>,
        escalate_s: f64,
        l: &Limits,
    ) -> Option<Escalation> {
        if !holding {
            self.reset();
            return None;
        }
        let now_s = self.last_now_s;
        let since = *self.holding_since_s.get_or_insert(now_s);
        if self.escalated || now_s - since < escalate_s {
            return None;
        }
        self.escalated = true;
        let clear_m = own_enu_m.map(|p| self.horizontal_clearance_m(&p, l));
        let text = |what: &str| {
            format!(
                "held {:.0} s for a silent teammate: {what} (ForgetTeammate ends the hold if it is gone)",
                now_s - since
            )
        };
        match clear_m {
            Some(c) if c >= 0.0 => Some(Escalation::Land(Alert {
                severity: Severity::Critical,
                code: "safety.teammate_silent_escalated".into(),
                text: text("landing here, clear of its last position"),
            })),
            _ => Some(Escalation::KeepHolding(Alert {
                severity: Severity::Critical,
                code: "safety.teammate_silent_escalated".into(),
                text: text("not clear of its last position to descend: still holding, land or forget it"),
            })),
        }
    }

    /// The least horizontal distance to a silent teammate's (extrapolated, capped) position
    /// beyond the separation and its σ, m: ≥ 0 means a vertical descent does not close on it.
    fn horizontal_clearance_m(&self, own: &[f64; 3], l: &Limits) -> f64 {
        self.last
            .iter()
            .filter(|t| !t.mav.is_some_and(|id| self.forgotten.iter().any(|(f, _)| *f == id)))
            .filter_map(|t| t.view(self.last_now_s, l))
            .filter(|v| v.silent)
            .map(|v| {
                let d = Vector2::new(own[0] - v.position_enu_m.x, own[1] - v.position_enu_m.y).norm();
                d - l.min_separation_m - v.sigma_m
            })
            .fold(f64::INFINITY, f64::min)
    }
}
