//! Geofence and kinematic limits.

use nalgebra::{Vector2, Vector3};

use crate::config::{GeofenceConfig, LimitsConfig};

/// Horizontal fence about the fleet origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fence {
    Box {
        east_min_m: f64,
        east_max_m: f64,
        north_min_m: f64,
        north_max_m: f64,
    },
    Cylinder {
        radius_m: f64,
    },
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    pub fence: Fence,
    pub min_altitude_m: f64,
    pub max_altitude_m: f64,
    pub max_horizontal_speed_mps: f64,
    pub max_vertical_speed_mps: f64,
    pub max_acceleration_mps2: f64,
    pub min_separation_m: f64,
    pub teammate_stale_s: f64,
    pub plan_stale_s: f64,
    /// The fastest a teammate may fly, any direction, m/s: silent or unfiltered it flies on
    /// its autopilot's limits, not ours (review s7 m6).
    pub teammate_max_speed_mps: f64,
}

impl Limits {
    /// The unit tests' limits: a 40 m cylinder, 2–20 m, 5 / 1 m/s, 3 m/s², 3 m apart, 0.5 s;
    /// teammates up to 13 m/s.
    #[cfg(test)]
    pub(crate) fn for_unit_tests() -> Self {
        Limits {
            fence: Fence::Cylinder { radius_m: 40.0 },
            min_altitude_m: 2.0,
            max_altitude_m: 20.0,
            max_horizontal_speed_mps: 5.0,
            max_vertical_speed_mps: 1.0,
            max_acceleration_mps2: 3.0,
            min_separation_m: 3.0,
            teammate_stale_s: 0.5,
            plan_stale_s: 1.0,
            teammate_max_speed_mps: 13.0,
        }
    }

    pub fn from_config(c: &LimitsConfig) -> Self {
        let fence = match c.geofence {
            GeofenceConfig::Box {
                east_min_m,
                east_max_m,
                north_min_m,
                north_max_m,
            } => Fence::Box {
                east_min_m,
                east_max_m,
                north_min_m,
                north_max_m,
            },
            GeofenceConfig::Cylinder { radius_m } => Fence::Cylinder { radius_m },
        };
        Limits {
            fence,
            min_altitude_m: c.min_altitude_m,
            max_altitude_m: c.max_altitude_m,
            max_horizontal_speed_mps: c.max_horizontal_speed_mps,
            max_vertical_speed_mps: c.max_vertical_speed_mps,
            max_acceleration_mps2: c.max_acceleration_mps2,
            min_separation_m: c.min_separation_m,
            teammate_stale_s: c.teammate_stale_s,
            plan_stale_s: c.plan_stale_s,
            teammate_max_speed_mps: c.teammate_max_speed_mps,
        }
    }

    /// Whether a point lies inside the fence and the altitude band (closed set).
    pub fn contains(&self, p_enu_m: &[f64; 3]) -> bool {
        let tol = 1e-9;
        let inside_h = match self.fence {
            Fence::Box {
                east_min_m,
                east_max_m,
                north_min_m,
                north_max_m,
            } => {
                p_enu_m[0] >= east_min_m - tol
                    && p_enu_m[0] <= east_max_m + tol
                    && p_enu_m[1] >= north_min_m - tol
                    && p_enu_m[1] <= north_max_m + tol
            }
            Fence::Cylinder { radius_m } => Vector2::new(p_enu_m[0], p_enu_m[1]).norm() <= radius_m + tol,
        };
        inside_h && p_enu_m[2] >= self.min_altitude_m - tol && p_enu_m[2] <= self.max_altitude_m + tol
    }

    /// The nearest point inside the fence and altitude band (Euclidean projection; both sets
    /// are convex and separable horizontal/vertical, so projecting each part is exact).
    pub fn clamp_position(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let (e, n) = match self.fence {
            Fence::Box {
                east_min_m,
                east_max_m,
                north_min_m,
                north_max_m,
            } => (p.x.clamp(east_min_m, east_max_m), p.y.clamp(north_min_m, north_max_m)),
            Fence::Cylinder { radius_m } => {
                let h = Vector2::new(p.x, p.y);
                let r = h.norm();
                // Shrink by a hair so the result passes `contains` despite rounding.
                let rr = radius_m * (1.0 - 1e-12);
                if r > rr {
                    (p.x * rr / r, p.y * rr / r)
                } else {
                    (p.x, p.y)
                }
            }
        };
        Vector3::new(e, n, p.z.clamp(self.min_altitude_m, self.max_altitude_m))
    }

    /// Clamp a velocity to the horizontal (norm) and vertical (absolute) speed limits.
    pub fn clamp_velocity(&self, v: &Vector3<f64>) -> Vector3<f64> {
        let h = Vector2::new(v.x, v.y);
        let hn = h.norm();
        let hmax = self.max_horizontal_speed_mps;
        let scale = if hn > hmax { hmax / hn } else { 1.0 };
        Vector3::new(
            v.x * scale,
            v.y * scale,
            v.z.clamp(-self.max_vertical_speed_mps, self.max_vertical_speed_mps),
        )
    }

    /// Whether a velocity respects the speed limits (small tolerance for rounding).
    pub fn velocity_ok(&self, v: &[f64; 3]) -> bool {
        let tol = 1e-9;
        Vector2::new(v[0], v[1]).norm() <= self.max_horizontal_speed_mps + tol
            && v[2].abs() <= self.max_vertical_speed_mps + tol
    }

    /// Outward unit normal of the fence where `p` touches it (horizontal parts only), for
    /// removing velocity that would push through a clamped boundary.
    pub(crate) fn outward_normals(&self, p: &Vector3<f64>) -> Vec<Vector3<f64>> {
        let eps = 1e-6;
        let mut out = Vec::new();
        match self.fence {
            Fence::Box {
                east_min_m,
                east_max_m,
                north_min_m,
                north_max_m,
            } => {
                if p.x <= east_min_m + eps {
                    out.push(-Vector3::x());
                }
                if p.x >= east_max_m - eps {
                    out.push(Vector3::x());
                }
                if p.y <= north_min_m + eps {
                    out.push(-Vector3::y());
                }
                if p.y >= north_max_m - eps {
                    out.push(Vector3::y());
                }
            }
            Fence::Cylinder { radius_m } => {
                let h = Vector2::new(p.x, p.y);
                if h.norm() >= radius_m - eps && h.norm() > 0.0 {
                    let u = h.normalize();
                    out.push(Vector3::new(u.x, u.y, 0.0));
                }
            }
        }
        if p.z <= self.min_altitude_m + eps {
            out.push(-Vector3::z());
        }
        if p.z >= self.max_altitude_m - eps {
            out.push(Vector3::z());
        }
        out
    }
}
