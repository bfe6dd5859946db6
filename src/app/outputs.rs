//! The files of a run (`trajectory.tum`, `metrics.json`, `trajectory.png`, `map.png`) and what
//! they are made of: the [`RunLog`] every runner fills (the offline runner, the demo), one
//! `metrics.json` builder and one rule for the cells of `map.png`.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use super::RunError;
use super::source::GroundTruth;
use crate::eval::{MAX_DT_SECS, Metrics, TimeStats, match_poses};
use crate::map::MultiResMap;
use crate::math::Pose;
use crate::pipeline::{PoseEstimate, PoseSource, ProcessError, StageTimings};
use crate::plot::{MapCell, map_png, trajectory_png};
use crate::trajectory::StampedPose;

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

/// The cells of `map.png`: the occupied cells of every level, a coarse one only where no finer
/// level holds a cell at its centre (the finest level holding a place answers for it, as the
/// queries do), coarsest first so that finer cells are drawn over them.
pub fn map_cells(map: &MultiResMap) -> Vec<MapCell> {
    map_cells_in(map, None)
}

/// [`map_cells`] of a height slice: only the cells whose centre lies in `[z_min, z_max]` (m,
/// world frame), e.g. between floor and ceiling so that walls show from above; `None`: every
/// height.
pub fn map_cells_in(map: &MultiResMap, slice: Option<(f64, f64)>) -> Vec<MapCell> {
    let in_slice = |c: &crate::map::OccupiedCell| in_slice(slice, c.centre.z);
    let finer_holds = |level: usize, p: &nalgebra::Vector3<f64>| {
        (0..level).any(|finer| map.contains_key(finer, map.cell_key(finer, p)))
    };
    (0..map.num_levels())
        .rev()
        .flat_map(|level| {
            map.occupied_cells(level)
                .into_iter()
                .map(move |c| (level, c))
        })
        .filter(|(level, c)| !finer_holds(*level, &c.centre) && in_slice(c))
        .map(|(_, c)| MapCell {
            center: c.centre,
            size: c.size,
        })
        .collect()
}

/// `true` when the height `z` (m, world frame) lies in `slice` (`[z_min, z_max]`; `None`: every
/// height).
fn in_slice(slice: Option<(f64, f64)>, z: f64) -> bool {
    slice.is_none_or(|(lo, hi)| (lo..=hi).contains(&z))
}

/// The cells of `map_global.png`: each point of the global map (voxel centroids, world frame)
/// as a cell of edge `voxel_m`, only those in the height `slice` as [`map_cells_in`] takes them.
pub(crate) fn point_cells(
    points_in_world: &[nalgebra::Vector3<f64>],
    voxel_m: f64,
    slice: Option<(f64, f64)>,
) -> Vec<MapCell> {
    (points_in_world.iter())
        .filter(|p| in_slice(slice, p.z))
        .map(|&center| MapCell {
            center,
            size: voxel_m,
        })
        .collect()
}

/// What a run did, scan by scan: everything its outputs and its summary are made of.
#[derive(Debug, Default)]
pub(crate) struct RunLog {
    /// `world_from_sensor` of every accepted scan.
    pub(crate) trajectory: Vec<StampedPose>,
    /// Points of every scan read.
    pub(crate) points: Vec<usize>,
    /// Stage times of every accepted scan.
    pub(crate) timings: Vec<StageTimings>,
    /// Processing time of every accepted scan (ms).
    pub(crate) times_ms: Vec<f64>,
    /// Where the poses came from (how registration ended, or the pose source when registration
    /// did not give the pose), with counts, in order of first appearance.
    pub(crate) terminations: Vec<(String, usize)>,
    /// Scans read.
    pub(crate) scans: usize,
    /// Why each scan that got no pose got none.
    pub(crate) failures: Vec<RunError>,
    /// Inputs that could not be read as scans, with why.
    pub(crate) skipped: Vec<RunError>,
    pub(crate) first_stamp: Option<f64>,
    pub(crate) last_stamp: f64,
}

impl RunLog {
    /// The pipeline's answer for the scan `name` of `points` points.
    pub(crate) fn add(
        &mut self,
        name: &str,
        points: usize,
        result: Result<&PoseEstimate, &ProcessError>,
    ) {
        match result {
            Ok(e) => self.accepted(
                points,
                e.stamp_secs,
                e.world_from_sensor,
                &e.timings,
                match (e.source, &e.registration) {
                    (PoseSource::Registration, Some(r)) => r.termination.name(),
                    (source, _) => source.name(),
                },
            ),
            Err(e) => self.failed(
                points,
                RunError::Process {
                    input: name.to_owned(),
                    source: e.clone(),
                },
            ),
        }
    }

    /// A scan of `points` points that got the pose `world_from_sensor`.
    pub(crate) fn accepted(
        &mut self,
        points: usize,
        stamp_secs: f64,
        world_from_sensor: Pose,
        timings: &StageTimings,
        termination: &str,
    ) {
        self.scans += 1;
        self.points.push(points);
        self.timings.push(*timings);
        self.times_ms.push(timings.total_secs * 1e3);
        match self.terminations.iter_mut().find(|(n, _)| n == termination) {
            Some((_, count)) => *count += 1,
            None => self.terminations.push((termination.to_owned(), 1)),
        }
        self.trajectory.push(StampedPose {
            stamp_secs: Some(stamp_secs),
            world_from_sensor,
        });
        self.first_stamp.get_or_insert(stamp_secs);
        self.last_stamp = stamp_secs;
    }

    /// A scan of `points` points that got no pose, and why.
    pub(crate) fn failed(&mut self, points: usize, why: RunError) {
        self.scans += 1;
        self.points.push(points);
        self.failures.push(why);
    }

