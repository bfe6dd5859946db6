//! `egomap run --slam`: the allocentric layer beside the offline runner. Each accepted scan may
//! become a keyframe; each keyframe looks for loop closures and the graph is optimised when one
//! is added (each optimised trajectory goes into `recording.mcap`); at the end the graph is
//! optimised once more, `trajectory_slam.tum` is written next to `trajectory.tum`,
//! `map_global.png` next to `map.png` and `metrics.json` gets a `slam` section.

use std::io::Write;
use std::path::Path;

use serde::Serialize;

use super::super::RunError;
use super::super::outputs::{RunLog, point_cells};
use super::super::source::GroundTruth;
use crate::eval::{Accuracy, MAX_DT_SECS, match_poses};
use crate::pipeline::{LocalMapper, PoseEstimate};
use crate::slam::{Keyframe, MapQuality, Slam, SlamStats, map_quality};
use crate::trajectory::StampedPose;
use crate::wire::{self, proto};

/// The `slam` section of `metrics.json`: the counters, and with ground truth the accuracy of
/// the optimised trajectory under the top-level keys' names.
#[derive(Clone, Debug, Serialize)]
pub struct SlamMetrics {
    /// Counters and times.
    #[serde(flatten)]
    pub stats: SlamStats,
    /// Optimisations that failed (the estimate kept what it had).
    pub optimisation_failures: usize,
    /// Mean map entropy and plane variance of the global map (keyframes at the optimised
    /// poses), `null` when no point had enough neighbours.
    pub map_quality: Option<MapQuality>,
    /// The same of the keyframes at their egocentric poses (the map without the graph).
    pub odometry_map_quality: Option<MapQuality>,
    /// Accuracy of `trajectory_slam.tum` (all `null` without ground truth).
    #[serde(flatten)]
    pub accuracy: Accuracy,
}

/// Points of the global map at which its quality is evaluated (an even stride).
const QUALITY_POINTS: usize = 20_000;

/// The layer during a run.
pub(super) struct RunSlam {
    slam: Slam,
    failures: usize,
}

impl RunSlam {
    pub(super) fn new(config: &crate::Config) -> Result<Self, RunError> {
        let slam = Slam::new(&config.slam, &config.map, &config.registration)?;
        Ok(Self { slam, failures: 0 })
    }

    /// The layer (for the recording).
    #[cfg(feature = "mcap")]
    pub(super) fn slam(&self) -> &Slam {
        &self.slam
    }

    /// After an accepted scan: a keyframe when due, its loop closures, an optimisation when
    /// one was added; the optimised trajectory when one ran (for the recording).
    pub(super) fn scan(
        &mut self,
        mapper: &LocalMapper,
        estimate: &PoseEstimate,
    ) -> Option<proto::GlobalTrajectory> {
        if !self.slam.wants_keyframe(&estimate.world_from_sensor) {
            return None;
        }
        let captured = Keyframe::capture(
            mapper.map(),
            estimate.stamp_secs,
            &estimate.world_from_sensor,
            &estimate.covariance,
            self.slam.config(),
        );
        let added = match captured {
            Ok(k) => self.slam.add_keyframe(k).map_err(|e| e.to_string()),
            Err(e) => {
                self.slam.count_rejected();
                Err(e.to_string())
            }
        };
        if let Err(e) = added {
            tracing::debug!("slam: scan {} gives no keyframe: {e}", estimate.seq);
            return None;
        }
        if self.slam.close_loops() > 0 {
            return self.optimise();
        }
        None
    }

    /// Optimises; the optimised trajectory, `None` when it failed (counted).
    fn optimise(&mut self) -> Option<proto::GlobalTrajectory> {
        match self.slam.optimise() {
            Ok(report) => Some(wire::trajectory_to_proto(&self.slam, 0, report.secs * 1e3)),
            Err(e) => {
                tracing::warn!("slam: optimisation failed: {e}");
                self.failures += 1;
                None
            }
        }
    }

