//! Separation between the vehicles, not only between the references.
//!
//! The autopilot flies the reference with a lag: it carries its own velocity, and its
//! position loop turns a reference that leads it into extra speed. A reference kept 3 m from
//! a teammate therefore does not keep the vehicle 3 m away (measured in closed loop: 0.37 m for
//! 8 MAVs, head-on MAVs 0.01 m). So, per teammate, each MAV may use half of the gap above the
//! minimum separation (the teammate, running the same filter, uses the other half): within
//! that half it must be able to stop, from the larger of the reference's and the vehicle's own
//! closing speed, after a reaction time, at a braking rate below the acceleration limit. That
//! bounds the reference's closing velocity and how far the reference may lead the vehicle
//! toward the teammate (a lead past the budget is pulled back, behind the vehicle if the
//! vehicle already closes too fast, which makes the autopilot brake). The gap is counted from
//! the separation plus [`MARGIN_M`].

use nalgebra::Vector3;

use super::limits::Limits;

/// The autopilot's reaction to a new reference (its velocity loop's time constant and the
/// link's latency), s.
pub const REACTION_S: f64 = 0.5;
/// The share of the acceleration limit counted on for braking (the rest is left for the
/// autopilot's other demands).
pub const BRAKE_FRACTION: f64 = 0.5;
/// Aim this far outside the minimum separation: what the autopilot's overshoot may still eat
/// (measured with the budget at exactly the separation: 2.96 m for 8 converging MAVs).
pub const MARGIN_M: f64 = 0.5;
/// Passes over the teammates (each pass bounds one teammate at a time).
const ROUNDS: usize = 4;

/// Distance needed to stop from `closing_mps` after the reaction time at `brake_mps2`.
pub fn stopping_m(closing_mps: f64, brake_mps2: f64) -> f64 {
    let c = closing_mps.max(0.0);
    c * REACTION_S + c * c / (2.0 * brake_mps2)
}

/// The closing speed that stops within `budget_m` (inverse of [`stopping_m`]).
pub fn max_closing_mps(budget_m: f64, brake_mps2: f64) -> f64 {
    let b = budget_m.max(0.0);
    brake_mps2 * (-REACTION_S + (REACTION_S * REACTION_S + 2.0 * b / brake_mps2).sqrt())
}

/// The reference (`p`, `v`) bounded against each teammate in `mates` (their positions), given
/// the vehicle's measured `own_p`/`own_v`. Inputs finite; returns the bounded reference.
pub fn limit(
    l: &Limits,
    own_p: &Vector3<f64>,
    own_v: &Vector3<f64>,
    p: &Vector3<f64>,
    v: &Vector3<f64>,
    mates: &[Vector3<f64>],
) -> (Vector3<f64>, Vector3<f64>) {
    let brake = BRAKE_FRACTION * l.max_acceleration_mps2;
    let (mut p, mut v) = (*p, *v);
    for _ in 0..ROUNDS {
        let mut changed = false;
        for t in mates {
            let d = own_p - t;
            let dist = d.norm();
            // Away from the teammate; straight up when on top of it (the push below separates).
            let away = if dist > 1e-9 { d / dist } else { Vector3::z() };
            let budget = 0.5 * (dist - l.min_separation_m - MARGIN_M);
            let c_max = max_closing_mps(budget, brake);
            let closing = -v.dot(&away);
            if closing > c_max + 1e-12 {
                v += away * (closing - c_max);
                changed = true;
            }
            let own_closing = -own_v.dot(&away);
            let lead_max = budget - stopping_m(closing.min(c_max).max(own_closing), brake);
            let lead = -(p - own_p).dot(&away);
            if lead > lead_max + 1e-12 {
                p += away * (lead - lead_max);
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    (p, v)
}
