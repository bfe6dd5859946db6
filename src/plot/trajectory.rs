//! `trajectory.png`: the estimate (aligned to the ground truth, coloured by its position
//! error) over the ground truth from above, its height over time, and the error over time.

use super::axes::{chart, mesh, segments};
use super::{PlotError, PlotOptions, colour::turbo, draw_error, equal_aspect, padded_range};
use crate::eval::{self, Matched};
use crate::trajectory::StampedPose;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// The grey of ground-truth lines.
const TRUTH: RGBColor = RGBColor(90, 90, 90);

/// Draws `trajectory.png` at 1500 × 750 with labels when a font is available.
pub fn trajectory_png(
    path: &Path,
    est: &[StampedPose],
    gt: Option<&[StampedPose]>,
) -> Result<(), PlotError> {
    trajectory_png_with(path, est, gt, &PlotOptions::sized(1500, 750))
}

/// One estimated pose ready to draw: time (s from the start, or the index), position in the
/// ground-truth frame, its ground truth and error when known.
struct Sample {
    t: f64,
    p: [f64; 3],
    truth: Option<[f64; 3]>,
    error: Option<f64>,
}

/// Draws `trajectory.png` with explicit options. With ground truth the estimate is matched to
/// it as [`eval::match_poses`] pairs them (by time within [`eval::MAX_DT_SECS`] when both have
/// stamps, else by index) and aligned with Umeyama; unmatched
/// estimates are drawn unaligned without errors when nothing matches.
pub fn trajectory_png_with(
    path: &Path,
    est: &[StampedPose],
    gt: Option<&[StampedPose]>,
    options: &PlotOptions,
) -> Result<(), PlotError> {
    if est.is_empty() {
        return Err(PlotError::Empty {
            path: path.to_path_buf(),
            what: "no estimated poses",
        });
    }
    let (samples, est_path) = samples(est, gt);
    let err = draw_error(path);
    let root = BitMapBackend::new(path, options.size).into_drawing_area();
    root.fill(&WHITE).map_err(&err)?;
    let (left, right) = root.split_horizontally(options.size.0 / 2);
    top_view(&left, &samples, &est_path, options).map_err(&err)?;
    if samples.iter().any(|s| s.error.is_some()) {
        let (upper, lower) = right.split_vertically(options.size.1 / 2);
        height_plot(&upper, &samples, options).map_err(&err)?;
        error_plot(&lower, &samples, options).map_err(&err)?;
    } else {
        height_plot(&right, &samples, options).map_err(&err)?;
    }
    root.present().map_err(&err)
}

/// The samples to draw, and every estimated position in x-y (aligned like the samples: the
/// estimate may be denser than the ground truth).
fn samples(est: &[StampedPose], gt: Option<&[StampedPose]>) -> (Vec<Sample>, Vec<(f64, f64)>) {
    let matched: Vec<Matched> = gt
        .and_then(|gt| eval::match_poses(est, gt, eval::MAX_DT_SECS).ok())
        .unwrap_or_default();
    let t0 = est[0].stamp_secs.unwrap_or(0.0);
    let time = |k: usize, s: Option<f64>| s.map_or(k as f64, |s| s - t0);
    let xyz = |p: &crate::math::Pose| p.translation.vector.into();
    if matched.is_empty() {
        let samples = est
            .iter()
            .enumerate()
            .map(|(k, e)| Sample {
                t: time(k, e.stamp_secs),
                p: xyz(&e.world_from_sensor),
                truth: None,
                error: None,
            })
            .collect();
        return (samples, Vec::new());
    }
    let est_poses: Vec<_> = matched.iter().map(|m| m.est).collect();
    let gt_poses: Vec<_> = matched.iter().map(|m| m.gt).collect();
    let gt_from_est = eval::align_umeyama(&est_poses, &gt_poses);
    let aligned: Vec<_> = est_poses.iter().map(|p| gt_from_est * p).collect();
    let est_path = est
        .iter()
        .map(|e| {
            let p = (gt_from_est * e.world_from_sensor).translation;
            (p.x, p.y)
        })
        .collect();
    let samples = matched
        .iter()
        .zip(&aligned)
        .enumerate()
        .map(|(k, (m, a))| {
            let error = (a.translation.vector - m.gt.translation.vector).norm();
            Sample {
                t: time(k, m.stamp_secs),
                p: xyz(a),
                truth: Some(xyz(&m.gt)),
                error: Some(error),
            }
        })
        .collect();
    (samples, est_path)
}

/// Every sample at least `min_step` (m, in x-y) from the previous one kept, plus the last:
/// thick lines through sub-pixel steps come out dashed.
fn thinned(samples: &[Sample], min_step: f64) -> Vec<&Sample> {
    let mut kept: Vec<&Sample> = Vec::with_capacity(samples.len());
    for (k, s) in samples.iter().enumerate() {
        let far = kept.last().is_none_or(|last| {
            (last.p[0] - s.p[0]).hypot(last.p[1] - s.p[1]) >= min_step
                || truth_gap(last, s) >= min_step
        });
        if far || k + 1 == samples.len() {
            kept.push(s);
        }
    }
    kept
}

fn truth_gap(a: &Sample, b: &Sample) -> f64 {
    match (a.truth, b.truth) {
        (Some(p), Some(q)) => (p[0] - q[0]).hypot(p[1] - q[1]),
        _ => 0.0,
    }
}

