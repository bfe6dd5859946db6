//! The experiment's outputs: a row per type × distance × motion, the markdown tables, the
//! per-trial CSV and the picture.

use std::fmt::Write as _;
use std::path::Path;

use super::obstacles::ObstacleKind;
use super::trial::TrialResult;
use super::{CHECKPOINT_NAMES, CHECKPOINT_SCANS, DetectionReport, Motion};
use crate::app::RunError;
use crate::math::stats::percentile;
use crate::plot::{Curve, Panel, PlotOptions, SharedAxes, panels_png};

const CHECKPOINTS: usize = CHECKPOINT_SCANS.len();

/// One cell of the table: the trials of one type, distance and motion.
#[derive(Clone, Debug, PartialEq)]
pub struct DetectionRow {
    /// The obstacle.
    pub kind: ObstacleKind,
    /// Nominal horizontal distance (m).
    pub distance_m: f64,
    /// Hovering or passing.
    pub motion: Motion,
    /// Trials.
    pub trials: usize,
    /// Trials in which the obstacle was detected, per checkpoint.
    pub detected: [usize; CHECKPOINTS],
    /// Median over the detected trials of the centre error (m), per checkpoint.
    pub centre_error_m: [Option<f64>; CHECKPOINTS],
    /// Median over the detected trials of the range error (m), per checkpoint.
    pub range_error_m: [Option<f64>; CHECKPOINTS],
    /// Median edge (m) of the nearest obstacle cell's level over the detected trials.
    pub cell_m: [Option<f64>; CHECKPOINTS],
    /// Mean spurious cells a trial, per checkpoint.
    pub spurious_mean: [f64; CHECKPOINTS],
    /// Median pose error (m) over all trials, per checkpoint.
    pub pose_error_m: [Option<f64>; CHECKPOINTS],
    /// Scans the pipeline refused, over all trials.
    pub scans_refused: usize,
}

impl DetectionRow {
    /// The row of `trials` (all of one type, distance and motion; not empty).
    pub fn of(trials: &[TrialResult]) -> Self {
        let first = trials.first();
        let median_of = |c: usize, f: &dyn Fn(&super::Sighting) -> Option<f64>| {
            let v: Vec<f64> = trials.iter().filter_map(|t| f(&t.sightings[c])).collect();
            percentile(&v, 50.0)
        };
        Self {
            kind: first.map_or(ObstacleKind::Wall, |t| t.kind),
            distance_m: first.map_or(0.0, |t| t.distance_m),
            motion: first.map_or(Motion::Hover, |t| t.motion),
            trials: trials.len(),
            detected: std::array::from_fn(|c| {
                trials.iter().filter(|t| t.sightings[c].detected).count()
            }),
            centre_error_m: std::array::from_fn(|c| median_of(c, &|s| s.centre_error_m)),
            range_error_m: std::array::from_fn(|c| median_of(c, &|s| s.range_error_m)),
            cell_m: std::array::from_fn(|c| median_of(c, &|s| s.cell_m)),
            spurious_mean: std::array::from_fn(|c| {
                let sum: usize = trials.iter().map(|t| t.sightings[c].spurious_cells).sum();
                sum as f64 / trials.len().max(1) as f64
            }),
            pose_error_m: std::array::from_fn(|c| median_of(c, &|s| Some(s.pose_error_m))),
            scans_refused: trials.iter().map(|t| t.scans_refused).sum(),
        }
    }

    /// The detection probability at checkpoint `c` (0 with no trials).
    pub fn probability(&self, c: usize) -> f64 {
        self.detected[c] as f64 / self.trials.max(1) as f64
    }
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "–".to_owned(), |v| format!("{v:.digits$}"))
}

/// The compact table (the README's): per type and distance, the probabilities of both motions
/// at every checkpoint and the centre error after the last one, with the cell edge.
pub fn compact_markdown(report: &DetectionReport) -> String {
    let mut out = String::new();
    let n = report.rows.first().map_or(0, |r| r.trials);
    let last = CHECKPOINTS - 1;
    let _ = writeln!(
        out,
        "P(detected) after {} ({n} trials a cell); error = distance from the centre of the \
         obstacle cell nearest the sensor to the true surface after {} → {} (median of the \
         detected trials), and that cell's edge after {}.\n",
        CHECKPOINT_NAMES.join(" / "),
        CHECKPOINT_NAMES[0],
        CHECKPOINT_NAMES[last],
        CHECKPOINT_NAMES[last]
    );
    let _ = writeln!(
        out,
        "| obstacle | d (m) | hover P | passing P | hover error (m) / cell (m) | passing error (m) / cell (m) |"
    );
    let _ = writeln!(out, "|---|---:|---|---|---|---|");
    let mut rows = report.rows.iter().peekable();
    while let Some(row) = rows.next() {
        let other = rows.next_if(|r| r.kind == row.kind && r.distance_m == row.distance_m);
        let (hover, passing) = match (row.motion, other) {
            (Motion::Hover, o) => (Some(row), o),
            (Motion::Passing, o) => (o, Some(row)),
        };
        let probs = |r: Option<&DetectionRow>| {
            r.map_or_else(
                || "–".to_owned(),
                |r| {
                    (0..CHECKPOINTS)
                        .map(|c| format!("{:.2}", r.probability(c)))
                        .collect::<Vec<_>>()
                        .join(" / ")
                },
            )
        };
        let error = |r: Option<&DetectionRow>| {
            r.map_or_else(
                || "–".to_owned(),
                |r| {
                    format!(
                        "{} → {} / {}",
                        opt(r.centre_error_m[0], 2),
                        opt(r.centre_error_m[last], 2),
                        opt(r.cell_m[last], 1)
                    )
                },
            )
        };
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} |",
            row.kind,
            row.distance_m,
            probs(hover),
            probs(passing),
            error(hover),
            error(passing)
        );
    }
    out
}

