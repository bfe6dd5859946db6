//! Offline processing (`egomap run`, `egomap replay`): scans through the pipeline, at full
//! speed or at a chosen rate, into `trajectory.tum`, `metrics.json`, `trajectory.png`,
//! `map.png` and optionally a recording with the map and trajectory for Foxglove.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use super::RunError;
use super::outputs::{self, Outputs};
use super::source::ScanInput;
use crate::Config;
use crate::io::mcap::record::{Entry, Recorder, RecorderConfig, RecorderStats};
use crate::math::Pose;
use crate::pipeline::{LocalMapper, PoseEstimate, ProcessError};
use crate::trajectory::StampedPose;

/// How an offline run goes.
#[derive(Clone, Debug, PartialEq)]
pub struct RunOptions {
    /// Output folder (created if missing).
    pub out_dir: PathBuf,
    /// Also write `out_dir/recording.mcap` (scans, poses, Foxglove map and trajectory).
    pub record: bool,
    /// How the recording is written.
    pub recorder: RecorderConfig,
    /// Period of the Foxglove map clouds in the recording (s of sensor time).
    pub map_period_secs: f64,
    /// Name of the sensor frame.
    pub sensor_frame: String,
    /// Playback rate (1 = recorded speed); `None`: as fast as the pipeline goes.
    pub rate: Option<f64>,
}

impl RunOptions {
    /// Full speed into `out_dir`, with a recording.
    pub fn new(out_dir: &Path) -> Self {
        Self {
            out_dir: out_dir.to_owned(),
            record: true,
            recorder: RecorderConfig::default(),
            map_period_secs: 1.0,
            sensor_frame: "sensor".into(),
            rate: None,
        }
    }
}

/// What a run produced.
#[derive(Debug)]
pub struct RunSummary {
    /// The estimated `world_from_sensor` of every accepted scan, stamped.
    pub trajectory: Vec<StampedPose>,
    /// The files written.
    pub outputs: Outputs,
    /// The recording's statistics, when one was written.
    pub recording: Option<RecorderStats>,
    /// Wall-clock time of the processing (s), outputs excluded.
    pub wall_secs: f64,
    /// Sensor time covered by the scans (s).
    pub sensor_secs: f64,
    /// Inputs that could not be read (bad messages), with why.
    pub read_errors: Vec<String>,
}

/// Accumulates what a run needs for its outputs.
#[derive(Default)]
pub(crate) struct RunLog {
    pub(crate) trajectory: Vec<StampedPose>,
    pub(crate) points: Vec<usize>,
    pub(crate) times_ms: Vec<f64>,
    pub(crate) scans: usize,
    pub(crate) failed: usize,
    pub(crate) first_stamp: Option<f64>,
    pub(crate) last_stamp: f64,
}

impl RunLog {
    pub(crate) fn add(&mut self, points: usize, result: &Result<PoseEstimate, ProcessError>) {
        match result {
            Ok(e) => self.accepted(
                points,
                e.stamp_secs,
                e.world_from_sensor,
                e.timings.total_secs * 1e3,
            ),
            Err(_) => self.failed(points),
        }
    }

    /// A scan of `points` points that got the pose `world_from_sensor` in `time_ms`.
    pub(crate) fn accepted(
        &mut self,
        points: usize,
        stamp_secs: f64,
        world_from_sensor: Pose,
        time_ms: f64,
    ) {
        self.scans += 1;
        self.points.push(points);
        self.times_ms.push(time_ms);
        self.trajectory.push(StampedPose {
            stamp_secs: Some(stamp_secs),
            world_from_sensor: world_from_sensor,
        });
        self.first_stamp.get_or_insert(stamp_secs);
        self.last_stamp = stamp_secs;
    }

    /// A scan of `points` points that got no pose.
    pub(crate) fn failed(&mut self, points: usize) {
        self.scans += 1;
        self.points.push(points);
        self.failed += 1;
    }

    pub(crate) fn sensor_secs(&self) -> f64 {
        self.first_stamp.map_or(0.0, |t| self.last_stamp - t)
    }
}

/// Records one processed scan: the scan, its estimate (ours and Foxglove's) and, once per
/// `map_period_secs`, the map clouds.
pub(crate) struct RunRecorder {
    pub(crate) recorder: Recorder,
    pub(crate) sensor_frame: String,
    pub(crate) map_period_secs: f64,
    pub(crate) last_map: f64,
}