fn max_error(samples: &[Sample]) -> f64 {
    samples.iter().filter_map(|s| s.error).fold(0.0, f64::max)
}

fn colour_of(s: &Sample, max_error: f64) -> RGBColor {
    s.error
        .map_or(RGBColor(30, 90, 200), |e| turbo(e, 0.0, max_error))
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
type DrawResult =
    Result<(), DrawingAreaErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>>;

fn top_view(
    area: &Area,
    samples: &[Sample],
    est_path: &[(f64, f64)],
    options: &PlotOptions,
) -> DrawResult {
    let all = || {
        samples
            .iter()
            .flat_map(|s| std::iter::once(s.p).chain(s.truth))
            .map(|p| (p[0], p[1]))
            .chain(est_path.iter().copied())
    };
    let x = padded_range(all().map(|p| p.0), 0.05, 1.0);
    let y = padded_range(all().map(|p| p.1), 0.05, 1.0);
    let (w, h) = area.dim_in_pixel();
    let (x, y) = equal_aspect(
        x,
        y,
        w.saturating_sub(80).max(1),
        h.saturating_sub(80).max(1),
    );
    let title = match samples.iter().any(|s| s.error.is_some()) {
        true => {
            "Top view: estimate (colour = position error) over ground truth (grey); o start, ▲ end"
        }
        false => "Top view: estimate (no ground truth); o start, ▲ end",
    };
    let mut chart = chart(area, options, title, x, y)?;
    mesh(&mut chart, options, "x (m)", "y (m)")?;
    let all_samples = samples;
    let samples = thinned(samples, 2.0 * (x.1 - x.0) / w.max(1) as f64);
    let truth: Vec<(f64, f64)> = samples
        .iter()
        .filter_map(|s| s.truth)
        .map(|p| (p[0], p[1]))
        .collect();
    chart.draw_series(segments(&truth, TRUTH.stroke_width(2)))?;
    chart.draw_series(segments(est_path, RGBColor(120, 160, 230).stroke_width(1)))?;
    let max_e = max_error(all_samples);
    chart.draw_series(samples.windows(2).map(|w| {
        let c = colour_of(w[1], max_e);
        PathElement::new(
            vec![(w[0].p[0], w[0].p[1]), (w[1].p[0], w[1].p[1])],
            c.stroke_width(3),
        )
    }))?;
    let start = (samples[0].p[0], samples[0].p[1]);
    chart.draw_series(std::iter::once(Circle::new(
        start,
        6,
        BLACK.stroke_width(2),
    )))?;
    let end = samples.last().map(|s| (s.p[0], s.p[1])).unwrap_or(start);
    chart.draw_series(std::iter::once(TriangleMarker::new(end, 7, BLACK.filled())))?;
    Ok(())
}

fn height_plot(area: &Area, samples: &[Sample], options: &PlotOptions) -> DrawResult {
    let t = padded_range(samples.iter().map(|s| s.t), 0.0, 1e-3);
    let z = padded_range(
        samples
            .iter()
            .flat_map(|s| std::iter::once(s.p[2]).chain(s.truth.map(|p| p[2]))),
        0.1,
        0.5,
    );
    let mut chart = chart(
        area,
        options,
        "Height over time: estimate (colour), ground truth (grey)",
        t,
        z,
    )?;
    mesh(&mut chart, options, time_label(samples), "z (m)")?;
    let truth: Vec<(f64, f64)> = samples
        .iter()
        .filter_map(|s| s.truth.map(|p| (s.t, p[2])))
        .collect();
    chart.draw_series(segments(&truth, TRUTH.stroke_width(2)))?;
    let max_e = max_error(samples);
    chart.draw_series(samples.windows(2).map(|w| {
        PathElement::new(
            vec![(w[0].t, w[0].p[2]), (w[1].t, w[1].p[2])],
            colour_of(&w[1], max_e).stroke_width(2),
        )
    }))?;
    Ok(())
}

fn error_plot(area: &Area, samples: &[Sample], options: &PlotOptions) -> DrawResult {
    let errors: Vec<f64> = samples.iter().filter_map(|s| s.error).collect();
    let ate = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
    let t = padded_range(samples.iter().map(|s| s.t), 0.0, 1e-3);
    let max_e = max_error(samples);
    let title = format!("Position error after alignment (ATE RMSE {ate:.3} m, max {max_e:.3} m)");
    let mut chart = chart(area, options, &title, t, (0.0, (max_e * 1.1).max(1e-3)))?;
    mesh(&mut chart, options, time_label(samples), "error (m)")?;
    chart.draw_series(samples.windows(2).filter_map(|w| {
        let (a, b) = (w[0].error?, w[1].error?);
        Some(PathElement::new(
            vec![(w[0].t, a), (w[1].t, b)],
            turbo(b, 0.0, max_e).stroke_width(2),
        ))
    }))?;
    chart.draw_series(std::iter::once(PathElement::new(
        vec![(t.0, ate), (t.1, ate)],
        BLACK.stroke_width(1),
    )))?;
    Ok(())
}

fn time_label(samples: &[Sample]) -> &'static str {
    if samples.len() > 1 && samples.iter().all(|s| s.t.fract() == 0.0) {
        "pose index"
    } else {
        "time (s)"
    }
}