    /// Sensor time from the first to the last accepted scan (s).
    pub(crate) fn sensor_secs(&self) -> f64 {
        self.first_stamp.map_or(0.0, |t| self.last_stamp - t)
    }

    /// The median of one stage over the accepted scans (ms).
    pub(crate) fn stage_median_ms(&self, stage: fn(&StageTimings) -> f64) -> f64 {
        let ms: Vec<f64> = self.timings.iter().map(|t| stage(t) * 1e3).collect();
        TimeStats::of(&ms).median
    }
}

/// The `metrics.json` of a run: the same keys for every input; the ground-truth keys when
/// `ground_truth` is given, with `gt_reason` saying why not every pose was evaluated.
pub(crate) fn metrics(log: &RunLog, ground_truth: Option<&GroundTruth>) -> Metrics {
    let register_and_update: Vec<f64> = (log.timings.iter())
        .map(|t| (t.register_secs + t.update_map_secs) * 1e3)
        .collect();
    let metrics = Metrics {
        register_and_update_ms: TimeStats::of(&register_and_update),
        ..Metrics::from_run(log.scans, log.failures.len(), &log.points, &log.times_ms)
    };
    let Some(gt) = ground_truth else {
        return metrics;
    };
    let mut reasons = Vec::new();
    let matched = match match_poses(&log.trajectory, &gt.poses, MAX_DT_SECS) {
        Ok(matched) => matched,
        Err(_) if log.trajectory.is_empty() => {
            reasons.push("no scan got a pose".to_owned());
            Vec::new()
        }
        Err(e) => {
            reasons.push(e.to_string());
            Vec::new()
        }
    };
    let unmatched = log.trajectory.len() - matched.len();
    if matched.len() * 2 < log.trajectory.len() {
        let why = format!(
            "only {} of {} estimated poses match a ground-truth pose within {MAX_DT_SECS} s: \
             are the frame times right? (frames without stamps are taken {} s apart: give \
             --frame-period or --frame-times)",
            matched.len(),
            log.trajectory.len(),
            super::source::DEFAULT_FRAME_PERIOD_SECS
        );
        tracing::warn!("{why}");
        reasons.push(why);
    } else if unmatched > 0 {
        reasons.push(format!(
            "{unmatched} of {} estimated poses have no ground-truth pose within {MAX_DT_SECS} s",
            log.trajectory.len()
        ));
    }
    reasons.extend(gt.notes.iter().cloned());
    Metrics {
        gt_reason: (!reasons.is_empty()).then(|| reasons.join("; ")),
        ..metrics.with_ground_truth(&matched)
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

/// The offline run's further files in `dir`: `trajectory.kitti` (`world_from_sensor`, 12
/// numbers a line), `trajectory_base.tum` (`world_from_base` with `[frames]`' extrinsic) and
/// `config.toml` (the configuration used, every default filled in).
pub(crate) fn write_run_files(
    dir: &Path,
    log: &RunLog,
    config: &crate::Config,
) -> Result<(), RunError> {
    write_text(&dir.join("trajectory.kitti"), |w| {
        for p in &log.trajectory {
            let m = p.world_from_sensor.to_homogeneous();
            let row = |r: usize| (0..4).map(move |c| m[(r, c)].to_string());
            let line: Vec<String> = (0..3).flat_map(row).collect();
            writeln!(w, "{}", line.join(" "))?;
        }
        Ok(())
    })?;
    let frames = &config.frames;
    let base: Vec<StampedPose> = (log.trajectory.iter())
        .map(|p| StampedPose {
            stamp_secs: p.stamp_secs,
            world_from_sensor: frames.world_from_base(&p.world_from_sensor),
        })
        .collect();
    write_text(&dir.join("trajectory_base.tum"), |w| {
        writeln!(
            w,
            "# world_from_base: the pose of {} in {} ([frames] base_from_sensor applied)",
            frames.base_frame, frames.world_frame
        )?;
        w.write_all(crate::io::poses::format_tum(&base).as_bytes())
    })?;
    let path = dir.join("config.toml");
    let text = toml::to_string_pretty(config)
        .map_err(|e| RunError::io(&path, std::io::Error::other(e)))?;
    write_text(&path, |w| {
        writeln!(
            w,
            "# the configuration of this run, every default filled in"
        )?;
        w.write_all(text.as_bytes())
    })
}

/// Writes the four files of a run into `dir` (created if missing); the pictures only when a
/// scan got a pose.
pub(crate) fn write_outputs(
    dir: &Path,
    log: &RunLog,
    ground_truth: Option<&GroundTruth>,
    cells: &[MapCell],
) -> Result<Outputs, RunError> {
    std::fs::create_dir_all(dir).map_err(|e| RunError::io(dir, e))?;
    let trajectory = dir.join("trajectory.tum");
    write_text(&trajectory, |w| {
        w.write_all(b"# world_from_sensor: the sensor's pose in the world frame, per scan\n")?;
        w.write_all(crate::io::poses::format_tum(&log.trajectory).as_bytes())
    })?;
    let metrics = metrics(log, ground_truth);
    let metrics_path = dir.join("metrics.json");
    let json = serde_json::to_string_pretty(&metrics)
        .map_err(|e| RunError::io(&metrics_path, e.into()))?;
    write_text(&metrics_path, |w| writeln!(w, "{json}"))?;
    let trajectory_png_path = dir.join("trajectory.png");
    let map_png_path = dir.join("map.png");
    if !log.trajectory.is_empty() {
        let truth = ground_truth
            .map(|gt| gt.poses.as_slice())
            .filter(|p| !p.is_empty());
        trajectory_png(&trajectory_png_path, &log.trajectory, truth)?;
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
