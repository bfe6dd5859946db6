//! Offline odometry over a folder of frames (`egomap run`): a PCD/KITTI folder, or a dataset
//! written by `egomap sim` (`frames/`, `gt.tum`, `odom.tum`).

use std::path::{Path, PathBuf};

use crate::Config;
use crate::eval::{Matched, Metrics, TimeStats};
use crate::io::IoError;
use crate::io::frames::{frame_index, list_frames, read_frame};
use crate::io::poses::{PoseFormat, StampedPose, read_poses, write_tum};
use crate::math::Pose;
use crate::pipeline::{LocalMapper, PoseEstimate, ProcessError};
use crate::plot::{MapCell, PlotError, map_png, trajectory_png};
use crate::scan::OdomSample;

/// Frame spacing assumed when neither the folder nor the ground truth gives times (s).
pub const DEFAULT_FRAME_PERIOD_SECS: f64 = 0.1;

/// Why an offline run could not be done.
#[derive(Debug, thiserror::Error)]
pub enum OfflineError {
    /// Reading the input or the ground truth failed.
    #[error(transparent)]
    Io(#[from] IoError),
    /// Drawing a picture failed.
    #[error("{0}")]
    Plot(String),
    /// Writing an output failed.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
}

/// An input sequence: frames, a time for each, optional odometry and ground truth.
#[derive(Clone, Debug, Default)]
pub struct Sequence {
    /// Frame files in order.
    pub frames: Vec<PathBuf>,
    /// Stamp of each frame (s).
    pub stamps: Vec<f64>,
    /// Odometry prior samples (may be empty).
    pub odom: Vec<OdomSample>,
    /// Ground-truth pose of each frame, when known.
    pub truth: Vec<Option<Pose>>,
}

/// Everything an offline run produced.
#[derive(Debug, Default)]
pub struct OfflineRun {
    /// Accepted estimates, in order.
    pub estimates: Vec<PoseEstimate>,
    /// Failed scans with their reason.
    pub failures: Vec<(PathBuf, ProcessError)>,
    /// Frames that could not be read.
    pub unreadable: Vec<(PathBuf, IoError)>,
    /// The metrics written to `metrics.json`.
    pub metrics: Metrics,
    /// Estimate and ground truth of the frames that have both.
    pub matched: Vec<Matched>,
    /// Ground truth of every frame that has one (for the pictures).
    pub truth: Vec<StampedPose>,
    /// The final map.
    pub map: Option<crate::map::MultiResMap>,
}

/// Opens `input`: a sim dataset (`frames/` + `gt.tum` [+ `odom.tum`]) or a folder of frames,
/// with optional ground truth `gt`.
pub fn open_sequence(input: &Path, gt: Option<(&Path, PoseFormat)>) -> Result<Sequence, IoError> {
    let sim_frames = input.join("frames");
    let is_sim = sim_frames.is_dir() && input.join("gt.tum").is_file();
    let frames = list_frames(if is_sim { &sim_frames } else { input })?;
    let sim_gt = input.join("gt.tum");
    let gt = gt.or(is_sim.then_some((sim_gt.as_path(), PoseFormat::Tum)));
    let truth_poses = gt
        .map(|(p, f)| read_poses(p, f).map(|v| (v, f)))
        .transpose()?;
    let stamps = frame_stamps(&frames, truth_poses.as_ref(), is_sim);
    let truth = match &truth_poses {
        Some((poses, format)) => match_truth(&frames, &stamps, poses, *format),
        None => vec![None; frames.len()],
    };
    let odom_path = input.join("odom.tum");
    let odom = if is_sim && odom_path.is_file() {
        read_poses(&odom_path, PoseFormat::Tum)?
            .into_iter()
            .filter_map(|p| {
                Some(OdomSample {
                    stamp_secs: p.stamp_secs?,
                    odom_from_sensor: p.world_from_sensor,
                })
            })
            .collect()
    } else {
        Vec::new()
    };
    Ok(Sequence {
        frames,
        stamps,
        odom,
        truth,
    })
}

/// Frame times: the sim dataset's ground truth in order, BALM's per pose index, else a period.
fn frame_stamps(
    frames: &[PathBuf],
    truth: Option<&(Vec<StampedPose>, PoseFormat)>,
    is_sim: bool,
) -> Vec<f64> {
    let fallback = |i: usize| i as f64 * DEFAULT_FRAME_PERIOD_SECS;
    frames
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let stamp = match truth {
                Some((poses, PoseFormat::Tum)) if is_sim => poses.get(i).and_then(|p| p.stamp_secs),
                Some((poses, PoseFormat::Balm)) => frame_index(f)
                    .and_then(|k| poses.get(k as usize))
                    .and_then(|p| p.stamp_secs),
                _ => None,
            };
            stamp.unwrap_or_else(|| fallback(i))
        })
        .collect()
}

