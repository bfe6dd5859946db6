//! The pictures of an offline run: the trajectory and the map seen from above (no text: no
//! font is needed; red = estimate, black = aligned ground truth, blue = map points).

use std::path::Path;

use plotters::prelude::*;

use crate::map::MultiResMap;
use crate::math::Pose;

/// Why a picture could not be drawn.
#[derive(Debug, thiserror::Error)]
#[error("cannot draw {path}: {reason}")]
pub struct PlotError {
    /// The file.
    pub path: String,
    /// What went wrong.
    pub reason: String,
}

fn bounds(xy: impl Iterator<Item = (f64, f64)>) -> (f64, f64, f64, f64) {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (x, y) in xy {
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    if x0 > x1 {
        return (-1.0, 1.0, -1.0, 1.0);
    }
    let pad = 0.05 * (x1 - x0).max(y1 - y0).max(1.0);
    (x0 - pad, x1 + pad, y0 - pad, y1 + pad)
}

fn err(path: &Path) -> impl Fn(String) -> PlotError + '_ {
    move |reason| PlotError {
        path: path.display().to_string(),
        reason,
    }
}

/// Draws the estimated trajectory (and the aligned ground truth, when given) in x–y.
pub fn trajectory_png(
    path: &Path,
    estimate: &[Pose],
    truth: Option<&[Pose]>,
) -> Result<(), PlotError> {
    let e = err(path);
    let xy = |p: &Pose| (p.translation.x, p.translation.y);
    let all = estimate.iter().chain(truth.unwrap_or(&[]).iter()).map(xy);
    let (x0, x1, y0, y1) = bounds(all);
    let root = BitMapBackend::new(path, (800, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(x.to_string()))?;
    let mut chart = ChartBuilder::on(&root)
        .margin(20)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|x| e(x.to_string()))?;
    if let Some(t) = truth {
        chart
            .draw_series(LineSeries::new(t.iter().map(xy), &BLACK))
            .map_err(|x| e(x.to_string()))?;
    }
    chart
        .draw_series(LineSeries::new(estimate.iter().map(xy), &RED))
        .map_err(|x| e(x.to_string()))?;
    root.present().map_err(|x| e(x.to_string()))
}

/// Draws the map's points (every level, coarse first, at most ~200k) from above.
pub fn map_png(path: &Path, map: &MultiResMap, trajectory: &[Pose]) -> Result<(), PlotError> {
    let e = err(path);
    let mut points = Vec::new();
    for level in (0..map.num_levels()).rev() {
        points.extend(
            map.points_unsorted(level)
                .iter()
                .map(|r| (f64::from(r.point[0]), f64::from(r.point[1]))),
        );
    }
    let step = (points.len() / 200_000).max(1);
    let (x0, x1, y0, y1) = bounds(points.iter().copied());
    let root = BitMapBackend::new(path, (1000, 1000)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(x.to_string()))?;
    let mut chart = ChartBuilder::on(&root)
        .margin(20)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|x| e(x.to_string()))?;
    let dots = points
        .iter()
        .step_by(step)
        .map(|&(x, y)| Pixel::new((x, y), BLUE.mix(0.3)));
    chart.draw_series(dots).map_err(|x| e(x.to_string()))?;
    let track = trajectory
        .iter()
        .map(|p| (p.translation.x, p.translation.y));
    chart
        .draw_series(LineSeries::new(track, &RED))
        .map_err(|x| e(x.to_string()))?;
    root.present().map_err(|x| e(x.to_string()))
}
