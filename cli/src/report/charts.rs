//! SVG charts for the HTML reports, drawn with plotters' SVG back-end. Each
//! function returns one standalone `<svg>` document; text stays text (the
//! browser's sans-serif font), so nothing is fetched to read it.

use anyhow::{anyhow, Result};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

/// One named series of (x, y) points.
pub struct Series {
    /// Its name in the legend.
    pub name: String,
    /// The points, in x order.
    pub points: Vec<(f64, f64)>,
}

/// One bar of a grouped bar chart.
#[derive(Debug, Clone, Copy)]
pub struct Bar {
    /// Its height, `None` when the run is missing.
    pub value: Option<f64>,
    /// The run did not complete: drawn hatched red.
    pub failed: bool,
}

/// Colour of series `k`, the same in every chart of a report.
pub fn colour(k: usize) -> RGBColor {
    const COLOURS: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(23, 190, 207),
    ];
    COLOURS[k % COLOURS.len()]
}

fn drawing<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("drawing a chart: {e}")
}

/// A chart of ours: SVG, metres or milliseconds on both axes.
type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A titled chart on `root` over `x` and `0..y_max`, room left for the axes' labels.
fn frame<'a, 'b>(
    root: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    title: &str,
    x: std::ops::Range<f64>,
    y_max: f64,
) -> Result<Chart<'a, 'b>> {
    ChartBuilder::on(root)
        .caption(title, ("sans-serif", 15))
        .margin(8)
        .x_label_area_size(34)
        .y_label_area_size(52)
        .build_cartesian_2d(x, 0f64..y_max)
        .map_err(drawing)
}

/// The series' legend at `at`, on a light box.
fn legend<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>, at: SeriesLabelPosition) -> Result<()> {
    chart
        .configure_series_labels()
        .position(at)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(180, 180, 180))
        .draw()
        .map_err(drawing)
}

/// A line chart, one line per series, with a legend.
pub fn lines(title: &str, x_desc: &str, y_desc: &str, series: &[Series], size: (u32, u32)) -> Result<String> {
    let max = |pick: fn(&(f64, f64)) -> f64| {
        series.iter().flat_map(|s| s.points.iter().map(pick)).filter(|v| v.is_finite()).fold(0.0, f64::max)
    };
    let (x_max, y_max) = (max(|p| p.0).max(1e-6) * 1.02, max(|p| p.1).max(1e-6) * 1.05);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(drawing)?;
        let mut chart = frame(&root, title, 0f64..x_max, y_max)?;
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc(y_desc)
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(drawing)?;
        for (k, s) in series.iter().enumerate() {
            let c = colour(k);
            let points = s.points.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite());
            chart
                .draw_series(LineSeries::new(points, c.stroke_width(2)))
                .map_err(drawing)?
                .label(s.name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
        }
        legend(&mut chart, SeriesLabelPosition::LowerRight)?;
        root.present().map_err(drawing)?;
    }
    Ok(svg)
}

/// Grouped bars: for each group (a scene, a stage) one bar per series (a
/// strategy, a percentile), `values[group][series]`, the groups labelled
/// by `groups`. A missing value is a red stub at the bottom; a failed run
/// is outlined red.
pub fn grouped_bars(
    title: &str,
    axes: (&str, &str),
    groups: &[String],
    names: &[String],
    values: &[Vec<Bar>],
    size: (u32, u32),
) -> Result<String> {
    let ((x_desc, y_desc), labels) = (axes, groups);
    let label_of = |x: &f64| -> String {
        // groups sit on whole numbers; other ticks stay blank
        let k = x.round();
        if k >= 0.0 && (x - k).abs() < 1e-6 {
            labels.get(k as usize).cloned().unwrap_or_default()
        } else {
            String::new()
        }
    };
    let groups = values.len().max(1);
    let per = names.len().max(1);
    let y_max = values.iter().flatten().filter_map(|b| b.value).filter(|v| v.is_finite()).fold(0.0, f64::max);
    let y_max = y_max.max(1e-6) * 1.08;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(drawing)?;
        let mut chart = frame(&root, title, -0.5f64..groups as f64 - 0.5, y_max)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_desc(x_desc)
            .y_desc(y_desc)
            .x_labels(groups.min(40))
            .x_label_formatter(&label_of)
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(drawing)?;
        let width = 0.8 / per as f64;
        for (k, name) in names.iter().enumerate() {
            let c = colour(k);
            let bars = values.iter().enumerate().filter_map(|(g, row)| {
                let b = row.get(k)?;
                let x0 = g as f64 - 0.4 + k as f64 * width;
                b.value.map(|v| Rectangle::new([(x0, 0.0), (x0 + width, v)], c.filled()))
            });
            chart
                .draw_series(bars)
                .map_err(drawing)?
                .label(name.as_str())
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], c.filled()));
            let marks = values.iter().enumerate().filter_map(|(g, row)| {
                let b = row.get(k).copied().unwrap_or(Bar { value: None, failed: true });
                let x0 = g as f64 - 0.4 + k as f64 * width;
                match b.value {
                    Some(v) if b.failed => Some(Rectangle::new([(x0, 0.0), (x0 + width, v)], RED.stroke_width(2))),
                    None => Some(Rectangle::new([(x0, 0.0), (x0 + width, y_max * 0.03)], RED.filled())),
                    _ => None,
                }
            });
            chart.draw_series(marks).map_err(drawing)?;
        }
        legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        root.present().map_err(drawing)?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn charts_are_svg_documents_with_their_text() {
        let s = [Series { name: "tsp".into(), points: vec![(0.0, 0.0), (10.0, 50.0), (20.0, 80.0)] }];
        let svg = lines("explored", "path (m)", "explored (%)", &s, (400, 300)).unwrap();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"), "{svg}");
        assert!(svg.contains("<text") && svg.contains("tsp") && svg.contains("explored"), "{svg}");
        let bars = vec![vec![Bar { value: Some(3.0), failed: false }, Bar { value: None, failed: true }]];
        let names = ["tsp".to_string(), "p2-tour".to_string()];
        let svg = grouped_bars("path", ("scene", "m"), &["1".into()], &names, &bars, (400, 300)).unwrap();
        assert!(svg.contains("<rect") && svg.contains("p2-tour"), "{svg}");
    }

    #[test]
    fn empty_or_non_finite_data_draws_an_empty_chart() {
        let s = [Series { name: "x".into(), points: vec![(f64::NAN, 1.0)] }];
        assert!(lines("t", "x", "y", &s, (200, 150)).is_ok());
        assert!(grouped_bars("t", ("x", "y"), &[], &[], &[], (200, 150)).is_ok());
    }
}
