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
/// The least share of a teammate's away direction (cos² of the angle) that the fence must
/// leave for [`slide_back`] to pull back along it.
const SLIDE_MIN: f64 = 0.5;
/// The share of the closing speed the bound takes off that is turned to the right instead.
pub const TIE_BREAK_FRACTION: f64 = 0.5;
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

/// One teammate's bound, from the vehicle's position (not from the reference).
#[derive(Debug, Clone, Copy)]
struct Bound {
    /// Unit vector from the teammate to the vehicle.
    away: Vector3<f64>,
    /// This MAV's budget, m (negative: inside separation + margin).
    budget_m: f64,
    /// The largest closing speed allowed, relative to the teammate, m/s (negative: move away).
    c_max_mps: f64,
    /// The teammate's approach speed added to this MAV's own closing speed, m/s.
    rel_mps: f64,
    /// It runs this filter (and so the same tie-break).
    cooperative: bool,
    /// This MAV's budget from the known gap less σ (no `unknown_m`), m: what a silent
    /// teammate's approach is counted against.
    known_sigma_m: f64,
    /// The teammate is silent (its velocity is a last report, not a measurement).
    silent: bool,
}

/// One teammate's bounds. Where only its uncertainty (σ, `unknown_m`) makes the budget
/// negative, two (review s7 N1): this MAV may not close on it itself (its own velocity, no
/// approach speed added: a silent teammate's last velocity must not drive it away for good),
/// and the approach speed counts only against the known gap to the extrapolated point.
///
/// Only for a silent teammate (review s8 P2): a live one's approach is measured, so the whole
/// bound holds; and the approach still counts against the known gap less σ, so a poor fix
/// keeps its margin.
fn bounds(l: &Limits, own_p: &Vector3<f64>, m: &MateView) -> Vec<Bound> {
    let b = bound(l, own_p, m);
    if !b.silent || b.budget_m != 0.0 || b.known_sigma_m < 0.0 {
        return vec![b];
    }
    let brake = BRAKE_FRACTION * l.max_acceleration_mps2;
    let known = Bound {
        budget_m: b.known_sigma_m,
        c_max_mps: max_closing_mps(b.known_sigma_m, brake),
        ..b
    };
    vec![Bound { rel_mps: 0.0, ..b }, known]
}

fn bound(l: &Limits, own_p: &Vector3<f64>, m: &MateView) -> Bound {
    let brake = BRAKE_FRACTION * l.max_acceleration_mps2;
    let d = own_p - m.position_enu_m;
    let dist = d.norm();
    // Away from the teammate; straight up when on top of it (the push separates).
    let away = if dist > 1e-9 { d / dist } else { Vector3::z() };
    // Only an approach counts: a teammate flying away may turn round.
    let approach = m.velocity_enu_mps.dot(&away).max(0.0);
    let known_gap = dist - l.min_separation_m - MARGIN_M;
    let (known, rel_mps) = share(known_gap, approach, m.cooperative, brake);
    let (known_sigma, _) = share(known_gap - m.sigma_m, approach, m.cooperative, brake);
    let (budget, _) = share(known_gap - m.sigma_m - m.unknown_m, approach, m.cooperative, brake);
    let budget_m = if budget >= 0.0 { budget } else { known.min(0.0) };
    let c_max_mps = if budget_m >= 0.0 {
        max_closing_mps(budget_m, brake)
    } else {
        -(AWAY_GAIN_PER_S * -budget_m).min(l.max_horizontal_speed_mps)
    };
    Bound {
        away,
        budget_m,
        c_max_mps,
        rel_mps,
        cooperative: m.cooperative,
        known_sigma_m: known_sigma,
        silent: m.silent,
    }
}

/// How far the reference `p` may lead the vehicle toward the teammate, given the reference's
/// relative closing speed `closing`.
fn lead_max_m(l: &Limits, b: &Bound, own_v: &Vector3<f64>, closing: f64) -> f64 {
    let own_closing = -own_v.dot(&b.away) + b.rel_mps;
    b.budget_m
        - stopping_m(
            closing.min(b.c_max_mps).max(own_closing),
            BRAKE_FRACTION * l.max_acceleration_mps2,
        )
}

