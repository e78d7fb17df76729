//! The formation MPC's tunables. Defaults are the reference's numbers (Tallamraju et al.,
//! RA-L 2019, and its code); see docs/formation.md for where we depart from them.

use serde::Deserialize;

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
    /// Number of steps planned (15 × 0.1 s ≈ 1.5 s).
    pub horizon_steps: usize,
    /// Weight on ‖a − f‖² per step (the reference's input "energy" weight).
    pub energy_weight: f64,
    /// Weight on the terminal position and velocity error toward the goal state.
    pub terminal_weight: f64,
    /// Horizontal distance of the slot from the person.
    pub radius_m: f64,
    /// Height of the slot above the person.
    pub altitude_above_person_m: f64,
    /// Bound on the horizontal speed (a true norm, not the reference's per-axis box).
    pub max_horizontal_speed_mps: f64,
    pub max_vertical_speed_mps: f64,
    /// Bound on the horizontal acceleration norm.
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

impl Default for FormationMpcParams {
    fn default() -> Self {
        FormationMpcParams {
            dt_s: 0.1,
            horizon_steps: 15,
            energy_weight: 10.0,
            terminal_weight: 100.0,
            radius_m: 8.0,
            altitude_above_person_m: 8.0,
            max_horizontal_speed_mps: 5.0,
            max_vertical_speed_mps: 0.5,
            max_horizontal_accel_mps2: 5.0,
            max_vertical_accel_mps2: 11.0,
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
}

impl FormationMpcParams {
    pub fn validate(&self) -> Result<(), ParamError> {
        let positive: [(&'static str, f64); 13] = [
            ("dt_s", self.dt_s),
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
