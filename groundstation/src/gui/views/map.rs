//! The top-down map in the fleet ENU frame: a metres grid (pan by dragging, zoom with the
//! wheel or pinch, double-click to fit), the geofence, each MAV with heading, trail, planned
//! trajectory and camera footprint, the person estimate with its 2σ ellipse and track, and
//! the formation circle. No tiles: nothing is fetched from anywhere.

use aircap_protocol::frames::frd_euler_from_enu;
use aircap_protocol::{Timestamp, TrackStatus};
use egui::{Color32, Pos2, Sense, Shape, Stroke, Vec2, pos2, vec2};

use super::style::{PERSON, STALE, mav_color};
use crate::gui::model::geometry::{camera_footprint_en_m, covariance_ellipse};
use crate::gui::model::{FleetModel, Geofence};

#[derive(Debug, Clone)]
pub struct MapView {
    pub center_en_m: [f64; 2],
    pub metres_per_point: f64,
    /// Once the operator pans or zooms the view stops fitting itself to the fleet.
    pub user_moved: bool,
}

impl Default for MapView {
    fn default() -> Self {
        MapView {
            center_en_m: [0.0, 0.0],
            metres_per_point: 0.12,
            user_moved: false,
        }
    }
}

/// 1, 2 or 5 × 10^k, the smallest at least `x`.
fn nice_step(x: f64) -> f64 {
    let k = 10f64.powf(x.max(1e-6).log10().floor());
    for m in [1.0, 2.0, 5.0, 10.0] {
        if m * k >= x {
            return m * k;
        }
    }
    10.0 * k
}

struct Xf {
    center: Pos2,
    c: [f64; 2],
    mpp: f64,
}

impl Xf {
    fn to_screen(&self, e: f64, n: f64) -> Pos2 {
        pos2(
            self.center.x + ((e - self.c[0]) / self.mpp) as f32,
            self.center.y - ((n - self.c[1]) / self.mpp) as f32,
        )
    }
    fn to_world(&self, p: Pos2) -> [f64; 2] {
        [
            self.c[0] + (p.x - self.center.x) as f64 * self.mpp,
            self.c[1] - (p.y - self.center.y) as f64 * self.mpp,
        ]
    }
}

