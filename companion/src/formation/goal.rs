//! The formation slot of one MAV: at `radius_m` from the person along this MAV's current
//! bearing, `altitude_above_person_m` above the person, moving with the person's velocity
//! (the reference's goal), with the bearing nudged toward even angular spacing 2π/N.
//!
//! Spacing is a consensus on bearings, not pre-assigned angles: each MAV aims at the middle of
//! the arc between its two angular neighbours (for N = 2: opposite its teammate), so MAVs
//! spread from wherever they are. On a ring this iteration converges to even spacing. The
//! reference used a saturated cotangent field for this instead; with its gain (50, clamped at
//! 12) that field is a constant push that stalls a MAV between two neighbours and overshoots
//! (measured: gaps 129°/133°/98° at 42 s, still swinging), see docs/formation.md.

use std::f64::consts::{PI, TAU};

/// The goal state over the horizon (fleet ENU).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FormationGoal {
    /// Slot position now.
    pub position_enu_m: [f64; 3],
    /// The slot moves with the person (horizontal and vertical).
    pub velocity_enu_mps: [f64; 3],
    /// Bearing of the slot about the person, ENU math angle (0 = east, counter-clockwise).
    pub bearing_rad: f64,
}

impl FormationGoal {
    /// Where the slot is `t_s` seconds from now.
    pub fn position_at(&self, t_s: f64) -> [f64; 3] {
        [0, 1, 2].map(|a| self.position_enu_m[a] + self.velocity_enu_mps[a] * t_s)
    }
}

/// Horizontal bearing of `point` about `centre` (ENU math angle, radians); `None` when the two
/// are horizontally (almost) the same point and the bearing is meaningless.
pub fn bearing_rad(centre_enu_m: &[f64; 3], point_enu_m: &[f64; 3]) -> Option<f64> {
    let de = point_enu_m[0] - centre_enu_m[0];
    let dn = point_enu_m[1] - centre_enu_m[1];
    if de.hypot(dn) < 0.05 { None } else { Some(dn.atan2(de)) }
}

/// `a − b` wrapped into (−π, π].
pub fn wrap_angle_rad(x: f64) -> f64 {
    let mut y = (x + PI).rem_euclid(TAU) - PI;
    if y <= -PI {
        y += TAU;
    }
    y
}

/// The even angular spacing of a formation of `n` MAVs (2π/N); `None` for one MAV, which has
/// nobody to spread from.
pub fn even_spacing_rad(n: usize) -> Option<f64> {
    (n >= 2).then(|| TAU / n as f64)
}

/// The bearing this MAV should aim at: the middle of the arc between its angular neighbours
/// (teammates' bearings about the person, `(mav id, bearing)`), at most `max_step_rad` away
/// from its own bearing so that the slot stays within reach of the horizon. One MAV keeps its
/// bearing. Teammates at exactly the same bearing are ordered by id so that the two split.
pub fn spaced_bearing_rad(own_bearing_rad: f64, own_mav: u16, teammates: &[(u16, f64)], max_step_rad: f64) -> f64 {
    if teammates.is_empty() {
        return own_bearing_rad;
    }
    // Counter-clockwise offsets of the teammates from this MAV, in (0, 2π).
    let rel = teammates.iter().map(|&(id, b)| {
        let r = (b - own_bearing_rad).rem_euclid(TAU);
        if !(1e-9..=TAU - 1e-9).contains(&r) {
            if id > own_mav { 1e-9 } else { TAU - 1e-9 }
        } else {
            r
        }
    });
    let (ahead, behind) = rel.fold((TAU, 0.0f64), |(lo, hi), r| (lo.min(r), hi.max(r)));
    // Middle of [behind − 2π, ahead], relative to own bearing.
    let offset = 0.5 * (ahead + behind) - PI;
    own_bearing_rad + offset.clamp(-max_step_rad, max_step_rad)
}

/// The slot on `bearing_rad` around a person at `person_enu_m` moving at
/// `person_velocity_enu_mps`.
pub fn formation_goal(
    person_enu_m: &[f64; 3],
    person_velocity_enu_mps: &[f64; 3],
    bearing: f64,
    radius_m: f64,
    altitude_above_person_m: f64,
) -> FormationGoal {
    FormationGoal {
        position_enu_m: [
            person_enu_m[0] + radius_m * bearing.cos(),
            person_enu_m[1] + radius_m * bearing.sin(),
            person_enu_m[2] + altitude_above_person_m,
        ],
        velocity_enu_mps: *person_velocity_enu_mps,
        bearing_rad: bearing,
    }
}
