//! `map.png`: the occupied cells seen from above, coloured by height (the highest cell of a
//! column on top), with the trajectory drawn over them and a height colour bar; and
//! `map_global.png` (`egomap run --slam`): the global map the same way, with the optimised and
//! the egocentric trajectory over it.

use super::axes::{chart, mesh, segments};
use super::{PlotError, PlotOptions, colour::turbo, draw_error, equal_aspect, padded_range};
use crate::eval::percentile;
use crate::math::Pose;
use nalgebra::Vector3;
use plotters::prelude::*;
use std::path::Path;

/// One occupied cell: its centre in the world frame and its edge length (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapCell {
    /// Centre (m, world frame, z up).
    pub center: Vector3<f64>,
    /// Edge length (m).
    pub size: f64,
}

/// Width of the colour bar (pixels).
const BAR_PX: u32 = 120;

/// The colour of the egocentric trajectory under the optimised one in `map_global.png`
/// (magenta: not a colour of the height scale).
pub const EGOCENTRIC_PATH: RGBColor = RGBColor(200, 0, 200);

/// A path drawn over a map picture: its poses, its colour and what it is (the legend).
#[derive(Clone, Copy, Debug)]
struct MapPath<'a> {
    poses: &'a [Pose],
    colour: RGBColor,
    label: &'a str,
}

/// Draws `map.png` at 1100 × 1000 with labels when a font is available.
pub fn map_png(path: &Path, cells: &[MapCell], trajectory: &[Pose]) -> Result<(), PlotError> {
    map_png_with(path, cells, trajectory, &PlotOptions::sized(1100, 1000))
}

/// Draws `map.png` with explicit options.
pub fn map_png_with(
    path: &Path,
    cells: &[MapCell],
    trajectory: &[Pose],
    options: &PlotOptions,
) -> Result<(), PlotError> {
    let title = format!(
        "Occupied cells from above ({} cells, colour = height), trajectory in black",
        cells.len()
    );
    let paths = [MapPath {
        poses: trajectory,
        colour: BLACK,
        label: "trajectory (trajectory.tum)",
    }];
    draw_picture(path, cells, &title, &paths, options)
}

/// Draws `map_global.png` at 1100 × 1000 with labels when a font is available: `cells` are
/// the global map's points (keyframes fused at their optimised poses), `optimised` the
/// trajectory after pose-graph optimisation (black, on top), `egocentric` the one before it
/// (magenta, [`EGOCENTRIC_PATH`]).
pub fn global_map_png(
    path: &Path,
    cells: &[MapCell],
    optimised: &[Pose],
    egocentric: &[Pose],
) -> Result<(), PlotError> {
    let options = PlotOptions::sized(1100, 1000);
    global_map_png_with(path, cells, optimised, egocentric, &options)
}

/// Draws `map_global.png` with explicit options.
pub fn global_map_png_with(
    path: &Path,
    cells: &[MapCell],
    optimised: &[Pose],
    egocentric: &[Pose],
    options: &PlotOptions,
) -> Result<(), PlotError> {
    let title = format!(
        "Global map from above ({} points: keyframes fused at their optimised poses, colour = \
         height)",
        cells.len()
    );
    let paths = [
        MapPath {
            poses: egocentric,
            colour: EGOCENTRIC_PATH,
            label: "egocentric (trajectory.tum)",
        },
        MapPath {
            poses: optimised,
            colour: BLACK,
            label: "after pose-graph optimisation (trajectory_slam.tum)",
        },
    ];
    draw_picture(path, cells, &title, &paths, options)
}

/// The picture: `cells` from above under `paths` (the last on top), a height colour bar.
fn draw_picture(
    path: &Path,
    cells: &[MapCell],
    title: &str,
    paths: &[MapPath],
    options: &PlotOptions,
) -> Result<(), PlotError> {
    if cells.is_empty() && paths.iter().all(|p| p.poses.is_empty()) {
        return Err(PlotError::Empty {
            path: path.to_path_buf(),
            what: "no cells and no trajectory",
        });
    }
    let err = draw_error(path);
    let root = BitMapBackend::new(path, options.size).into_drawing_area();
    root.fill(&WHITE).map_err(&err)?;
    let (main, bar) = root.split_horizontally(options.size.0.saturating_sub(BAR_PX));
    let z = height_range(cells);
    draw_map(&main, cells, title, paths, z, options).map_err(&err)?;
    draw_bar(&bar, z, options).map_err(&err)?;
    root.present().map_err(&err)
}

