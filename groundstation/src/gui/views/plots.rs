//! Line plots of the evaluation over time (egui's painter; axes from `model/plot_axes.rs`)
//! with a vertical marker at the timeline's time.

use egui::{Color32, Pos2, Sense, Shape, Stroke, pos2};

use crate::gui::model::plot_axes::{PlotAxes, ticks};

pub struct Series<'a> {
    pub name: &'a str,
    pub time_s: &'a [f64],
    pub value_m: &'a [f64],
    pub color: Color32,
}

pub const PALETTE: [Color32; 6] = [
    Color32::from_rgb(255, 90, 90),
    Color32::from_rgb(90, 170, 255),
    Color32::from_rgb(120, 220, 120),
    Color32::from_rgb(240, 200, 60),
    Color32::from_rgb(210, 120, 240),
    Color32::from_rgb(200, 200, 200),
];

/// One plot: title, legend, axes with ticks (s, m), the series, the `marker_s` line.
pub fn line_plot(ui: &mut egui::Ui, title: &str, series: &[Series<'_>], marker_s: Option<f64>, height: f32) {
    ui.label(egui::RichText::new(title).strong());
    ui.horizontal_wrapped(|ui| {
        for s in series {
            let n = s.value_m.iter().filter(|v| v.is_finite()).count();
            ui.colored_label(s.color, format!("{} ({n} points)", s.name));
        }
    });
    let pairs: Vec<(&[f64], &[f64])> = series.iter().map(|s| (s.time_s, s.value_m)).collect();
    let Some(axes) = PlotAxes::of(&pairs) else {
        ui.label("no data");
        return;
    };
    let (resp, painter) = ui.allocate_painter(egui::vec2(ui.available_width(), height), Sense::hover());
    let r = resp.rect;
    let plot = [
        r.left() as f64 + 44.0,
        r.top() as f64 + 4.0,
        r.width() as f64 - 52.0,
        r.height() as f64 - 22.0,
    ];
    let to = |x: f64, y: f64| -> Pos2 {
        let [px, py] = axes.to_px(x, y, plot);
        pos2(px as f32, py as f32)
    };
    painter.rect_filled(r, 0.0, Color32::from_gray(22));
    let grid = Stroke::new(0.5, Color32::from_gray(60));
    let font = egui::FontId::proportional(10.0);
    for y in ticks(axes.y_min, axes.y_max, 4) {
        painter.line_segment([to(axes.x_min, y), to(axes.x_max, y)], grid);
        painter.text(
            to(axes.x_min, y) - egui::vec2(4.0, 0.0),
            egui::Align2::RIGHT_CENTER,
            format!("{y:.2} m"),
            font.clone(),
            Color32::from_gray(160),
        );
    }
    for x in ticks(axes.x_min, axes.x_max, 6) {
        painter.line_segment([to(x, axes.y_min), to(x, axes.y_max)], grid);
        painter.text(
            to(x, axes.y_min) + egui::vec2(0.0, 3.0),
            egui::Align2::CENTER_TOP,
            format!("{x:.0} s"),
            font.clone(),
            Color32::from_gray(160),
        );
    }
    for s in series {
        let pts: Vec<Pos2> = s
            .time_s
            .iter()
            .zip(s.value_m)
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .map(|(x, y)| to(*x, *y))
            .collect();
        if pts.len() > 1 {
            painter.add(Shape::line(pts, Stroke::new(1.2, s.color)));
        } else if let Some(p) = pts.first() {
            painter.circle_filled(*p, 2.0, s.color);
        }
    }
    if let Some(t) = marker_s.filter(|t| (axes.x_min..=axes.x_max).contains(t)) {
        painter.line_segment(
            [to(t, axes.y_min), to(t, axes.y_max)],
            Stroke::new(1.0, Color32::from_gray(220)),
        );
    }
}
