//! The after-the-flight 3D view: the fitted skeleton of the timeline's frame, the refined
//! cameras (position, optical axis, trail) and a ground grid, through the orbit camera
//! (`model/orbit.rs`): drag to orbit, wheel to zoom, double-click to frame everything.

use aircap_protocol::MavId;
use egui::{Color32, Pos2, Sense, Shape, Stroke, pos2};
use nalgebra::Vector3;

use super::style::{PERSON, mav_color};
use crate::gui::model::fit_result::{FitResult, camera_pose};
use crate::gui::model::orbit::OrbitCamera;

pub fn show(ui: &mut egui::Ui, r: &FitResult, frame: usize, cam: &mut OrbitCamera, height: f32) {
    let size = egui::vec2(ui.available_width(), height);
    let (resp, painter) = ui.allocate_painter(size, Sense::click_and_drag());
    let rect = resp.rect;
    if resp.dragged() {
        let d = resp.drag_delta();
        cam.orbit(d.x as f64, d.y as f64);
    }
    if resp.hovered() {
        let scroll = ui.input(|i| i.smooth_scroll_delta.y);
        if scroll != 0.0 {
            cam.zoom(scroll as f64);
        }
    }
    if resp.double_clicked() {
        cam.frame_points(&r.scene_points(frame));
    }
    painter.rect_filled(rect, 0.0, Color32::from_gray(18));
    let (w, h) = (rect.width() as f64, rect.height() as f64);
    let to = |p: &Vector3<f64>| -> Option<Pos2> {
        cam.project(p, w, h)
            .map(|s| pos2(rect.left() + s.x_px as f32, rect.top() + s.y_px as f32))
    };
    let line = |a: &Vector3<f64>, b: &Vector3<f64>, s: Stroke| {
        if let (Some(p), Some(q)) = (to(a), to(b)) {
            painter.line_segment([p, q], s);
        }
    };

    // Ground grid (1 m / 5 m) around the target, at the lowest fitted joint's height.
    let ground = r
        .frames
        .iter()
        .flat_map(|f| f.joints_enu_m.iter().map(|j| j[2]))
        .fold(f64::INFINITY, f64::min);
    let ground = if ground.is_finite() { ground } else { 0.0 };
    let c = cam.target_enu_m;
    let (cx, cy) = (c.x.round(), c.y.round());
    let half = 20.0;
    for k in -20..=20 {
        let k = k as f64;
        let s = if (k as i64) % 5 == 0 {
            Stroke::new(1.0, Color32::from_gray(70))
        } else {
            Stroke::new(0.5, Color32::from_gray(45))
        };
        line(
            &Vector3::new(cx + k, cy - half, ground),
            &Vector3::new(cx + k, cy + half, ground),
            s,
        );
        line(
            &Vector3::new(cx - half, cy + k, ground),
            &Vector3::new(cx + half, cy + k, ground),
            s,
        );
    }
    // ENU axes at the grid centre: east red, north green, up blue.
    let o = Vector3::new(cx, cy, ground);
    for (d, col) in [
        (Vector3::x(), Color32::from_rgb(220, 60, 60)),
        (Vector3::y(), Color32::from_rgb(60, 200, 60)),
        (Vector3::z(), Color32::from_rgb(80, 120, 255)),
    ] {
        line(&o, &(o + 2.0 * d), Stroke::new(2.0, col));
    }

    // Cameras: trails, then this frame's positions with their optical axes.
    for (ci, trail) in r.camera_trails().iter().enumerate() {
        let col = mav_color(MavId(r.mavs.get(ci).copied().unwrap_or(0)));
        let pts: Vec<Pos2> = trail.iter().filter_map(to).collect();
        if pts.len() > 1 {
            painter.add(Shape::line(pts, Stroke::new(1.0, col.gamma_multiply(0.4))));
        }
    }
    if let Some(f) = r.frames.get(frame) {
        for c in &f.cameras {
            let col = mav_color(MavId(c.mav));
            let p = Vector3::from(c.position_enu_m);
            if let Some(pose) = camera_pose(c) {
                let axis = pose.optical_to_world(&Vector3::new(0.0, 0.0, 3.0));
                line(&p, &axis, Stroke::new(1.5, col));
                // The image's outline 3 m ahead (a 4:3 frustum).
                let corners: Vec<Vector3<f64>> = [(-1.0, -0.75), (1.0, -0.75), (1.0, 0.75), (-1.0, 0.75)]
                    .iter()
                    .map(|(x, y)| pose.optical_to_world(&Vector3::new(*x, *y, 3.0)))
                    .collect();
                for k in 0..4 {
                    line(&corners[k], &corners[(k + 1) % 4], Stroke::new(1.0, col));
                    line(&p, &corners[k], Stroke::new(0.5, col.gamma_multiply(0.6)));
                }
            }
            if let Some(s) = to(&p) {
                painter.circle_filled(s, 4.0, col);
                painter.text(
                    s + egui::vec2(6.0, -6.0),
                    egui::Align2::LEFT_BOTTOM,
                    format!("mav{}", c.mav),
                    egui::FontId::proportional(12.0),
                    col,
                );
            }
        }
    }
    // The skeleton.
    for (a, b) in r.bones(frame) {
        line(&a, &b, Stroke::new(2.5, PERSON));
    }
    for j in r.joints(frame) {
        if let Some(s) = to(&j) {
            painter.circle_filled(s, 1.5, Color32::WHITE);
        }
    }
    painter.text(
        rect.left_top() + egui::vec2(6.0, 6.0),
        egui::Align2::LEFT_TOP,
        "drag: orbit · wheel: zoom · double-click: fit",
        egui::FontId::proportional(11.0),
        Color32::from_gray(150),
    );
}
