//! The formation MPC's tunables. Defaults are the reference's numbers (Tallamraju et al.,
//! RA-L 2019, and its code); see docs/formation.md for where we depart from them.

use serde::Deserialize;

use crate::safety::{Fence, Limits};

/// The box every planned position must stay in (fleet ENU, metres). The reference's
/// autopilot geofence: ±30 m north/east, 2–20 m altitude.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FlightArea {
    pub east_min_m: f64,
    pub east_max_m: f64,
    pub north_min_m: f64,
    pub north_max_m: f64,
    pub up_min_m: f64,
    pub up_max_m: f64,
}

impl Default for FlightArea {
    fn default() -> Self {
        FlightArea {
            east_min_m: -30.0,
            east_max_m: 30.0,
            north_min_m: -30.0,
            north_max_m: 30.0,
            up_min_m: 2.0,
            up_max_m: 20.0,
        }
    }
}

impl FlightArea {
    /// (min, max) of ENU axis `axis` (0 = east, 1 = north, 2 = up).
    pub fn bounds_m(&self, axis: usize) -> (f64, f64) {
        match axis {
            0 => (self.east_min_m, self.east_max_m),
            1 => (self.north_min_m, self.north_max_m),
            _ => (self.up_min_m, self.up_max_m),
        }
    }

