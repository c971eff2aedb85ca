//! A figure is a title, axis labels with units, and series (lines, step lines or
//! markers); [`render`] writes it as `<stem>.png` and `<stem>.svg`.

use crate::font::ensure_registered;
use crate::PlotError;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeriesKind {
    /// A polyline through the points.
    Line,
    /// A zero-order-hold staircase (held inputs).
    Steps,
    /// Unconnected markers (events such as transmissions).
    Markers,
    /// Vertical stems from zero (per-packet quantities such as delays).
    Stems,
}

/// One named set of (x, y) points of a figure.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend entry; empty for none.
    pub label: String,
    /// How it is drawn.
    pub kind: SeriesKind,
    /// The (x, y) points; non-finite ones are skipped.
    pub points: Vec<(f64, f64)>,
}

impl Series {
    /// A series labelled `label` (empty: no legend entry).
    pub fn new(label: impl Into<String>, kind: SeriesKind, points: Vec<(f64, f64)>) -> Self {
        Self {
            label: label.into(),
            kind,
            points,
        }
    }
}

/// One plot: a title, axis labels and the series drawn on shared axes.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Caption above the plot.
    pub title: String,
    /// Label of the x axis, with its unit (`"time t [s]"`).
    pub x_label: String,
    /// Label of the y axis, with its unit (`"q [rad]"`).
    pub y_label: String,
    /// The series, coloured in order from the palette.
    pub series: Vec<Series>,
}

/// A colour-blind-safe palette (Okabe–Ito), then black.
const PALETTE: [RGBColor; 9] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(240, 228, 66),
    RGBColor(120, 120, 120),
    RGBColor(0, 0, 0),
];

fn bounds(fig: &Figure) -> ((f64, f64), (f64, f64)) {
    let pts = fig
        .series
        .iter()
        .flat_map(|s| s.points.iter())
        .filter(|(x, y)| x.is_finite() && y.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, y) in pts {
        x0 = x0.min(*x);
        x1 = x1.max(*x);
        y0 = y0.min(*y);
        y1 = y1.max(*y);
    }
    if fig.series.iter().any(|s| s.kind == SeriesKind::Stems) {
        y0 = y0.min(0.0);
    }
    if !x0.is_finite() {
        return ((0.0, 1.0), (0.0, 1.0));
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    let pad = if y1 > y0 {
        0.06 * (y1 - y0)
    } else {
        0.5_f64.max(y0.abs() * 0.1)
    };
    ((x0, x1), (y0 - pad, y1 + pad))
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, fig: &Figure) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let ((x0, x1), (y0, y1)) = bounds(fig);
    let mut chart = ChartBuilder::on(&root)
        .caption(&fig.title, ("sans-serif", 24))
        .margin(14)
        .x_label_area_size(48)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(&fig.x_label)
        .y_desc(&fig.y_label)
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 17))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| e.to_string())?;
    for (i, s) in fig.series.iter().enumerate() {
        if s.points.is_empty() {
            // Nothing to draw, and no legend entry for it.
            continue;
        }
        let color = PALETTE[i % PALETTE.len()];
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect();
        let anno =
            match s.kind {
                SeriesKind::Line => chart
                    .draw_series(LineSeries::new(pts, color.stroke_width(2)))
                    .map_err(|e| e.to_string())?,
                SeriesKind::Steps => {
                    let mut stair = Vec::with_capacity(pts.len() * 2);
                    for w in pts.windows(2) {
                        stair.push(w[0]);
                        stair.push((w[1].0, w[0].1));
                    }
                    if let Some(last) = pts.last() {
                        stair.push(*last);
                    }
                    chart
                        .draw_series(LineSeries::new(stair, color.stroke_width(2)))
                        .map_err(|e| e.to_string())?
                }
                SeriesKind::Markers => chart
                    .draw_series(pts.into_iter().map(|p| Circle::new(p, 4, color.filled())))
                    .map_err(|e| e.to_string())?,
                SeriesKind::Stems => chart
                    .draw_series(pts.into_iter().map(|(x, y)| {
                        PathElement::new(vec![(x, 0.0), (x, y)], color.stroke_width(2))
                    }))
                    .map_err(|e| e.to_string())?,
            };
        if !s.label.is_empty() {
            anno.label(&s.label).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(3))
            });
        }
    }
    if fig.series.iter().any(|s| !s.label.is_empty()) {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .label_font(("sans-serif", 15))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())
}

/// Writes `<stem>.png` (1000×560) and `<stem>.svg`.
pub fn render(fig: &Figure, stem: &Path) -> Result<(), PlotError> {
    ensure_registered();
    let err = |path: &Path, reason: String| PlotError {
        path: path.display().to_string(),
        reason,
    };
    if let Some(dir) = stem.parent() {
        std::fs::create_dir_all(dir).map_err(|e| err(dir, e.to_string()))?;
    }
    let png = stem.with_extension("png");
    draw(
        BitMapBackend::new(&png, (1000, 560)).into_drawing_area(),
        fig,
    )
    .map_err(|e| err(&png, e))?;
    let svg = stem.with_extension("svg");
    draw(SVGBackend::new(&svg, (1000, 560)).into_drawing_area(), fig).map_err(|e| err(&svg, e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_figure_becomes_a_png_and_an_svg() {
        let dir = std::env::temp_dir().join(format!("hamnet-plot-{}", std::process::id()));
        let fig = Figure {
            title: "test".into(),
            x_label: "time t [s]".into(),
            y_label: "q [rad]".into(),
            series: vec![
                Series::new(
                    "sin",
                    SeriesKind::Line,
                    (0..200)
                        .map(|k| (k as f64 * 0.05, (k as f64 * 0.05).sin()))
                        .collect(),
                ),
                Series::new(
                    "held",
                    SeriesKind::Steps,
                    vec![(0.0, 0.5), (3.0, -0.2), (6.0, 0.1)],
                ),
                Series::new("events", SeriesKind::Markers, vec![(1.0, 0.0), (2.0, 0.5)]),
                Series::new("", SeriesKind::Stems, vec![(4.0, 0.3)]),
            ],
        };
        render(&fig, &dir.join("f")).unwrap();
        let png = std::fs::read(dir.join("f.png")).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let svg = std::fs::read_to_string(dir.join("f.svg")).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("q [rad]"));
        std::fs::remove_dir_all(dir).unwrap();
    }
}