impl MapView {
    fn fit(&mut self, model: &FleetModel, now: Timestamp, size: Vec2) {
        let mut pts: Vec<[f64; 2]> = model
            .mavs
            .values()
            .filter_map(|t| {
                t.state
                    .as_ref()
                    .map(|s| [s.value.position_enu_m[0], s.value.position_enu_m[1]])
            })
            .collect();
        if let Some(p) = model.person(now) {
            pts.push([p.position_enu_m[0], p.position_enu_m[1]]);
        }
        if pts.is_empty() {
            return;
        }
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        for p in &pts {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        // At least 40 m across, plus a margin, so a lone MAV is not drawn at absurd zoom.
        let span_e = (hi[0] - lo[0]).max(40.0) * 1.3;
        let span_n = (hi[1] - lo[1]).max(40.0) * 1.3;
        self.center_en_m = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
        self.metres_per_point = (span_e / size.x.max(50.0) as f64).max(span_n / size.y.max(50.0) as f64);
    }

    pub fn show(&mut self, ui: &mut egui::Ui, model: &FleetModel, now: Timestamp) {
        let (resp, painter) = ui.allocate_painter(ui.available_size(), Sense::click_and_drag());
        let rect = resp.rect;
        if resp.double_clicked() {
            self.user_moved = false;
        }
        if resp.dragged() {
            let d = resp.drag_delta();
            self.center_en_m[0] -= d.x as f64 * self.metres_per_point;
            self.center_en_m[1] += d.y as f64 * self.metres_per_point;
            self.user_moved = true;
        }
        if resp.hovered() {
            let (scroll, zoom, pointer) =
                ui.input(|i| (i.smooth_scroll_delta.y, i.zoom_delta(), i.pointer.hover_pos()));
            let factor = zoom as f64 * (-(scroll as f64) * 0.002).exp();
            if (factor - 1.0).abs() > 1e-4 {
                let xf = Xf {
                    center: rect.center(),
                    c: self.center_en_m,
                    mpp: self.metres_per_point,
                };
                let p = pointer.unwrap_or(rect.center());
                let w = xf.to_world(p);
                self.metres_per_point = (self.metres_per_point / factor).clamp(0.005, 20.0);
                self.center_en_m = [
                    w[0] - (p.x - rect.center().x) as f64 * self.metres_per_point,
                    w[1] + (p.y - rect.center().y) as f64 * self.metres_per_point,
                ];
                self.user_moved = true;
            }
        }
        if !self.user_moved {
            self.fit(model, now, rect.size());
        }
        let xf = Xf {
            center: rect.center(),
            c: self.center_en_m,
            mpp: self.metres_per_point,
        };
        let painter = painter.with_clip_rect(rect);
        // No background of its own: the window's clear colour shows through (see style::panel_frame).
        self.grid(&painter, rect, &xf);

        if let Some(g) = &model.geofence {
            let fence = Stroke::new(2.0, Color32::from_rgb(230, 60, 60));
            match *g {
                Geofence::Cylinder { radius_m } => {
                    painter.circle_stroke(xf.to_screen(0.0, 0.0), (radius_m / xf.mpp) as f32, fence);
                }
                Geofence::Box {
                    east_min_m,
                    east_max_m,
                    north_min_m,
                    north_max_m,
                } => {
                    let r = egui::Rect::from_two_pos(
                        xf.to_screen(east_min_m, north_min_m),
                        xf.to_screen(east_max_m, north_max_m),
                    );
                    painter.rect_stroke(r, 0.0, fence, egui::StrokeKind::Middle);
                }
            }
        }
        if let Some(p) = model.ground_station_enu_m {
            let s = xf.to_screen(p[0], p[1]);
            painter.rect_filled(egui::Rect::from_center_size(s, vec2(10.0, 10.0)), 1.0, Color32::WHITE);
            painter.text(
                s + vec2(8.0, 0.0),
                egui::Align2::LEFT_CENTER,
                "GCS",
                egui::FontId::proportional(12.0),
                Color32::WHITE,
            );
        }

        // Person: track, formation circle, 2σ ellipse, position.
        let person = model.person(now);
        if model.person_track.len() >= 2 {
            let pts: Vec<Pos2> = model.person_track.iter().map(|p| xf.to_screen(p[0], p[1])).collect();
            painter.add(Shape::line(pts, Stroke::new(1.5, PERSON.gamma_multiply(0.5))));
        }
        let ground_up_m = person.map(|p| p.position_enu_m[2]).unwrap_or(0.0);
        if let Some(p) = person {
            let c = xf.to_screen(p.position_enu_m[0], p.position_enu_m[1]);
            painter.circle_stroke(
                c,
                (model.formation.radius_m / xf.mpp) as f32,
                Stroke::new(1.0, Color32::from_rgb(200, 200, 120)),
            );
            let cov = [
                [p.covariance[0][0], p.covariance[0][1]],
                [p.covariance[1][0], p.covariance[1][1]],
            ];
            if let Some((a, b, ang)) = covariance_ellipse(cov, 2.0) {
                let pts: Vec<Pos2> = (0..48)
                    .map(|i| {
                        let phi = i as f64 / 48.0 * std::f64::consts::TAU;
                        let (e, n) = (
                            a * phi.cos() * ang.cos() - b * phi.sin() * ang.sin(),
                            a * phi.cos() * ang.sin() + b * phi.sin() * ang.cos(),
                        );
                        xf.to_screen(p.position_enu_m[0] + e, p.position_enu_m[1] + n)
                    })
                    .collect();
                painter.add(Shape::closed_line(pts, Stroke::new(1.5, PERSON)));
            }
            let fill = if p.status == TrackStatus::Tracking {
                PERSON
            } else {
                PERSON.gamma_multiply(0.4)
            };
            painter.circle_filled(c, 5.0, fill);
            painter.text(
                c + vec2(8.0, -8.0),
                egui::Align2::LEFT_BOTTOM,
                format!("person ({:?})", p.status),
                egui::FontId::proportional(12.0),
                PERSON,
            );
        }

        for t in model.mavs.values() {
            let Some(s) = &t.state else { continue };
            let fresh = t.state_freshness(now, &model.limits).is_fresh();
            let color = if fresh { mav_color(t.mav) } else { STALE };
            if t.trail.len() >= 2 {
                let pts: Vec<Pos2> = t.trail.iter().map(|p| xf.to_screen(p[0], p[1])).collect();
                painter.add(Shape::line(pts, Stroke::new(1.0, color.gamma_multiply(0.5))));
            }
            if let Some(plan) = &t.plan
                && plan.value.points.len() >= 2
            {
                let pts: Vec<Pos2> = plan
                    .value
                    .points
                    .iter()
                    .map(|q| xf.to_screen(q.position_enu_m[0], q.position_enu_m[1]))
                    .collect();
                painter.add(Shape::dashed_line(&pts, Stroke::new(1.5, color), 4.0, 3.0));
            }
            // Camera footprint: the pose of the newest detections, else the mount on the current attitude.
            if let Some(cal) = &t.calibration {
                let pose = match &t.detections {
                    Some(d) if now.seconds_since(d.received) <= model.limits.perception_stale_s => {
                        Some(d.value.camera_pose)
                    }
                    _ => s.value.attitude.to_rot().map(|r| {
                        cal.mount
                            .camera_pose(&nalgebra::Vector3::from(s.value.position_enu_m), &r)
                            .to_wire()
                    }),
                };
                if let Some(fp) = pose.and_then(|p| camera_footprint_en_m(&p, &cal.intrinsics, ground_up_m)) {
                    // Outline only: a camera pitched towards the horizon sees kilometres of
                    // ground, and eight translucent fills over the map were 80 % of the pixels
                    // a software renderer shades per frame (1.9 of 2.4 Mpx at 1440×900).
                    let pts: Vec<Pos2> = fp.iter().map(|q| xf.to_screen(q[0], q[1])).collect();
                    painter.add(Shape::closed_line(pts, Stroke::new(1.0, color.gamma_multiply(0.6))));
                }
            }
            let p = s.value.position_enu_m;
            let c = xf.to_screen(p[0], p[1]);
            let yaw = s
                .value
                .attitude
                .to_rot()
                .map(|r| frd_euler_from_enu(&r).2)
                .unwrap_or(0.0);
            // NED yaw: 0 = north, clockwise; on screen north is up.
            let fwd = vec2(yaw.sin() as f32, -(yaw.cos() as f32));
            let side = vec2(-fwd.y, fwd.x);
            let tri = vec![c + fwd * 12.0, c - fwd * 7.0 + side * 7.0, c - fwd * 7.0 - side * 7.0];
            painter.add(Shape::convex_polygon(tri, color, Stroke::new(1.0, Color32::BLACK)));
            painter.text(
                c + vec2(10.0, 10.0),
                egui::Align2::LEFT_TOP,
                format!("{} {:.0} m", t.mav, p[2]),
                egui::FontId::proportional(12.0),
                color,
            );
        }
        painter.text(
            rect.left_bottom() + vec2(6.0, -6.0),
            egui::Align2::LEFT_BOTTOM,
            format!(
                "ENU, grid {} m · drag to pan, wheel to zoom, double-click to fit",
                nice_step(60.0 * xf.mpp)
            ),
            egui::FontId::proportional(12.0),
            Color32::from_gray(170),
        );
    }

    fn grid(&self, painter: &egui::Painter, rect: egui::Rect, xf: &Xf) {
        let step = nice_step(60.0 * xf.mpp);
        let lo = xf.to_world(rect.left_bottom());
        let hi = xf.to_world(rect.right_top());
        let minor = Stroke::new(1.0, Color32::from_gray(45));
        let axis = Stroke::new(1.0, Color32::from_gray(90));
        let font = egui::FontId::proportional(10.0);
        let mut e = (lo[0] / step).floor() * step;
        while e <= hi[0] {
            let x = xf.to_screen(e, 0.0).x;
            let s = if e.abs() < step * 1e-6 { axis } else { minor };
            painter.line_segment([pos2(x, rect.top()), pos2(x, rect.bottom())], s);
            painter.text(
                pos2(x + 2.0, rect.top() + 2.0),
                egui::Align2::LEFT_TOP,
                format!("{e:.0}"),
                font.clone(),
                Color32::from_gray(110),
            );
            e += step;
        }
        let mut n = (lo[1] / step).floor() * step;
        while n <= hi[1] {
            let y = xf.to_screen(0.0, n).y;
            let s = if n.abs() < step * 1e-6 { axis } else { minor };
            painter.line_segment([pos2(rect.left(), y), pos2(rect.right(), y)], s);
            painter.text(
                pos2(rect.left() + 2.0, y - 2.0),
                egui::Align2::LEFT_BOTTOM,
                format!("{n:.0}"),
                font.clone(),
                Color32::from_gray(110),
            );
            n += step;
        }
        painter.text(
            rect.right_top() + vec2(-8.0, 8.0),
            egui::Align2::RIGHT_TOP,
            "N ^",
            egui::FontId::proportional(14.0),
            Color32::from_gray(200),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_steps() {
        assert_eq!(nice_step(3.0), 5.0);
        assert_eq!(nice_step(7.0), 10.0);
        assert_eq!(nice_step(0.15), 0.2);
        assert_eq!(nice_step(20.0), 20.0);
    }

    #[test]
    fn screen_and_world_round_trip() {
        let xf = Xf {
            center: pos2(100.0, 100.0),
            c: [5.0, -3.0],
            mpp: 0.5,
        };
        let p = xf.to_screen(10.0, 2.0);
        assert_eq!(p, pos2(110.0, 90.0), "east is right, north is up");
        let w = xf.to_world(p);
        assert!((w[0] - 10.0).abs() < 1e-9 && (w[1] - 2.0).abs() < 1e-9);
    }
}
