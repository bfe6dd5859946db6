//! Small multiples: a grid of panels sharing axes, each with a few curves (values against a
//! parameter, e.g. a detection probability against distance).

use std::path::Path;

use plotters::prelude::*;

use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::coord::types::RangedCoordf64;

use super::axes::segments;
use super::{PlotError, PlotOptions, draw_error};

/// One curve of a panel.
#[derive(Clone, Debug, PartialEq)]
pub struct Curve {
    /// The legend entry.
    pub label: String,
    /// Points `(x, y)` in drawing order; non-finite `y` leaves a gap.
    pub points: Vec<(f64, f64)>,
    /// Colour index into a fixed palette (wraps around).
    pub colour: usize,
    /// A solid line with filled markers (`true`) or a thin line with hollow markers.
    pub solid: bool,
}

/// One panel: a title and its curves.
#[derive(Clone, Debug, PartialEq)]
pub struct Panel {
    /// The panel's title.
    pub title: String,
    /// Its curves.
    pub curves: Vec<Curve>,
}

/// The axes every panel shares.
#[derive(Clone, Debug, PartialEq)]
pub struct SharedAxes {
    /// Name of the x axis.
    pub x_label: String,
    /// Name of the y axis.
    pub y_label: String,
    /// The x range (positive when `log_x`).
    pub x_range: (f64, f64),
    /// The y range.
    pub y_range: (f64, f64),
    /// A logarithmic x axis (base 10).
    pub log_x: bool,
    /// Panels per row.
    pub columns: usize,
}

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// Draws `panels` in a grid of `axes.columns` columns into a PNG at `path`; the legend (from
/// the first panel's curves) is drawn in the first panel when text is on.
pub fn panels_png(
    path: &Path,
    panels: &[Panel],
    axes: &SharedAxes,
    options: &PlotOptions,
) -> Result<(), PlotError> {
    let bad_range = |r: (f64, f64)| !(r.0.is_finite() && r.1.is_finite() && r.0 < r.1);
    if panels.is_empty() || axes.columns == 0 {
        return Err(PlotError::Empty {
            path: path.to_path_buf(),
            what: "no panels",
        });
    }
    if bad_range(axes.x_range) || bad_range(axes.y_range) || (axes.log_x && axes.x_range.0 <= 0.0) {
        return Err(PlotError::Draw {
            path: path.to_path_buf(),
            reason: format!("bad axis ranges {:?} / {:?}", axes.x_range, axes.y_range),
        });
    }
    let err = draw_error(path);
    let root = BitMapBackend::new(path, options.size).into_drawing_area();
    root.fill(&WHITE).map_err(&err)?;
    let rows = panels.len().div_ceil(axes.columns);
    let areas = root.split_evenly((rows, axes.columns));
    for (i, (panel, area)) in panels.iter().zip(&areas).enumerate() {
        draw_panel(area, panel, axes, options, i == 0).map_err(&err)?;
    }
    root.present().map_err(&err)
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;
type DrawResult =
    Result<(), DrawingAreaErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>>;

fn draw_panel(
    area: &Area,
    panel: &Panel,
    axes: &SharedAxes,
    options: &PlotOptions,
    legend: bool,
) -> DrawResult {
    let (x0, x1) = axes.x_range;
    let (y0, y1) = axes.y_range;
    if axes.log_x {
        let chart = builder(area, options, &panel.title)
            .build_cartesian_2d((x0..x1).log_scale(), y0..y1)?;
        draw_curves(chart, panel, axes, options, legend)
    } else {
        let chart = builder(area, options, &panel.title).build_cartesian_2d(x0..x1, y0..y1)?;
        draw_curves(chart, panel, axes, options, legend)
    }
}

/// A chart builder with a title and label areas when text is on.
fn builder<'a, 'b>(
    area: &'a Area<'b>,
    options: &PlotOptions,
    title: &str,
) -> ChartBuilder<'a, 'b, BitMapBackend<'b>> {
    let mut builder = ChartBuilder::on(area);
    builder.margin(12);
    if options.text() {
        builder
            .caption(title, (options.family(), 18))
            .x_label_area_size(40)
            .y_label_area_size(60);
    }
    builder
}

fn draw_curves<'a, 'b, X>(
    mut chart: ChartContext<'a, BitMapBackend<'b>, Cartesian2d<X, RangedCoordf64>>,
    panel: &Panel,
    axes: &SharedAxes,
    options: &PlotOptions,
    legend: bool,
) -> DrawResult
where
    X: Ranged<ValueType = f64> + ValueFormatter<f64> + 'a,
    'b: 'a,
{
    if options.text() {
        chart
            .configure_mesh()
            .light_line_style(RGBColor(235, 235, 235))
            .bold_line_style(RGBColor(205, 205, 205))
            .max_light_lines(1)
            .x_labels(8)
            .x_label_formatter(&|v| format!("{v}"))
            .x_desc(axes.x_label.as_str())
            .y_desc(axes.y_label.as_str())
            .label_style((options.family(), 13))
            .axis_desc_style((options.family(), 14))
            .draw()?;
    } else {
        chart
            .configure_mesh()
            .disable_x_mesh()
            .disable_y_mesh()
            .x_labels(0)
            .y_labels(0)
            .draw()?;
    }
    for curve in &panel.curves {
        let colour = PALETTE[curve.colour % PALETTE.len()];
        let width = if curve.solid { 3 } else { 1 };
        let points: Vec<(f64, f64)> = curve
            .points
            .iter()
            .copied()
            .filter(|p| p.1.is_finite() && p.0.is_finite() && (!axes.log_x || p.0 > 0.0))
            .collect();
        let series = chart.draw_series(segments(&points, colour.stroke_width(width)))?;
        if legend && options.text() {
            series.label(curve.label.as_str()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(width))
            });
        }
        let style = if curve.solid {
            colour.filled()
        } else {
            colour.stroke_width(2)
        };
        chart.draw_series(points.iter().map(|&p| Circle::new(p, 4, style)))?;
    }
    if legend && options.text() {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((options.family(), 12))
            .position(SeriesLabelPosition::LowerLeft)
            .draw()?;
    }
    Ok(())
}
