//! The after-the-flight 3D view's camera: an orbit about a target point in the fleet ENU
//! frame (drag to orbit, wheel to zoom) and the perspective projection to screen points.
//! Pure math, no egui.

use nalgebra::Vector3;

/// Elevation stays inside ±this: at ±90° the view direction would be parallel to up.
pub const MAX_PITCH_RAD: f64 = 1.5;
pub const MIN_DISTANCE_M: f64 = 0.5;
pub const MAX_DISTANCE_M: f64 = 2000.0;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbitCamera {
    /// The point looked at (ENU metres).
    pub target_enu_m: Vector3<f64>,
    /// Azimuth of the eye around the target, from east towards north.
    pub yaw_rad: f64,
    /// Elevation of the eye above the target's horizontal plane.
    pub pitch_rad: f64,
    pub distance_m: f64,
    /// Vertical field of view.
    pub fov_y_rad: f64,
}

impl Default for OrbitCamera {
    fn default() -> Self {
        OrbitCamera {
            target_enu_m: Vector3::zeros(),
            yaw_rad: -std::f64::consts::FRAC_PI_2, // from the south, looking north
            pitch_rad: 0.5,
            distance_m: 30.0,
            fov_y_rad: 50f64.to_radians(),
        }
    }
}

/// A screen point (pixels from the view's top-left) and its depth along the view direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projected {
    pub x_px: f64,
    pub y_px: f64,
    pub depth_m: f64,
}

impl OrbitCamera {
    pub fn eye_enu_m(&self) -> Vector3<f64> {
        let (cp, sp) = (self.pitch_rad.cos(), self.pitch_rad.sin());
        self.target_enu_m + self.distance_m * Vector3::new(cp * self.yaw_rad.cos(), cp * self.yaw_rad.sin(), sp)
    }

    /// Right, up and forward unit vectors of the view (ENU).
    fn basis(&self) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        let f = (self.target_enu_m - self.eye_enu_m()).normalize();
        let r = f.cross(&Vector3::z()).normalize();
        let u = r.cross(&f);
        (r, u, f)
    }

    /// `p` on a `width_px` × `height_px` view; `None` behind (or too close to) the eye.
    pub fn project(&self, p_enu_m: &Vector3<f64>, width_px: f64, height_px: f64) -> Option<Projected> {
        let (r, u, f) = self.basis();
        let v = p_enu_m - self.eye_enu_m();
        let depth = v.dot(&f);
        // Also refuses a NaN depth.
        if depth.is_nan() || depth <= 0.05 * MIN_DISTANCE_M {
            return None;
        }
        let focal_px = 0.5 * height_px / (0.5 * self.fov_y_rad).tan();
        Some(Projected {
            x_px: 0.5 * width_px + focal_px * v.dot(&r) / depth,
            y_px: 0.5 * height_px - focal_px * v.dot(&u) / depth,
            depth_m: depth,
        })
    }

    /// A pointer drag of (dx, dy) pixels: right turns the scene left, down tilts it up.
    pub fn orbit(&mut self, dx_px: f64, dy_px: f64) {
        const RAD_PER_PX: f64 = 0.008;
        self.yaw_rad -= dx_px * RAD_PER_PX;
        self.pitch_rad = (self.pitch_rad + dy_px * RAD_PER_PX).clamp(-MAX_PITCH_RAD, MAX_PITCH_RAD);
    }

    /// A wheel step (positive: towards the scene) scales the distance exponentially.
    pub fn zoom(&mut self, scroll_px: f64) {
        self.distance_m = (self.distance_m * (-scroll_px * 0.002).exp()).clamp(MIN_DISTANCE_M, MAX_DISTANCE_M);
    }

    /// Looks at the centre of `points` from far enough that all of them are in view.
    pub fn frame_points(&mut self, points: &[Vector3<f64>]) {
        let finite: Vec<&Vector3<f64>> = points.iter().filter(|p| p.iter().all(|c| c.is_finite())).collect();
        if finite.is_empty() {
            return;
        }
        let c = finite.iter().fold(Vector3::zeros(), |a, p| a + *p) / finite.len() as f64;
        let radius = finite.iter().map(|p| (*p - c).norm()).fold(0.0, f64::max).max(1.0);
        self.target_enu_m = c;
        self.distance_m = (1.1 * radius / (0.5 * self.fov_y_rad).sin()).clamp(MIN_DISTANCE_M, MAX_DISTANCE_M);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: f64 = 800.0;
    const H: f64 = 600.0;

    #[test]
    fn the_target_is_at_the_centre_and_right_is_right() {
        // From the south looking north (default yaw), level: east is to the right, up is up.
        let cam = OrbitCamera {
            pitch_rad: 0.0,
            ..OrbitCamera::default()
        };
        let c = cam.project(&Vector3::zeros(), W, H).unwrap();
        assert!((c.x_px - 400.0).abs() < 1e-9 && (c.y_px - 300.0).abs() < 1e-9, "{c:?}");
        assert!((c.depth_m - 30.0).abs() < 1e-9);
        let east = cam.project(&Vector3::new(1.0, 0.0, 0.0), W, H).unwrap();
        let up = cam.project(&Vector3::new(0.0, 0.0, 1.0), W, H).unwrap();
        assert!(east.x_px > 400.0 && (east.y_px - 300.0).abs() < 1e-9, "{east:?}");
        assert!(up.y_px < 300.0 && (up.x_px - 400.0).abs() < 1e-9, "{up:?}");
        // 1 m at 30 m with a 50° vertical field of view on 600 px.
        let focal = 300.0 / 25f64.to_radians().tan();
        assert!((east.x_px - 400.0 - focal / 30.0).abs() < 1e-9);
    }

    #[test]
    fn points_behind_the_eye_are_not_projected() {
        let cam = OrbitCamera::default();
        let behind = cam.eye_enu_m() + (cam.eye_enu_m() - cam.target_enu_m);
        assert_eq!(cam.project(&behind, W, H), None);
    }

    #[test]
    fn zoom_and_orbit_move_the_view_and_stay_in_bounds() {
        let mut cam = OrbitCamera::default();
        let p = Vector3::new(2.0, 0.0, 0.0);
        let before = cam.project(&p, W, H).unwrap().x_px - 400.0;
        cam.zoom(200.0);
        assert!(cam.distance_m < 30.0);
        let after = cam.project(&p, W, H).unwrap().x_px - 400.0;
        assert!(after > before, "zooming in spreads the points: {before} -> {after}");
        for _ in 0..100 {
            cam.zoom(1e4);
            cam.orbit(0.0, 1e3);
        }
        assert!(cam.distance_m >= MIN_DISTANCE_M && cam.pitch_rad <= MAX_PITCH_RAD);
        assert!(
            cam.project(&Vector3::zeros(), W, H).is_some(),
            "straight down still projects"
        );
        let yaw = cam.yaw_rad;
        cam.orbit(100.0, 0.0);
        assert!(cam.yaw_rad < yaw);
    }

    #[test]
    fn framing_puts_every_point_in_view() {
        let pts = [
            Vector3::new(10.0, 5.0, 0.0),
            Vector3::new(-12.0, 30.0, 8.0),
            Vector3::new(3.0, -4.0, 1.7),
            Vector3::new(f64::NAN, 0.0, 0.0),
        ];
        let mut cam = OrbitCamera::default();
        cam.frame_points(&pts);
        for p in &pts[..3] {
            let s = cam.project(p, W, H).unwrap();
            assert!(
                (0.0..W).contains(&s.x_px) && (0.0..H).contains(&s.y_px),
                "{p:?} -> {s:?}"
            );
        }
    }
}
