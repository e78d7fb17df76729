//! What ends a hold on a silent teammate (review s7 m1, s9 Q1/Q2), pure: the operator's
//! "forget MAV n" and an escalation alert after `failsafe.teammate_silent_escalate_s`.
//!
//! The escalation does not fly anything by itself (review s9 Q2: an autonomous fleet-wide
//! LAND cannot check its descent column against every teammate): a Critical alert to the
//! operator, repeated every [`ESCALATION_REPEAT_S`], while the MAV keeps holding. A forgotten
//! teammate ends the hold and frees its formation slot, but on both stacks it most likely
//! still hovers where it went silent (AP Guided holds its target, PX4's default offboard-loss
//! action holds): it stays a static keep-out (review s9 Q1) — a vertical column over the
//! whole altitude band around the segment from its last heard position to its capped
//! extrapolated point, radius separation + σ + [`FORGOTTEN_DRIFT_M`] — fed to the filter as
//! stopped, non-cooperative points, until it is heard again.

use aircap_protocol::{Alert, MavId, Severity};

use crate::safety::{Limits, Teammate};

/// The escalation alert is repeated this often while the hold lasts, s.
pub const ESCALATION_REPEAT_S: f64 = 30.0;
/// What a forgotten (hovering, unheard) teammate may have drifted besides its σ, m.
pub const FORGOTTEN_DRIFT_M: f64 = 2.0;
/// Spacing of the points that make a forgotten teammate's column, m (≤ half the separation
/// in practice: the column's surface lies within the points' spheres).
const COLUMN_STEP_M: f64 = 1.5;

#[derive(Debug, Clone, Default)]
pub struct SilentTeammates {
    /// Teammates the operator declared gone, with the receipt time of their last record:
    /// ignored until a newer state arrives.
    forgotten: Vec<(MavId, f64)>,
    /// Since when (receipt clock, s) the safety layer holds for a silent teammate.
    holding_since_s: Option<f64>,
    /// When the last escalation alert went out (receipt clock, s).
    alerted_at_s: Option<f64>,
    /// The teammates and the receipt clock of the last tick (for the operator's command).
    last: Vec<Teammate>,
    last_now_s: f64,
}

impl SilentTeammates {
    /// The teammates that count this tick: the forgotten ones are left out until heard
    /// again (a state received after the command); a teammate heard again is remembered no
    /// more, with an alert.
    pub fn counted(&mut self, mates: &[Teammate], receipt_now_s: f64, l: &Limits) -> (Vec<Teammate>, Vec<Alert>) {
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
        let (forgotten, mut counted): (Vec<Teammate>, Vec<Teammate>) = mates
            .iter()
            .partition(|t| t.mav.is_some_and(|id| self.forgotten.iter().any(|(f, _)| *f == id)));
        for t in &forgotten {
            counted.extend(column_keepout(t, receipt_now_s, l));
        }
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
        self.alerted_at_s = None;
    }

    /// One steering tick: `holding` whether the safety layer held for a silent teammate.
    /// After `escalate_s` of holding, a Critical alert, repeated every
    /// [`ESCALATION_REPEAT_S`]; the MAV keeps holding.
    pub fn tick(&mut self, holding: bool, escalate_s: f64) -> Option<Alert> {
        if !holding {
            self.reset();
            return None;
        }
        let now_s = self.last_now_s;
        let since = *self.holding_since_s.get_or_insert(now_s);
        let due = match self.alerted_at_s {
            None => now_s - since >= escalate_s,
            Some(at) => now_s - at >= ESCALATION_REPEAT_S,
        };
        if !due {
            return None;
        }
        self.alerted_at_s = Some(now_s);
        Some(Alert {
            severity: Severity::Critical,
            code: "safety.teammate_silent_escalated".into(),
            text: format!(
                "held {:.0} s for a silent teammate: still holding; land the fleet, or ForgetTeammate if it is gone (it stays a keep-out)",
                now_s - since
            ),
        })
    }
}

/// A forgotten teammate as stopped, non-cooperative, heard points: a vertical column over
/// the altitude band around the segment from its last heard position to its capped
/// extrapolated point, each point with σ + [`FORGOTTEN_DRIFT_M`] of margin.
fn column_keepout(t: &Teammate, receipt_now_s: f64, l: &Limits) -> Vec<Teammate> {
    let Some(v) = t.view(receipt_now_s, l) else {
        return vec![];
    };
    let from = nalgebra::Vector3::from(t.position_enu_m);
    let to = v.position_enu_m;
    let along = ((to - from).norm() / COLUMN_STEP_M).ceil().max(0.0) as usize;
    let band = l.max_altitude_m - l.min_altitude_m;
    let up = (band.max(0.0) / COLUMN_STEP_M).ceil() as usize;
    let mut out = Vec::with_capacity((along + 1) * (up + 1));
    for a in 0..=along {
        let f = if along == 0 { 0.0 } else { a as f64 / along as f64 };
        let p = from + (to - from) * f;
        for k in 0..=up {
            let z = l.min_altitude_m + band * if up == 0 { 0.0 } else { k as f64 / up as f64 };
            out.push(Teammate {
                mav: None,
                position_enu_m: [p.x, p.y, z],
                velocity_enu_mps: [0.0; 3],
                position_sigma_m: v.sigma_m + FORGOTTEN_DRIFT_M,
                received_s: receipt_now_s,
                latency_s: 0.0,
                fresh_states: crate::safety::FRESH_STATES_TO_RESUME,
                airborne: true,
                filtered: false,
                ..*t
            });
        }
    }
    out
}
