//! Separation between the vehicles, not only between the references.
//!
//! The autopilot flies the reference with a lag: it carries its own velocity, and its
//! position loop turns a reference that leads it into extra speed. A reference kept 3 m from
//! a teammate therefore does not keep the vehicle 3 m away (measured in closed loop: 0.37 m for
//! 8 MAVs, head-on MAVs 0.01 m). So, per teammate, each MAV may use a share of the gap above
//! the minimum separation: half against a teammate that runs the same filter (it uses the other
//! half; if it already closes too fast for its half, the excess comes out of ours), the whole
//! gap against one that does not (taking off, landing, RTL, a failsafe, a pilot, a silent
//! companion), whose approach speed then adds to ours (it is assumed to keep its velocity).
//! Within its share the MAV must be able to stop, from the larger of the reference's and the
//! vehicle's own closing speed, after a reaction time, at a braking rate below the
//! acceleration limit. That bounds the reference's closing velocity and how far the reference
//! may lead the vehicle toward the teammate (a lead past the budget is pulled back, behind the
//! vehicle if the vehicle already closes too fast, which makes the autopilot brake). The gap is
//! counted from the separation plus [`MARGIN_M`]; inside that, the reference moves away.

use nalgebra::Vector3;

use super::limits::Limits;
use super::teammate::MateView;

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

/// Inside the (known) gap, the reference moves away from the teammate at least this fast per
/// metre of intrusion, 1/s: a push-back speed, not only a position behind the vehicle (at the
/// position loop's 1/s that alone retreats at 0.25 m/s at 3 m; an unfiltered teammate
/// closing at 2 m/s then flies through).
pub const AWAY_GAIN_PER_S: f64 = 2.0;

/// The budget (m) this MAV may use toward one teammate, and the teammate's approach speed to
/// add to this MAV's own closing speed (m/s), for the gap `gap_m` (above separation + margin).
/// A cooperating teammate brakes within its half of the gap; when it already closes too
/// fast for that half, the excess comes out of this MAV's half. Any other teammate is
/// assumed to keep its velocity: this MAV takes the whole gap, in the teammate's frame.
fn share(gap_m: f64, approach_mps: f64, cooperative: bool, brake: f64) -> (f64, f64) {
    if cooperative {
        let half = 0.5 * gap_m;
        let excess = (stopping_m(approach_mps, brake) - half.max(0.0)).max(0.0);
        (half - excess, 0.0)
    } else {
        (gap_m, approach_mps)
    }
}

/// The reference (`p`, `v`) bounded against each teammate in `mates`, given the vehicle's
/// measured `own_p`/`own_v`. Inputs finite; returns the bounded reference.
///
/// Per teammate the gap is counted from its extrapolated position, less separation,
/// [`MARGIN_M`], its position uncertainty (`sigma_m`) and how far it may have got since its
/// state (`unknown_m`). When only those last two make the gap negative (a silent teammate's
/// growing sphere, a poor fix), the reference may not close on it, but is not pushed away: a
/// sphere growing at the speed limit cannot be outrun, and fleeing it would scatter the
/// fleet. Inside separation + margin, the reference moves away at [`AWAY_GAIN_PER_S`] per
/// metre.
pub fn limit(
    l: &Limits,
    own_p: &Vector3<f64>,
    own_v: &Vector3<f64>,
    p: &Vector3<f64>,
    v: &Vector3<f64>,
    mates: &[MateView],
) -> (Vector3<f64>, Vector3<f64>) {
    let brake = BRAKE_FRACTION * l.max_acceleration_mps2;
    let (mut p, mut v) = (*p, *v);
    for _ in 0..ROUNDS {
        let mut changed = false;
        for m in mates {
            let t = &m.position_enu_m;
            let d = own_p - t;
            let dist = d.norm();
            // Away from the teammate; straight up when on top of it (the push separates).
            let away = if dist > 1e-9 { d / dist } else { Vector3::z() };
            // Only an approach counts: a teammate flying away may turn round.
            let approach = m.velocity_enu_mps.dot(&away).max(0.0);
            let known_gap = dist - l.min_separation_m - MARGIN_M;
            let (known, rel) = share(known_gap, approach, m.cooperative, brake);
            let (budget, _) = share(known_gap - m.sigma_m - m.unknown_m, approach, m.cooperative, brake);
            let budget = if budget >= 0.0 { budget } else { known.min(0.0) };
            // Closing speeds relative to the teammate (its approach added when it does not
            // brake for its own share).
            let c_max = if budget >= 0.0 {
                max_closing_mps(budget, brake)
            } else {
                -(AWAY_GAIN_PER_S * -budget).min(l.max_horizontal_speed_mps)
            };
            let closing = -v.dot(&away) + rel;
            if closing > c_max + 1e-12 {
                v += away * (closing - c_max);
                changed = true;
            }
            let own_closing = -own_v.dot(&away) + rel;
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
