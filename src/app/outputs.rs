//! The files of a run: `trajectory.tum`, `metrics.json`, `trajectory.png`, `map.png`.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use super::RunError;
use super::replay::RunLog;
use crate::eval::{Metrics, match_poses};
use crate::map::MultiResMap;
use crate::plot::{MapCell, map_png, trajectory_png};
use crate::trajectory::StampedPose;

/// Largest stamp difference (s) when pairing estimates with ground truth.
const MAX_DT_SECS: f64 = 0.02;

/// The files written by a run.
#[derive(Clone, Debug, PartialEq)]
pub struct Outputs {
    /// `trajectory.tum`: `world_from_sensor` per accepted scan.
    pub trajectory: PathBuf,
    /// `metrics.json`.
    pub metrics_path: PathBuf,
    /// The metrics written there.
    pub metrics: Metrics,
    /// `trajectory.png` (not drawn when no scan got a pose).
    pub trajectory_png: PathBuf,
    /// `map.png` (not drawn when no scan got a pose).
    pub map_png: PathBuf,
}

/// The occupied cells of every level, coarsest first (so finer cells are drawn over them).
pub fn map_cells(map: &MultiResMap) -> Vec<MapCell> {
    (0..map.num_levels())
        .rev()
        .flat_map(|level| map.occupied_cells(level))
        .map(|c| MapCell {
            center: c.centre,
            size: c.size,
        })
        .collect()
}

/// The metrics of a run, with the ground-truth keys when `ground_truth` matches the estimate.
pub(crate) fn metrics(log: &RunLog, ground_truth: Option<&[StampedPose]>) -> Metrics {
    let metrics = Metrics::from_run(log.scans, log.failed, &log.points, &log.times_ms);
    match ground_truth.map(|gt| match_poses(&log.trajectory, gt, MAX_DT_SECS)) {
        Some(Ok(matched)) => metrics.with_ground_truth(&matched),
        Some(Err(e)) => {
            tracing::warn!("ground truth not used: {e}");
            metrics
        }
        None => metrics,
    }
}

fn write_text(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
) -> Result<(), RunError> {
    let file = File::create(path).map_err(|e| RunError::io(path, e))?;
    let mut out = BufWriter::new(file);
    write(&mut out)
        .and_then(|()| out.flush())
        .map_err(|e| RunError::io(path, e))
}

/// Writes the four files of a run into `dir`.
pub(crate) fn write_outputs(
    dir: &Path,
    log: &RunLog,
    ground_truth: Option<&[StampedPose]>,
    cells: &[MapCell],
) -> Result<Outputs, RunError> {
    let trajectory = dir.join("trajectory.tum");
    write_text(&trajectory, |w| {
        w.write_all(crate::io::poses::format_tum(&log.trajectory).as_bytes())
    })?;
    let metrics = metrics(log, ground_truth);
    let metrics_path = dir.join("metrics.json");
    let json = serde_json::to_string_pretty(&metrics)
        .map_err(|e| RunError::io(&metrics_path, e.into()))?;
    write_text(&metrics_path, |w| writeln!(w, "{json}"))?;
    let trajectory_png_path = dir.join("trajectory.png");
    let map_png_path = dir.join("map.png");
    // Pictures need at least one pose (a run whose every scan failed has none).
    if !log.trajectory.is_empty() {
        trajectory_png(&trajectory_png_path, &log.trajectory, ground_truth)?;
        let path: Vec<_> = log.trajectory.iter().map(|p| p.world_from_sensor).collect();
        map_png(&map_png_path, cells, &path)?;
    }
    Ok(Outputs {
        trajectory,
        metrics_path,
        metrics,
        trajectory_png: trajectory_png_path,
        map_png: map_png_path,
    })
}