impl RunRecorder {
    pub(crate) fn scan(
        &mut self,
        mapper: &LocalMapper,
        input: &ScanInput,
        result: &Result<PoseEstimate, ProcessError>,
    ) {
        for sample in &input.odom {
            self.recorder
                .record_blocking(Entry::Odometry(Box::new(sample.into())));
        }
        let scan = Arc::new(input.scan.clone());
        self.recorder.record_blocking(Entry::Scan {
            scan,
            frame_id: self.sensor_frame.clone(),
        });
        let Ok(estimate) = result else { return };
        let mut wire = crate::server::pose_to_proto(estimate);
        wire.child_frame_id.clone_from(&self.sensor_frame);
        self.recorder.record_blocking(Entry::Pose(Box::new(wire)));
        let stamp = estimate.stamp_secs;
        for entry in crate::wire::foxglove::pose_entries(
            stamp,
            &estimate.world_from_sensor,
            &self.sensor_frame,
        ) {
            self.recorder.record_blocking(entry);
        }
        if stamp - self.last_map >= self.map_period_secs {
            self.map(mapper, stamp);
        }
    }

    pub(crate) fn map(&mut self, mapper: &LocalMapper, stamp: f64) {
        for entry in crate::wire::foxglove::map_entries(mapper.map(), stamp) {
            self.recorder.record_blocking(entry);
        }
        self.last_map = stamp;
    }
}

/// Waits until `stamp` is due at `rate` (sensor seconds per wall second) since `start`.
fn pace(rate: Option<f64>, start: Instant, first_stamp: f64, stamp: f64) {
    let Some(rate) = rate else { return };
    let due = (stamp - first_stamp) / rate;
    let now = start.elapsed().as_secs_f64();
    if due > now {
        std::thread::sleep(std::time::Duration::from_secs_f64(due - now));
    }
}

/// Runs `inputs` through a fresh pipeline of `config` and writes the outputs into
/// `options.out_dir`; `ground_truth` (when known) is evaluated against.
pub fn run_offline<E: std::fmt::Display>(
    config: &Config,
    inputs: impl Iterator<Item = Result<ScanInput, E>>,
    ground_truth: Option<&[StampedPose]>,
    options: &RunOptions,
) -> Result<RunSummary, RunError> {
    std::fs::create_dir_all(&options.out_dir).map_err(|e| RunError::io(&options.out_dir, e))?;
    let mut recorder = match options.record {
        true => Some(RunRecorder {
            recorder: Recorder::create(&options.out_dir.join("recording.mcap"), &options.recorder)?,
            sensor_frame: options.sensor_frame.clone(),
            map_period_secs: options.map_period_secs,
            last_map: f64::NEG_INFINITY,
        }),
        false => None,
    };
    let mut mapper = LocalMapper::new(config);
    let mut log = RunLog::default();
    let mut read_errors = Vec::new();
    let start = Instant::now();
    let mut first_input_stamp = None;
    for input in inputs {
        let input = match input {
            Ok(input) => input,
            Err(e) => {
                read_errors.push(e.to_string());
                continue;
            }
        };
        let first = *first_input_stamp.get_or_insert(input.scan.stamp_secs);
        pace(options.rate, start, first, input.scan.stamp_secs);
        let result = mapper.process(&input.scan, &input.odom);
        log.add(input.scan.points.len(), &result);
        if let Some(r) = recorder.as_mut() {
            r.scan(&mapper, &input, &result);
        }
    }
    let wall_secs = start.elapsed().as_secs_f64();
    if log.scans == 0 {
        return Err(RunError::NoScans(read_errors.into_iter().next()));
    }
    let recording = match recorder {
        Some(mut r) => {
            r.map(&mapper, log.last_stamp);
            Some(r.recorder.finish()?)
        }
        None => None,
    };
    let outputs = outputs::write_outputs(
        &options.out_dir,
        &log,
        ground_truth,
        &outputs::map_cells(mapper.map()),
    )?;
    Ok(RunSummary {
        sensor_secs: log.sensor_secs(),
        trajectory: log.trajectory,
        outputs,
        recording,
        wall_secs,
        read_errors,
    })
}