/// The reference (`p`, `v`) bounded against each teammate in `mates`, given the vehicle's
/// measured `own_p`/`own_v`. Inputs finite; returns the bounded reference, within the speed
/// limits.
///
/// Per teammate the gap is counted from its extrapolated position, less separation,
/// [`MARGIN_M`], its position uncertainty (`sigma_m`) and how far it may have got since its
/// state (`unknown_m`). When only those last two make the gap negative (a silent teammate's
/// growing sphere, a poor fix), the reference may not close on it, but is not pushed away: a
/// sphere growing at the speed limit cannot be outrun, and fleeing it would scatter the
/// fleet. Inside separation + margin, the reference moves away at [`AWAY_GAIN_PER_S`] per
/// metre. Each pass re-applies the speed limits (the vertical one is tighter: added away
/// velocity can be cut there, review s6 m4), and a last scaling toward zero velocity (inside
/// the convex speed set) meets every closing bound the passes did not.
pub fn limit(
    l: &Limits,
    own_p: &Vector3<f64>,
    own_v: &Vector3<f64>,
    p: &Vector3<f64>,
    v: &Vector3<f64>,
    mates: &[MateView],
) -> (Vector3<f64>, Vector3<f64>) {
    let bounds: Vec<Bound> = mates.iter().flat_map(|m| bounds(l, own_p, m)).collect();
    let (mut p, mut v) = (*p, l.clamp_velocity(v));
    for _ in 0..ROUNDS {
        let mut changed = false;
        for b in &bounds {
            // Closing speeds relative to the teammate (its approach added when it does not
            // brake for its own share).
            let closing = -v.dot(&b.away) + b.rel_mps;
            if closing > b.c_max_mps + 1e-12 {
                let cut = closing - b.c_max_mps;
                // Liveness (review s6 m6): against a teammate running this same rule, part of
                // what the bound takes off the closing goes to the right of the line to it
                // (seen from this MAV), so that two MAVs stopped face to face pass each other
                // instead of waiting for good; tangential, so it does not close on it. Not
                // against an unfiltered one: which side it passes is its own.
                let right = Vector3::new(-b.away.y, b.away.x, 0.0);
                let right = if b.cooperative && right.norm() > 1e-9 {
                    right.normalize()
                } else {
                    Vector3::zeros()
                };
                v = l.clamp_velocity(&(v + b.away * cut + right * (TIE_BREAK_FRACTION * cut)));
                changed = true;
            }
            let lead_max = lead_max_m(l, b, own_v, closing);
            let lead = -(p - own_p).dot(&b.away);
            if lead > lead_max + 1e-12 {
                p += b.away * (lead - lead_max);
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    // Whatever closing the speed clamp left: scale it away (no closing beyond the bound, or at
    // all where the bound asks to move away and the limits do not allow it).
    let mut scale: f64 = 1.0;
    for b in &bounds {
        let own_closing = -v.dot(&b.away);
        let allowed = b.c_max_mps.max(0.0) - b.rel_mps;
        if own_closing > 1e-12 && own_closing > allowed && allowed >= 0.0 {
            scale = scale.min(allowed / own_closing);
        }
    }
    (p, v * scale)
}

/// The reference pulled back along what the fence and the altitude band leave of each
/// teammate's away direction (their outward `normals` at `p` removed), where a clamp undid the
/// lead bound of [`limit`] (review s6 m3: a pull-back out of the fence or below the floor was
/// clamped straight back toward the teammate).
pub fn slide_back(
    l: &Limits,
    own_p: &Vector3<f64>,
    own_v: &Vector3<f64>,
    p: &Vector3<f64>,
    v: &Vector3<f64>,
    mates: &[MateView],
    normals: &[Vector3<f64>],
) -> Vector3<f64> {
    let mut p = *p;
    for b in mates.iter().flat_map(|m| bounds(l, own_p, m)) {
        let closing = -v.dot(&b.away) + b.rel_mps;
        let excess = -(p - own_p).dot(&b.away) - lead_max_m(l, &b, own_v, closing);
        if excess <= 1e-9 {
            continue;
        }
        let mut dir = b.away;
        for n in normals {
            let out = dir.dot(n);
            if out > 0.0 {
                dir -= n * out;
            }
        }
        // Only where the fence leaves a real part of the direction: sliding nearly at right
        // angles to it would throw the reference far along the fence (measured: a MAV pinned
        // at the fence then met an intruder at 1.3 m instead of 3.0 m).
        let along = dir.dot(&b.away);
        if along >= SLIDE_MIN {
            p += dir * (excess / along);
        }
    }
    p
}

/// Whether the reference (`p`, `v`) keeps every teammate's bound: no closing beyond it
/// (beyond zero where it asks to move away faster than the limits allow) and no lead past it.
/// For the caller's check after its own clamps (fence, altitude, speed), which can undo
/// [`limit`] (review s6 m3/m4).
pub fn holds(
    l: &Limits,
    own_p: &Vector3<f64>,
    own_v: &Vector3<f64>,
    p: &Vector3<f64>,
    v: &Vector3<f64>,
    mates: &[MateView],
) -> bool {
    mates.iter().flat_map(|m| bounds(l, own_p, m)).all(|b| {
        let closing = -v.dot(&b.away) + b.rel_mps;
        let lead = -(p - own_p).dot(&b.away);
        closing <= b.c_max_mps.max(0.0) + 1e-6 && lead <= lead_max_m(l, &b, own_v, closing) + 1e-6
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Review s8 P2: a live unfiltered teammate 5 m away (known gap 1.5 m) with a poor fix
    /// (σ 2.5 m: the gap less σ is negative), flying at this hovering MAV at 2 m/s. Its
    /// approach is measured: the whole bound holds and the reference must move away at least
    /// at that speed. (With the split applied to live teammates, the approach was counted only
    /// against the known gap, dropping σ: the reference stayed put.)
    #[test]
    fn a_live_intruder_with_a_poor_fix_keeps_its_sigma_margin() {
        let l = Limits::for_unit_tests();
        let own = Vector3::new(0.0, 0.0, 8.0);
        let mate = MateView {
            position_enu_m: Vector3::new(-5.0, 0.0, 8.0),
            velocity_enu_mps: Vector3::new(2.0, 0.0, 0.0),
            sigma_m: 2.5,
            unknown_m: 0.0,
            cooperative: false,
            silent: false,
        };
        let (_, v) = limit(&l, &own, &Vector3::zeros(), &own, &Vector3::zeros(), &[mate]);
        assert!(v.x >= 2.0 - 1e-6, "must move away at the intruder's speed, got {v:?}");
        // The same teammate silent: its velocity is a stale report; the reference may not close
        // on it but its approach counts against the known gap less σ — here negative, so the
        // whole bound again: away at the reported approach.
        let silent = MateView { silent: true, ..mate };
        let (_, v) = limit(&l, &own, &Vector3::zeros(), &own, &Vector3::zeros(), &[silent]);
        assert!(v.x >= 2.0 - 1e-6, "silent, σ inside the gap: {v:?}");
        // Silent with a good fix and a phantom sphere (unknown_m) over the gap: the split
        // applies, and the stale approach (2 m/s) is counted against the 1.5 m known gap only,
        // which allows standing still.
        let phantom = MateView {
            sigma_m: 0.0,
            unknown_m: 4.0,
            ..silent
        };
        let (_, v) = limit(&l, &own, &Vector3::zeros(), &own, &Vector3::zeros(), &[phantom]);
        assert!(
            v.x < 2.0 - 1e-6,
            "a phantom sphere must not drive the MAV away at the stale speed: {v:?}"
        );
        assert!(v.x >= -1e-9, "nor may it close on it: {v:?}");
    }
}
