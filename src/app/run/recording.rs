//! The recording of an offline run: every scan and odometry sample it read, every estimate
//! (ours and Foxglove's) and, once per map period, the map clouds.

use std::sync::Arc;

use super::RunOptions;
use crate::app::RunError;
use crate::app::source::ScanInput;
use crate::io::mcap::foxglove::{map_entries, pose_entries};
use crate::io::mcap::record::{Entry, Recorder, RecorderStats};
use crate::pipeline::{LocalMapper, PoseEstimate};

/// Records what a run processes into `recording.mcap`.
pub(super) struct RunRecorder {
    recorder: Recorder,
    sensor_frame: String,
    map_period_secs: f64,
    last_map: f64,
}

impl RunRecorder {
    /// `out_dir/recording.mcap` when `options.record`, else `None`.
    pub(super) fn create(options: &RunOptions) -> Result<Option<Self>, RunError> {
        if !options.record {
            return Ok(None);
        }
        let path = options.out_dir.join("recording.mcap");
        Ok(Some(Self {
            recorder: Recorder::create(&path, &options.recorder)?,
            sensor_frame: options.sensor_frame.clone(),
            map_period_secs: options.map_period_secs,
            last_map: f64::NEG_INFINITY,
        }))
    }

    /// One processed input and its estimate, if it got one.
    pub(super) fn scan(
        &mut self,
        mapper: &LocalMapper,
        input: &ScanInput,
        estimate: Option<&PoseEstimate>,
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
        let Some(estimate) = estimate else { return };
        let mut wire = crate::server::pose_to_proto(estimate);
        wire.child_frame_id.clone_from(&self.sensor_frame);
        self.recorder.record_blocking(Entry::Pose(Box::new(wire)));
        let stamp = estimate.stamp_secs;
        for entry in pose_entries(stamp, &estimate.world_from_sensor, &self.sensor_frame) {
            self.recorder.record_blocking(entry);
        }
        if stamp - self.last_map >= self.map_period_secs {
            self.map(mapper, stamp);
        }
    }

    fn map(&mut self, mapper: &LocalMapper, stamp: f64) {
        for entry in map_entries(mapper.map(), stamp) {
            self.recorder.record_blocking(entry);
        }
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