/// The full table: one line per row with every figure.
pub fn full_markdown(report: &DetectionReport) -> String {
    let mut out = String::new();
    let last = CHECKPOINTS - 1;
    let checkpoints: Vec<String> = CHECKPOINT_NAMES.iter().map(|c| format!("P {c}")).collect();
    let _ = writeln!(
        out,
        "| obstacle | d (m) | motion | trials | {} | cell (m) | centre error (m) | range error (m) | spurious cells | pose error (cm) | refused scans |",
        checkpoints.join(" | ")
    );
    let _ = writeln!(
        out,
        "|---|---:|---|---:|{}---:|---:|---:|---:|---:|---:|",
        "---:|".repeat(CHECKPOINTS)
    );
    for r in &report.rows {
        let probs: Vec<String> = (0..CHECKPOINTS)
            .map(|c| format!("{:.2}", r.probability(c)))
            .collect();
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {:.1} | {} | {} |",
            r.kind,
            r.distance_m,
            r.motion,
            r.trials,
            probs.join(" | "),
            opt(r.cell_m[last], 1),
            opt(r.centre_error_m[last], 2),
            opt(r.range_error_m[last], 2),
            r.spurious_mean[last],
            opt(r.pose_error_m[last].map(|m| m * 100.0), 1),
            r.scans_refused
        );
    }
    out
}

/// Every trial and checkpoint as CSV.
pub fn trials_csv(report: &DetectionReport) -> String {
    let mut out = String::from(
        "obstacle,distance_m,motion,trial,scans,detected,centre_error_m,range_error_m,cell_m,spurious_cells,pose_error_m,scans_refused\n",
    );
    let cell = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.4}"));
    for t in &report.trials {
        for (s, scans) in t.sightings.iter().zip(CHECKPOINT_SCANS) {
            let _ = writeln!(
                out,
                "{},{},{},{},{},{},{},{},{},{},{:.4},{}",
                t.kind,
                t.distance_m,
                t.motion,
                t.trial,
                scans,
                u8::from(s.detected),
                cell(s.centre_error_m),
                cell(s.range_error_m),
                cell(s.cell_m),
                s.spurious_cells,
                s.pose_error_m,
                t.scans_refused
            );
        }
    }
    out
}

/// The picture: a panel per obstacle type, P(detected) against distance (log scale), a curve
/// per checkpoint and motion (hover solid, passing thin).
pub fn detection_png(path: &Path, report: &DetectionReport) -> Result<(), RunError> {
    let mut kinds: Vec<ObstacleKind> = report.rows.iter().map(|r| r.kind).collect();
    kinds.dedup();
    let panels: Vec<Panel> = kinds
        .iter()
        .map(|&kind| {
            let rows: Vec<&DetectionRow> = report.rows.iter().filter(|r| r.kind == kind).collect();
            let mut curves = Vec::new();
            for motion in Motion::ALL {
                for (c, name) in CHECKPOINT_NAMES.iter().enumerate() {
                    let points: Vec<(f64, f64)> = rows
                        .iter()
                        .filter(|r| r.motion == motion)
                        .map(|r| (r.distance_m, r.probability(c)))
                        .collect();
                    if !points.is_empty() {
                        curves.push(Curve {
                            label: format!("{motion}, {name}"),
                            points,
                            colour: c,
                            solid: motion == Motion::Hover,
                        });
                    }
                }
            }
            Panel {
                title: kind.to_string(),
                curves,
            }
        })
        .collect();
    let distances = report.rows.iter().map(|r| r.distance_m);
    let (lo, hi) = distances.fold((f64::INFINITY, 0.0_f64), |(lo, hi), d| {
        (lo.min(d), hi.max(d))
    });
    let axes = SharedAxes {
        x_label: "distance (m)".into(),
        y_label: "P(detected)".into(),
        x_range: (lo / 1.15, hi * 1.15),
        y_range: (-0.03, 1.03),
        log_x: true,
        columns: 3,
    };
    let options = PlotOptions::sized(1500, 900);
    panels_png(path, &panels, &axes, &options)?;
    Ok(())
}

/// Writes `table.md` (compact and full tables), `trials.csv` and `detection.png` into `dir`
/// (created if missing) and returns the markdown.
pub fn write_outputs(dir: &Path, report: &DetectionReport) -> Result<String, RunError> {
    std::fs::create_dir_all(dir).map_err(|e| RunError::io(dir, e))?;
    let markdown = format!(
        "{}\nEvery row (errors, spurious cells and pose error after {}):\n\n{}",
        compact_markdown(report),
        CHECKPOINT_NAMES[CHECKPOINTS - 1],
        full_markdown(report)
    );
    let write = |name: &str, text: &str| {
        let path = dir.join(name);
        std::fs::write(&path, text).map_err(|e| RunError::io(&path, e))
    };
    write("table.md", &markdown)?;
    write("trials.csv", &trials_csv(report))?;
    detection_png(&dir.join("detection.png"), report)?;
    Ok(markdown)
}
