//! The recording of an offline run: every scan, odometry and IMU sample it read, every estimate
//! (ours and Foxglove's), with `--slam` each optimised trajectory (ours and Foxglove's) and,
//! once per map period, the map clouds (with `--slam` also the global map, at
//! `slam.view_voxel_m`, as the live view's).

use std::sync::Arc;

use super::RunOptions;
use crate::app::RunError;
use crate::app::source::ScanInput;
use crate::io::mcap::foxglove::{
    global_map_entry, global_trajectory_entries, map_entries, odometry_entry, path_entry,
    pose_entries, scan_entry,
};
use crate::io::mcap::record::{Entry, Recorder, RecorderStats};
use crate::pipeline::{LocalMapper, PoseEstimate};

/// Records what a run processes into `recording.mcap`.
pub(super) struct RunRecorder {
    recorder: Recorder,
    sensor_frame: String,
    map_period_secs: f64,
    last_map: f64,
    /// Stamp of the last global map recorded.
    last_global_map: f64,
    /// Every accepted pose, for the Foxglove path.
    path: Vec<crate::math::Pose>,
}

impl RunRecorder {
    /// `out_dir/recording.mcap` when `options.record`, else `None`.
    pub(super) fn create(
        options: &RunOptions,
        config: &crate::Config,
    ) -> Result<Option<Self>, RunError> {
        if !options.record {
            return Ok(None);
        }
        let path = options.out_dir.join("recording.mcap");
        let mut recorder = options.recorder.clone();
        recorder.metadata = crate::app::recording_config::recording_metadata(config);
        Ok(Some(Self {
            recorder: Recorder::create(&path, &recorder)?,
            sensor_frame: options.sensor_frame.clone(),
            map_period_secs: options.map_period_secs,
            last_map: f64::NEG_INFINITY,
            last_global_map: f64::NEG_INFINITY,
            path: Vec::new(),
        }))
    }

    /// One processed input and its estimate, if it got one.
    pub(super) fn scan(
        &mut self,
        mapper: &LocalMapper,
        input: &ScanInput,
        estimate: Option<&PoseEstimate>,
    ) {
        for sample in &input.imu {
            self.recorder
                .record_blocking(Entry::Imu(Box::new(sample.into())));
        }
        for sample in &input.odom {
            self.recorder
                .record_blocking(Entry::Odometry(Box::new(sample.into())));
        }
        self.recorder
            .record_blocking(scan_entry(&input.scan, &self.sensor_frame));
        let scan = Arc::new(input.scan.clone());
        self.recorder.record_blocking(Entry::Scan {
            scan,
            frame_id: self.sensor_frame.clone(),
        });
        let Some(estimate) = estimate else { return };
        let mut wire = crate::server::pose_to_proto(estimate);
        wire.child_frame_id.clone_from(&self.sensor_frame);
        self.recorder.record_blocking(Entry::Pose(Box::new(wire)));
        let stamp = estimate.stamp_secs;
        let pose = &estimate.world_from_sensor;
        for entry in pose_entries(stamp, pose, &self.sensor_frame) {
            self.recorder.record_blocking(entry);
        }
        let odometry = odometry_entry(stamp, pose, &estimate.covariance, &self.sensor_frame);
        self.recorder.record_blocking(odometry);
        self.path.push(*pose);
        if stamp - self.last_map >= self.map_period_secs {
            self.map(mapper, stamp);
        }
    }

    /// The allocentric layer's optimised trajectory (ours and Foxglove's `PosesInFrame`) and,
    /// once per map period or when `last`, its global map (Foxglove's `PointCloud`).
    pub(super) fn global(
        &mut self,
        trajectory: &crate::wire::proto::GlobalTrajectory,
        slam: &crate::slam::Slam,
        last: bool,
    ) {
        for entry in global_trajectory_entries(trajectory) {
            self.recorder.record_blocking(entry);
        }
        let stamp = trajectory.stamp_secs;
        if last || stamp - self.last_global_map >= self.map_period_secs {
            let map = slam.global_map(slam.config().view_voxel_m);
            self.recorder.record_blocking(global_map_entry(&map, stamp));
            self.last_global_map = stamp;
        }
    }

    fn map(&mut self, mapper: &LocalMapper, stamp: f64) {
        for entry in map_entries(mapper.map(), stamp) {
            self.recorder.record_blocking(entry);
        }
        self.recorder.record_blocking(path_entry(stamp, &self.path));
        self.last_map = stamp;
    }

    /// The last map and the end of the file.
    pub(super) fn finish(
        mut self,
        mapper: &LocalMapper,
        last_stamp: f64,
    ) -> Result<RecorderStats, RunError> {
        self.map(mapper, last_stamp);
        Ok(self.recorder.finish()?)
    }
}
