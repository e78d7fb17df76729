//! Potential-field "external forces" along the horizon (the reference's way of keeping the QP
//! convex): each non-convex wish becomes a precomputed acceleration per step, which the QP
//! follows unless it costs too much. Cotangent fields: zero at the outer threshold, growing
//! like cot toward the inner one, every field clamped (gain 50, clamp 12 m/s² by default).
//!
//! Fields: teammate repulsion (3-D distance to each teammate's planned position at the same
//! step, thresholds dilated by this MAV's self-localisation uncertainty and by the teammate's
//! comms outage × max speed, since it may be anywhere it could have flown since) and the person
//! keep-out (horizontal). Even angular spacing, a field in the reference, is done in the goal
//! instead ([`super::goal::spaced_bearing_rad`]; why in docs/formation.md).

use std::f64::consts::FRAC_PI_2;

use super::params::FormationMpcParams;

/// A teammate's planned positions, already aligned to this MAV's horizon (`positions_enu_m[k]`
/// is where it plans to be at step k from now).
#[derive(Debug, Clone, PartialEq)]
pub struct TeammatePath {
    pub mav: u16,
    pub positions_enu_m: Vec<[f64; 3]>,
    /// How long ago that plan was made (seconds): its uncertainty grows with it.
    pub outage_s: f64,
}

pub struct ForceInputs<'a> {
    pub params: &'a FormationMpcParams,
    pub own_mav: u16,
    /// This MAV's predicted positions at steps 0..H (step 0 = now).
    pub own_positions_enu_m: &'a [[f64; 3]],
    /// The person's predicted positions at steps 0..H.
    pub person_positions_enu_m: &'a [[f64; 3]],
    pub teammates: &'a [TeammatePath],
    /// 1-σ self-localisation uncertainty (metres), dilating every threshold.
    pub self_uncertainty_m: f64,
}

/// The cotangent field: 0 at and beyond `outer`, `clamp` at and below `inner`,
/// `gain · cot(π/2 · (d − inner)/(outer − inner))` (clamped) in between.
pub fn cot_field(d: f64, inner: f64, outer: f64, gain: f64, clamp: f64) -> f64 {
    // NaN distances give no force (the inputs were checked before).
    if d.is_nan() || d >= outer {
        return 0.0;
    }
    if d <= inner {
        return clamp;
    }
    let x = FRAC_PI_2 * (d - inner) / (outer - inner);
    (gain / x.tan()).min(clamp)
}

fn clamp_norm(v: [f64; 3], max: f64) -> [f64; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if n > max { v.map(|x| x * max / n) } else { v }
}

/// One acceleration (m/s², fleet ENU) per horizon step, `H = own_positions_enu_m.len()`.
/// Positions missing at the end of a teammate's path hold its last point.
pub fn external_forces(inp: &ForceInputs) -> Vec<[f64; 3]> {
    let p = inp.params;
    let dilation_self = inp.self_uncertainty_m.max(0.0);
    inp.own_positions_enu_m
        .iter()
        .enumerate()
        .map(|(k, me)| {
            let person = inp.person_positions_enu_m[k.min(inp.person_positions_enu_m.len() - 1)];
            let mut f = [0.0; 3];
            // Person keep-out: horizontal, outward.
            let (de, dn) = (me[0] - person[0], me[1] - person[1]);
            let dh = de.hypot(dn);
            let keepout = p.person_keepout_m + dilation_self;
            let m = cot_field(dh, 0.0, keepout, p.force_gain, p.force_clamp_mps2);
            if m > 0.0 && dh > 1e-6 {
                f[0] += m * de / dh;
                f[1] += m * dn / dh;
            }
            for t in inp.teammates {
                let Some(other) = t.positions_enu_m.get(k).or(t.positions_enu_m.last()) else {
                    continue;
                };
                // Teammate repulsion along the line between the two MAVs.
                let d = [0, 1, 2].map(|a| me[a] - other[a]);
                let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                let dil = dilation_self + t.outage_s.max(0.0) * p.max_horizontal_speed_mps;
                let m = cot_field(
                    dist,
                    p.neighbour_min_m + dil,
                    p.neighbour_max_m + dil,
                    p.force_gain,
                    p.force_clamp_mps2,
                );
                if m > 0.0 {
                    // Coincident points: break the tie by id so that the two push apart.
                    let dir = if dist > 1e-6 {
                        d.map(|x| x / dist)
                    } else if inp.own_mav < t.mav {
                        [1.0, 0.0, 0.0]
                    } else {
                        [-1.0, 0.0, 0.0]
                    };
                    f = [0, 1, 2].map(|a| f[a] + m * dir[a]);
                }
            }
            clamp_norm(f, p.force_clamp_mps2)
        })
        .collect()
}
