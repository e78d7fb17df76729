//! PNG plots (the only file output of the fitting core, kept apart): per-frame error over time
//! with the number of keypoints as grey background bars (paper Fig. 4), and root-position error
//! box plots per method (paper Fig. 5). Text needs a TTF font (Debian `fonts-dejavu-core`).

use std::path::Path;

use plotters::prelude::*;

use super::metrics::FrameErrors;

#[derive(Debug, thiserror::Error)]
#[error("cannot draw {path}: {reason}")]
pub struct PlotError {
    pub path: String,
    pub reason: String,
}

fn err(path: &Path, e: impl std::fmt::Display) -> PlotError {
    PlotError {
        path: path.display().to_string(),
        reason: e.to_string(),
    }
}

const COLOURS: [RGBColor; 4] = [
    RGBColor(200, 40, 40),
    RGBColor(30, 90, 200),
    RGBColor(20, 150, 60),
    RGBColor(160, 60, 160),
];

/// MPJPE per frame for each method, keypoint count (of the first method) as background bars.
pub fn plot_error_over_time(path: &Path, methods: &[(&str, &[FrameErrors])]) -> Result<(), PlotError> {
    let root = BitMapBackend::new(path, (1200, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(path, e))?;
    let n = methods.iter().map(|m| m.1.len()).max().unwrap_or(0).max(1);
    let max_err = methods
        .iter()
        .flat_map(|m| m.1.iter().map(|e| e.mpjpe_m))
        .fold(0.05, f64::max)
        * 1.1;
    let max_kp = methods
        .first()
        .map(|m| m.1.iter().map(|e| e.keypoints).max().unwrap_or(1))
        .unwrap_or(1)
        .max(1) as f64;
    let caption = format!("MPJPE per frame (grey bars: usable keypoints, full height = {max_kp})");
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 24))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(75)
        .build_cartesian_2d(0f64..n as f64, 0f64..max_err)
        .map_err(|e| err(path, e))?;
    chart
        .configure_mesh()
        .x_desc("frame")
        .y_desc("MPJPE [m]")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.3}"))
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.12))
        .draw()
        .map_err(|e| err(path, e))?;
    if let Some((_, first)) = methods.first() {
        chart
            .draw_series(first.iter().enumerate().map(|(i, e)| {
                let h = e.keypoints as f64 / max_kp * max_err * 0.9;
                Rectangle::new([(i as f64, 0.0), (i as f64 + 0.9, h)], RGBColor(228, 228, 228).filled())
            }))
            .map_err(|e| err(path, e))?;
    }
    for (k, (name, errs)) in methods.iter().enumerate() {
        let c = COLOURS[k % COLOURS.len()];
        chart
            .draw_series(LineSeries::new(
                errs.iter().enumerate().map(|(i, e)| (i as f64 + 0.45, e.mpjpe_m)),
                c.stroke_width(2),
            ))
            .map_err(|e| err(path, e))?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .label_font(("sans-serif", 16))
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(path, e))?;
    root.present().map_err(|e| err(path, e))
}

/// Box plots of the root-position error per method.
pub fn plot_root_boxplots(path: &Path, methods: &[(&str, &[FrameErrors])]) -> Result<(), PlotError> {
    let root = BitMapBackend::new(path, (1000, 550)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(path, e))?;
    let names: Vec<String> = methods.iter().map(|m| m.0.to_string()).collect();
    let max = methods
        .iter()
        .flat_map(|m| m.1.iter().map(|e| e.root_error_m))
        .fold(0.1, f64::max)
        * 1.1;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Root position error per frame (box: quartiles, whiskers: 1.5 IQR)",
            ("sans-serif", 22),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(75)
        .build_cartesian_2d(names.into_segmented(), 0f32..max as f32)
        .map_err(|e| err(path, e))?;
    chart
        .configure_mesh()
        .y_desc("root position error [m]")
        .x_label_formatter(&|v| match v {
            SegmentValue::CenterOf(s) | SegmentValue::Exact(s) => s.to_string(),
            SegmentValue::Last => String::new(),
        })
        .y_label_formatter(&|v| format!("{v:.2}"))
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.12))
        .draw()
        .map_err(|e| err(path, e))?;
    for (k, (name, errs)) in methods.iter().enumerate() {
        let values: Vec<f32> = errs.iter().map(|e| e.root_error_m as f32).collect();
        let q = Quartiles::new(&values);
        let c = COLOURS[k % COLOURS.len()];
        chart
            .draw_series(std::iter::once(
                Boxplot::new_vertical(SegmentValue::CenterOf(&names[k]), &q)
                    .width(60)
                    .whisker_width(0.6)
                    .style(c.stroke_width(3)),
            ))
            .map_err(|e| err(path, e))?;
        let _ = name;
    }
    root.present().map_err(|e| err(path, e))
}