    pub fn contains(&self, p_enu_m: &[f64; 3]) -> bool {
        (0..3).all(|a| {
            let (lo, hi) = self.bounds_m(a);
            p_enu_m[a] >= lo && p_enu_m[a] <= hi
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FormationMpcParams {
    /// Model and control step.
    pub dt_s: f64,
    /// Number of steps planned (16 × 0.1 s = 1.6 s).
    pub horizon_steps: usize,
    /// Weight on ‖a − f‖² per step (the reference's input "energy" weight).
    pub energy_weight: f64,
    /// Weight on the terminal position and velocity error toward the goal state.
    pub terminal_weight: f64,
    /// Horizontal distance of the slot from the person.
    pub radius_m: f64,
    /// Height of the slot above the person.
    pub altitude_above_person_m: f64,
    /// Exact L1 penalty per metre (per step) on the soft position-type constraints (flight
    /// area, person keep-out). Large enough that a plan violates them only when no plan within
    /// the hard input/velocity limits can keep them; never infeasible.
    pub soft_constraint_weight: f64,
    /// Bound on the horizontal speed (a true norm, not the reference's per-axis box).
    pub max_horizontal_speed_mps: f64,
    pub max_vertical_speed_mps: f64,
    /// Bound on the horizontal acceleration norm. With the vertical bound it must fit the
    /// safety layer's 3-D acceleration limit (hypot ≤ `limits.max_acceleration_mps2`), or the
    /// vehicle could not fly the plan.
    pub max_horizontal_accel_mps2: f64,
    pub max_vertical_accel_mps2: f64,
    /// Potential-field gain (cotangent fields).
    pub force_gain: f64,
    /// Every single field is clamped to this magnitude.
    pub force_clamp_mps2: f64,
    /// Teammate field: full strength below this distance...
    pub neighbour_min_m: f64,
    /// ...zero beyond this one (both before dilation).
    pub neighbour_max_m: f64,
    /// Horizontal keep-out radius around the person (field + hard half-plane constraint).
    pub person_keepout_m: f64,
    /// Teammate trajectories older than this are ignored (the safety layer still separates).
    pub teammate_stale_s: f64,
    pub flight_area: FlightArea,
}

/// How far beyond the teammate field's reach (`neighbour_max_m`) neighbouring slots lie: the
/// field is dilated by the self σ and by the teammates' plan age × 5 m/s (≈ 0.5 m at 10 Hz).
pub const SLOT_MARGIN_M: f64 = 1.0;

impl FormationMpcParams {
    /// The circle's radius for a formation of `n` MAVs: `radius_m`, or larger so that
    /// neighbouring slots (chord 2r·sin(π/N)) are at least `neighbour_max_m` + [`SLOT_MARGIN_M`]
    /// apart. On a fixed 8 m circle 8 MAVs sit 6.1 m apart, inside each other's repulsion:
    /// pushed off the circle (|d − r| 1.9 m median) and, with the vehicles' lag, within 0.37 m
    /// of each other (docs/formation.md).
    pub fn formation_radius_m(&self, n: usize) -> f64 {
        if n < 2 {
            return self.radius_m;
        }
        let chord_m = self.neighbour_max_m + SLOT_MARGIN_M;
        self.radius_m
            .max(chord_m / (2.0 * (std::f64::consts::PI / n as f64).sin()))
    }
}

impl Default for FormationMpcParams {
    fn default() -> Self {
        FormationMpcParams {
            dt_s: 0.1,
            horizon_steps: 16,
            energy_weight: 10.0,
            terminal_weight: 100.0,
            soft_constraint_weight: 1000.0,
            radius_m: 8.0,
            altitude_above_person_m: 8.0,
            max_horizontal_speed_mps: 5.0,
            max_vertical_speed_mps: 0.5,
            // The reference's 5 and 11 m/s² exceed the safety layer's 3 m/s² (hypot 2.92).
            max_horizontal_accel_mps2: 2.5,
            max_vertical_accel_mps2: 1.5,
            force_gain: 50.0,
            force_clamp_mps2: 12.0,
            neighbour_min_m: 1.5,
            neighbour_max_m: 7.0,
            person_keepout_m: 7.0,
            teammate_stale_s: 2.0,
            flight_area: FlightArea::default(),
        }
    }
}

/// Which field of [`FormationMpcParams`] is wrong, and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("formation MPC parameter `{field}` = {value} must be finite and > 0")]
    NotPositive { field: &'static str, value: f64 },
    #[error("formation MPC parameter `horizon_steps` = {0} must be in 1..=200")]
    Horizon(usize),
    #[error("formation MPC parameter `{field}`: minimum {min} must be below maximum {max}")]
    EmptyRange { field: &'static str, min: f64, max: f64 },
    #[error(
        "formation MPC parameter `person_keepout_m` = {keepout} must be finite, >= 0 and below `radius_m` = {radius}"
    )]
    KeepoutInsideSlot { keepout: f64, radius: f64 },
    #[error(
        "formation MPC parameter `{field}` = {value} is beyond the safety layer's `{limit_field}` = {limit}: the vehicle could not fly the plan"
    )]
    ExceedsSafety {
        field: &'static str,
        value: f64,
        limit_field: &'static str,
        limit: f64,
    },
}

impl FormationMpcParams {
    pub fn validate(&self) -> Result<(), ParamError> {
        let positive: [(&'static str, f64); 14] = [
            ("dt_s", self.dt_s),
            ("soft_constraint_weight", self.soft_constraint_weight),
            ("energy_weight", self.energy_weight),
            ("terminal_weight", self.terminal_weight),
            ("radius_m", self.radius_m),
            ("altitude_above_person_m", self.altitude_above_person_m),
            ("max_horizontal_speed_mps", self.max_horizontal_speed_mps),
            ("max_vertical_speed_mps", self.max_vertical_speed_mps),
            ("max_horizontal_accel_mps2", self.max_horizontal_accel_mps2),
            ("max_vertical_accel_mps2", self.max_vertical_accel_mps2),
            ("force_gain", self.force_gain),
            ("force_clamp_mps2", self.force_clamp_mps2),
            ("neighbour_max_m", self.neighbour_max_m),
            ("teammate_stale_s", self.teammate_stale_s),
        ];
        for (field, value) in positive {
            // `!(v > 0)` also rejects NaN.
            if !(value.is_finite() && value > 0.0) {
                return Err(ParamError::NotPositive { field, value });
            }
        }
        if self.horizon_steps == 0 || self.horizon_steps > 200 {
            return Err(ParamError::Horizon(self.horizon_steps));
        }
        if !(self.neighbour_min_m.is_finite()
            && self.neighbour_min_m >= 0.0
            && self.neighbour_min_m < self.neighbour_max_m)
        {
            return Err(ParamError::EmptyRange {
                field: "neighbour_min_m",
                min: self.neighbour_min_m,
                max: self.neighbour_max_m,
            });
        }
        // A slot inside the keep-out could never be reached: the QP would fight itself.
        if !(self.person_keepout_m.is_finite() && self.person_keepout_m >= 0.0 && self.person_keepout_m < self.radius_m)
        {
            return Err(ParamError::KeepoutInsideSlot {
                keepout: self.person_keepout_m,
                radius: self.radius_m,
            });
        }
        let a = &self.flight_area;
        for (field, min, max) in [
            ("flight_area.east", a.east_min_m, a.east_max_m),
            ("flight_area.north", a.north_min_m, a.north_max_m),
            ("flight_area.up", a.up_min_m, a.up_max_m),
        ] {
            if !(min.is_finite() && max.is_finite() && min < max) {
                return Err(ParamError::EmptyRange { field, min, max });
            }
        }
        Ok(())
    }
}

impl FormationMpcParams {
    /// The MPC's limits against the safety layer's (which every setpoint passes last): a plan
    /// faster, harder or outside what the safety layer allows would be cut by it, and the
    /// vehicle would not fly what was planned. The acceleration bounds are checked as the 3-D
    /// norm the safety layer limits.
    pub fn check_within_safety(&self, limits: &Limits) -> Result<(), ParamError> {
        let exceeds = |field, value: f64, limit_field, limit: f64| {
            if value > limit {
                Err(ParamError::ExceedsSafety {
                    field,
                    value,
                    limit_field,
                    limit,
                })
            } else {
                Ok(())
            }
        };
        exceeds(
            "max_horizontal_speed_mps",
            self.max_horizontal_speed_mps,
            "limits.max_horizontal_speed_mps",
            limits.max_horizontal_speed_mps,
        )?;
        exceeds(
            "max_vertical_speed_mps",
            self.max_vertical_speed_mps,
            "limits.max_vertical_speed_mps",
            limits.max_vertical_speed_mps,
        )?;
        exceeds(
            "max_horizontal_accel_mps2",
            self.max_horizontal_accel_mps2.hypot(self.max_vertical_accel_mps2),
            "limits.max_acceleration_mps2",
            limits.max_acceleration_mps2,
        )?;
        let below = |field, value: f64, limit_field, limit: f64| {
            if value < limit {
                Err(ParamError::ExceedsSafety {
                    field,
                    value,
                    limit_field,
                    limit,
                })
            } else {
                Ok(())
            }
        };
        let a = &self.flight_area;
        exceeds(
            "flight_area.up_max_m",
            a.up_max_m,
            "limits.max_altitude_m",
            limits.max_altitude_m,
        )?;
        below(
            "flight_area.up_min_m",
            a.up_min_m,
            "limits.min_altitude_m",
            limits.min_altitude_m,
        )?;
        match limits.fence {
            Fence::Cylinder { radius_m } => {
                // The box's farthest corner from the origin must lie in the cylinder.
                let e = a.east_min_m.abs().max(a.east_max_m.abs());
                let n = a.north_min_m.abs().max(a.north_max_m.abs());
                exceeds(
                    "flight_area (farthest corner)",
                    e.hypot(n),
                    "limits.geofence.radius_m",
                    radius_m,
                )
            }
            Fence::Box {
                east_min_m,
                east_max_m,
                north_min_m,
                north_max_m,
            } => {
                exceeds(
                    "flight_area.east_max_m",
                    a.east_max_m,
                    "limits.geofence.east_max_m",
                    east_max_m,
                )?;
                exceeds(
                    "flight_area.north_max_m",
                    a.north_max_m,
                    "limits.geofence.north_max_m",
                    north_max_m,
                )?;
                below(
                    "flight_area.east_min_m",
                    a.east_min_m,
                    "limits.geofence.east_min_m",
                    east_min_m,
                )?;
                below(
                    "flight_area.north_min_m",
                    a.north_min_m,
                    "limits.geofence.north_min_m",
                    north_min_m,
                )
            }
        }
    }
}