    /// The last optimisation, at the end of the input (before [`RunSlam::finish`]); the
    /// optimised trajectory, `None` when it failed.
    pub(super) fn settle(&mut self) -> Option<proto::GlobalTrajectory> {
        self.optimise()
    }

    /// `trajectory_slam.tum`, `map_global.png` (when a scan got a pose; from the height
    /// `map_slice` as `map.png`) and the `slam` section of `metrics.json` (after
    /// [`RunSlam::settle`]).
    pub(super) fn finish(
        self,
        dir: &Path,
        log: &RunLog,
        ground_truth: Option<&GroundTruth>,
        map_slice: Option<(f64, f64)>,
    ) -> Result<(SlamMetrics, Slam), RunError> {
        let corrected = self.slam.correct(&log.trajectory);
        let path = dir.join("trajectory_slam.tum");
        let text = format!(
            "# world_from_sensor after pose-graph optimisation (egomap run --slam), per scan\n{}",
            crate::io::poses::format_tum(&corrected)
        );
        std::fs::write(&path, text).map_err(|e| RunError::io(&path, e))?;
        if !log.trajectory.is_empty() {
            self.draw(&dir.join("map_global.png"), log, &corrected, map_slice)?;
        }
        let metrics = SlamMetrics {
            stats: self.slam.stats(),
            optimisation_failures: self.failures,
            map_quality: map_quality(&self.slam.global_points(true), QUALITY_POINTS),
            odometry_map_quality: map_quality(&self.slam.global_points(false), QUALITY_POINTS),
            accuracy: accuracy(&corrected, ground_truth),
        };
        add_to_metrics(&dir.join("metrics.json"), &metrics)?;
        Ok((metrics, self.slam))
    }

    /// `map_global.png`: the global map fused at the keyframes' own voxel
    /// (`slam.keyframe_voxel_m`: the fusion coarsens nothing), the corrected trajectory over
    /// the egocentric one.
    fn draw(
        &self,
        path: &Path,
        log: &RunLog,
        corrected: &[StampedPose],
        map_slice: Option<(f64, f64)>,
    ) -> Result<(), RunError> {
        let voxel_m = self.slam.config().keyframe_voxel_m;
        let cells = point_cells(&self.slam.global_map(voxel_m), voxel_m, map_slice);
        let poses = |t: &[StampedPose]| t.iter().map(|p| p.world_from_sensor).collect::<Vec<_>>();
        let (optimised, egocentric) = (poses(corrected), poses(&log.trajectory));
        crate::plot::global_map_png(path, &cells, &optimised, &egocentric)?;
        Ok(())
    }
}

fn accuracy(trajectory: &[StampedPose], ground_truth: Option<&GroundTruth>) -> Accuracy {
    let Some(gt) = ground_truth else {
        return Accuracy::default();
    };
    match match_poses(trajectory, &gt.poses, MAX_DT_SECS) {
        Ok(matched) => Accuracy::of(&matched),
        Err(_) => Accuracy::default(),
    }
}

/// Adds `"slam": metrics` to the JSON object in `path`.
fn add_to_metrics(path: &Path, metrics: &SlamMetrics) -> Result<(), RunError> {
    let io = |e: std::io::Error| RunError::io(path, e);
    let text = std::fs::read_to_string(path).map_err(io)?;
    let mut json: serde_json::Value = serde_json::from_str(&text).map_err(|e| io(e.into()))?;
    let section = serde_json::to_value(metrics).map_err(|e| io(e.into()))?;
    if let Some(object) = json.as_object_mut() {
        object.insert("slam".into(), section);
    }
    let text = serde_json::to_string_pretty(&json).map_err(|e| io(e.into()))?;
    let mut file = std::fs::File::create(path).map_err(io)?;
    writeln!(file, "{text}").map_err(io)
}