/// The colour range of heights: the 2nd to 98th percentile, so a few outliers don't wash
/// out the picture.
fn height_range(cells: &[MapCell]) -> (f64, f64) {
    let z: Vec<f64> = cells.iter().map(|c| c.center.z).collect();
    match (percentile(&z, 2.0), percentile(&z, 98.0)) {
        (Some(lo), Some(hi)) if hi > lo => (lo, hi),
        (Some(lo), _) => (lo - 0.5, lo + 0.5),
        _ => (0.0, 1.0),
    }
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;
type DrawResult =
    Result<(), DrawingAreaErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>>;

fn draw_map(
    area: &Area,
    cells: &[MapCell],
    title: &str,
    paths: &[MapPath],
    z: (f64, f64),
    options: &PlotOptions,
) -> DrawResult {
    let poses = || paths.iter().flat_map(|p| p.poses);
    let xs = cells
        .iter()
        .flat_map(|c| [c.center.x - c.size, c.center.x + c.size]);
    let ys = cells
        .iter()
        .flat_map(|c| [c.center.y - c.size, c.center.y + c.size]);
    let x = padded_range(xs.chain(poses().map(|p| p.translation.x)), 0.03, 2.0);
    let y = padded_range(ys.chain(poses().map(|p| p.translation.y)), 0.03, 2.0);
    let (w, h) = area.dim_in_pixel();
    let (x, y) = equal_aspect(
        x,
        y,
        w.saturating_sub(80).max(1),
        h.saturating_sub(80).max(1),
    );
    let mut chart = chart(area, options, title, x, y)?;
    mesh(&mut chart, options, "x (m)", "y (m)")?;
    let mut sorted: Vec<&MapCell> = cells.iter().collect();
    sorted.sort_by(|a, b| a.center.z.total_cmp(&b.center.z));
    chart.draw_series(sorted.into_iter().map(|c| {
        let h = 0.5 * c.size;
        let corners = [
            (c.center.x - h, c.center.y - h),
            (c.center.x + h, c.center.y + h),
        ];
        Rectangle::new(corners, turbo(c.center.z, z.0, z.1).filled())
    }))?;
    for path in paths {
        let line: Vec<(f64, f64)> = (path.poses.iter())
            .map(|p| (p.translation.x, p.translation.y))
            .collect();
        chart.draw_series(segments(&line, WHITE.stroke_width(5)))?;
        let colour = path.colour;
        chart
            .draw_series(segments(&line, colour.stroke_width(2)))?
            .label(path.label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(3))
            });
        if let (Some(&start), Some(&end)) = (line.first(), line.last()) {
            chart.draw_series(std::iter::once(Circle::new(
                start,
                6,
                colour.stroke_width(2),
            )))?;
            chart.draw_series(std::iter::once(TriangleMarker::new(
                end,
                7,
                colour.filled(),
            )))?;
        }
    }
    if options.text() {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((options.family(), 14))
            .draw()?;
    }
    Ok(())
}

fn draw_bar(area: &Area, z: (f64, f64), options: &PlotOptions) -> DrawResult {
    let mut chart = chart(area, options, "z (m)", (0.0, 1.0), z)?;
    if options.text() {
        chart
            .configure_mesh()
            .disable_x_mesh()
            .disable_y_mesh()
            .x_labels(0)
            .y_label_formatter(&|z| format!("{z:.2}"))
            .label_style((options.family(), 14))
            .draw()?;
    }
    let steps = 100;
    let dz = (z.1 - z.0) / steps as f64;
    chart.draw_series((0..steps).map(|k| {
        let lo = z.0 + k as f64 * dz;
        Rectangle::new(
            [(0.0, lo), (1.0, lo + dz)],
            turbo(lo + 0.5 * dz, z.0, z.1).filled(),
        )
    }))?;
    Ok(())
}
