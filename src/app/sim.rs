//! `egomap sim --format mcap`: a simulated dataset as one MCAP file: scans on
//! [`TOPIC_SCAN`](crate::io::mcap::record::TOPIC_SCAN), the drifting odometry on
//! [`TOPIC_ODOM`](crate::io::mcap::record::TOPIC_ODOM) and the ground truth on
//! [`TOPIC_GT_POSE`](super::TOPIC_GT_POSE), each odometry sample written before the first scan
//! that may use it; with `imu`, the IMU samples on
//! [`TOPIC_IMU`](crate::io::mcap::record::TOPIC_IMU), those up to the next scan's stamp before
//! each scan (as `egomap run` hands a folder's `imu.csv` to the pipeline), and the IMU's mount in
//! the metadata record `egomap.imu`.

use std::path::Path;
use std::sync::Arc;

use super::recording_config::imu_metadata;
use super::{RunError, gt_entry};
use crate::assembler::LaserInput;
use crate::io::mcap::record::{Entry, Recorder, RecorderConfig, RecorderStats};
use crate::sim::{DatasetOptions, LaserOptions, SimError};
use crate::wire;

/// What [`write_sim_mcap`] wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct SimMcapSummary {
    /// Scans written.
    pub frames: usize,
    /// Returns over all scans.
    pub points: usize,
    /// Odometry samples written.
    pub odom_samples: usize,
    /// IMU samples written.
    pub imu_samples: usize,
    /// The recorder's statistics.
    pub stats: RecorderStats,
}

/// Why a simulated recording could not be written.
#[derive(Debug, thiserror::Error)]
pub enum SimMcapError {
    /// The simulation options are invalid.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// Writing failed.
    #[error(transparent)]
    Run(#[from] RunError),
}

/// Simulates `options` (its `format` is ignored) and writes the recording to `path`.
pub fn write_sim_mcap(
    path: &Path,
    options: &DatasetOptions,
    recorder: &RecorderConfig,
) -> Result<SimMcapSummary, SimMcapError> {
    write_sim(path, options, recorder, None)
}

/// Simulates `options` (its `format` is ignored; the scanner must be `rotating2d`) and writes
/// the raw sensor output to `path` (made as `laser` says): the lines on
/// [`TOPIC_LINE`](crate::io::mcap::record::TOPIC_LINE), the rotator's readings on
/// [`TOPIC_ROTATOR`](crate::io::mcap::record::TOPIC_ROTATOR), each at its publication time,
/// with the odometry and the ground truth as [`write_sim_mcap`] writes them. `egomap run`
/// assembles it.
pub fn write_sim_lines_mcap(
    path: &Path,
    options: &DatasetOptions,
    laser: &LaserOptions,
    recorder: &RecorderConfig,
) -> Result<SimMcapSummary, SimMcapError> {
    write_sim(path, options, recorder, Some(laser))
}

fn write_sim(
    path: &Path,
    options: &DatasetOptions,
    recorder: &RecorderConfig,
    lines: Option<&LaserOptions>,
) -> Result<SimMcapSummary, SimMcapError> {
    let sim = options.simulation()?;
    let mut recorder = recorder.clone();
    if let Some(mount) = options.imu_mount() {
        recorder.metadata.push(imu_metadata(&mount));
    }
    let out = Recorder::create(path, &recorder).map_err(RunError::from)?;
    let (mut frames, mut points, mut odom_samples) = (0, 0, 0);
    let mut last_odom = f64::NEG_INFINITY;
    let imu = options.imu_samples(&sim);
    let mut imu_from = 0;
    let mut scans = sim.frames(options.seconds).peekable();
    while let Some(frame) = scans.next() {
        let until = scans.peek().map_or(f64::INFINITY, |f| f.scan.stamp_secs);
        let upto = imu_from + imu[imu_from..].partition_point(|s| s.stamp_secs <= until);
        for sample in &imu[imu_from..upto] {
            out.record_blocking(Entry::Imu(Box::new(wire::imu_to_proto(sample, "imu"))));
        }
        imu_from = upto;
        let last = last_odom;
        for sample in frame.odom.iter().filter(|s| s.stamp_secs > last) {
            out.record_blocking(Entry::Odometry(Box::new(sample.into())));
            last_odom = sample.stamp_secs;
            odom_samples += 1;
        }
        let stamp = frame.scan.stamp_secs;
        out.record_blocking(gt_entry(stamp, &frame.gt_world_from_sensor));
        points += frame.scan.points.len();
        frames += 1;
        match lines {
            None => {
                let scan = Arc::new(frame.scan);
                out.record_blocking(Entry::Scan {
                    scan,
                    frame_id: "sensor".into(),
                });
            }
            Some(rotator) => {
                for (_, input) in sim.laser_inputs(frame.start_secs, frame.scan.seq, rotator)? {
                    out.record_blocking(match input {
                        LaserInput::Line(line) => {
                            Entry::Line(Box::new(wire::line_to_proto(&line, "laser")))
                        }
                        LaserInput::Angle(angle) => Entry::Rotator(Box::new((&angle).into())),
                    });
                }
            }
        }
    }
    if let Some(laser) = lines {
        let end = frames as f64 * sim.scanner().scan_period_secs();
        for (_, input) in sim.laser_tail(end, laser)? {
            if let LaserInput::Angle(angle) = input {
                out.record_blocking(Entry::Rotator(Box::new((&angle).into())));
            }
        }
    }
    let stats = out.finish().map_err(RunError::from)?;
    Ok(SimMcapSummary {
        frames,
        points,
        odom_samples,
        imu_samples: imu_from,
        stats,
    })
}