/// The ground-truth pose of each frame: TUM by time (within 5 ms), KITTI and BALM by the number
/// in the file name (KITTI by order when a name has none).
fn match_truth(
    frames: &[PathBuf],
    stamps: &[f64],
    poses: &[StampedPose],
    format: PoseFormat,
) -> Vec<Option<Pose>> {
    frames
        .iter()
        .enumerate()
        .map(|(i, f)| match format {
            PoseFormat::Tum => poses
                .iter()
                .filter_map(|p| Some((p.stamp_secs?, p.world_from_sensor)))
                .min_by(|a, b| (a.0 - stamps[i]).abs().total_cmp(&(b.0 - stamps[i]).abs()))
                .filter(|(t, _)| (t - stamps[i]).abs() < 5e-3)
                .map(|(_, p)| p),
            PoseFormat::Kitti | PoseFormat::Balm => {
                let k = frame_index(f).map_or(i, |k| k as usize);
                poses.get(k).map(|p| p.world_from_sensor)
            }
        })
        .collect()
}

/// Runs the pipeline over `sequence`; `on_scan(i)` is called after each frame.
pub fn run_sequence(
    sequence: &Sequence,
    config: &Config,
    mut on_scan: impl FnMut(usize),
) -> OfflineRun {
    let mut mapper = LocalMapper::new(config);
    let mut run = OfflineRun::default();
    let (mut points, mut totals, mut reg_map) = (Vec::new(), Vec::new(), Vec::new());
    let mut odom_from = 0;
    for (i, path) in sequence.frames.iter().enumerate() {
        let until = sequence.stamps.get(i + 1).copied().unwrap_or(f64::INFINITY);
        let odom_to =
            odom_from + sequence.odom[odom_from..].partition_point(|s| s.stamp_secs <= until);
        let odom = &sequence.odom[odom_from..odom_to];
        odom_from = odom_to;
        let cloud = match read_frame(path) {
            Ok(c) => c,
            Err(e) => {
                run.unreadable.push((path.clone(), e));
                on_scan(i);
                continue;
            }
        };
        let scan = cloud.into_scan(i as u64, sequence.stamps[i]);
        points.push(scan.points.len());
        match mapper.process(&scan, odom) {
            Ok(e) => {
                totals.push(e.timings.total_secs * 1e3);
                reg_map.push((e.timings.register_secs + e.timings.update_map_secs) * 1e3);
                if let Some(gt) = sequence.truth[i] {
                    let stamp_secs = Some(sequence.stamps[i]);
                    run.matched.push(Matched {
                        stamp_secs,
                        est: e.world_from_sensor,
                        gt,
                    });
                }
                run.estimates.push(e);
            }
            Err(e) => run.failures.push((path.clone(), e)),
        }
        on_scan(i);
    }
    let failed = run.failures.len() + run.unreadable.len();
    let metrics = Metrics {
        register_and_update_ms: Some(TimeStats::of(&reg_map)),
        ..Metrics::from_run(sequence.frames.len(), failed, &points, &totals)
    };
    run.metrics = metrics.with_ground_truth(&run.matched);
    run.truth = (sequence.stamps.iter().zip(&sequence.truth))
        .filter_map(|(&t, gt)| {
            gt.map(|pose| StampedPose {
                stamp_secs: Some(t),
                world_from_sensor: pose,
            })
        })
        .collect();
    run.map = Some(mapper.map().clone());
    run
}

/// Writes `trajectory.tum` and `metrics.json` into `out` (created if missing).
pub fn write_outputs(out: &Path, run: &OfflineRun) -> Result<(), OfflineError> {
    let write_err = |path: PathBuf| move |source| OfflineError::Write { path, source };
    std::fs::create_dir_all(out).map_err(write_err(out.to_owned()))?;
    let poses: Vec<StampedPose> = run
        .estimates
        .iter()
        .map(|e| StampedPose {
            stamp_secs: Some(e.stamp_secs),
            world_from_sensor: e.world_from_sensor,
        })
        .collect();
    let tum = out.join("trajectory.tum");
    write_tum(&tum, &poses).map_err(write_err(tum.clone()))?;
    let json = out.join("metrics.json");
    let text = serde_json::to_string_pretty(&run.metrics).unwrap_or_default();
    std::fs::write(&json, text + "\n").map_err(write_err(json.clone()))?;
    let picture_err = |e: PlotError| OfflineError::Plot(e.to_string());
    let truth = (!run.truth.is_empty()).then_some(run.truth.as_slice());
    trajectory_png(&out.join("trajectory.png"), &poses, truth).map_err(picture_err)?;
    if let Some(map) = &run.map {
        let estimate: Vec<Pose> = poses.iter().map(|p| p.world_from_sensor).collect();
        map_png(&out.join("map.png"), &occupied_cells(map), &estimate).map_err(picture_err)?;
    }
    Ok(())
}

/// The occupied cells of every level for `map.png`, a coarse cell only where no finer level
/// covers its centre (the finest level holding a place answers for it, as queries do).
pub fn occupied_cells(map: &crate::map::MultiResMap) -> Vec<MapCell> {
    let finer_covers = |level: usize, p: &nalgebra::Vector3<f64>| {
        (0..level).any(|finer| map.contains_key(finer, map.cell_key(finer, p)))
    };
    (0..map.num_levels())
        .flat_map(|level| {
            map.occupied_cells(level)
                .into_iter()
                .map(move |c| (level, c))
        })
        .filter(|(level, c)| !finer_covers(*level, &c.centre))
        .map(|(_, c)| MapCell {
            center: c.centre,
            size: c.size,
        })
        .collect()
}
