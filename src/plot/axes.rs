//! Shared chart parts: a titled chart, a grid with or without text, polylines as segments.

use super::PlotOptions;
use plotters::coord::Shift;
use plotters::prelude::*;

type DrawResult =
    Result<(), DrawingAreaErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>>;

/// A polyline as separate two-point paths (plotters' thick polylines break up where a path
/// runs over itself).
pub(super) fn segments(
    points: &[(f64, f64)],
    style: ShapeStyle,
) -> impl Iterator<Item = PathElement<(f64, f64)>> + '_ {
    points
        .windows(2)
        .map(move |w| PathElement::new(vec![w[0], w[1]], style))
}

type Chart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// A chart with a title and label areas when text is on, bare axes otherwise.
pub(super) fn chart<'a, 'b>(
    area: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    options: &PlotOptions,
    title: &str,
    x: (f64, f64),
    y: (f64, f64),
) -> Result<Chart<'a, 'b>, DrawingAreaErrorKind<<BitMapBackend<'b> as DrawingBackend>::ErrorType>> {
    let mut builder = ChartBuilder::on(area);
    builder.margin(12);
    if options.text() {
        builder
            .caption(title, (options.family(), 18))
            .x_label_area_size(40)
            .y_label_area_size(60);
    }
    builder.build_cartesian_2d(x.0..x.1, y.0..y.1)
}

/// Grid lines, plus tick numbers and axis names when text is on. Without text the grid is
/// drawn by hand (plotters' mesh draws its grid only with label areas).
pub(super) fn mesh(
    chart: &mut Chart,
    options: &PlotOptions,
    x_desc: &str,
    y_desc: &str,
) -> DrawResult {
    if options.text() {
        return chart
            .configure_mesh()
            .light_line_style(RGBColor(235, 235, 235))
            .bold_line_style(RGBColor(205, 205, 205))
            .x_desc(x_desc)
            .y_desc(y_desc)
            .label_style((options.family(), 14))
            .axis_desc_style((options.family(), 15))
            .draw();
    }
    let (x, y) = (chart.x_range(), chart.y_range());
    let grid = RGBColor(215, 215, 215);
    let lines = grid_values(x.start, x.end)
        .into_iter()
        .map(|v| vec![(v, y.start), (v, y.end)])
        .chain(
            grid_values(y.start, y.end)
                .into_iter()
                .map(|v| vec![(x.start, v), (x.end, v)]),
        );
    chart.draw_series(lines.map(|l| PathElement::new(l, grid.stroke_width(1))))?;
    let frame = vec![
        (x.start, y.start),
        (x.end, y.start),
        (x.end, y.end),
        (x.start, y.end),
        (x.start, y.start),
    ];
    chart.draw_series(std::iter::once(PathElement::new(
        frame,
        BLACK.stroke_width(1),
    )))?;
    Ok(())
}

/// Round values (1, 2 or 5 times a power of ten) about 10 apart across `[lo, hi]`.
fn grid_values(lo: f64, hi: f64) -> Vec<f64> {
    let span = hi - lo;
    if !(span.is_finite() && span > 0.0) {
        return Vec::new();
    }
    let raw = span / 10.0;
    let power = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * power)
        .find(|&s| s >= raw)
        .unwrap_or(raw);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}
