//! The server's telemetry: counters (since start, never reset), timing windows and memory,
//! shared by its threads, and the `status` message built from them.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use crate::math::stats::TimingSummary;
use crate::wire::proto;

/// Monotonic counters, updated without locks from every thread.
#[derive(Debug, Default)]
pub struct Counters {
    /// Scans received on `scan`.
    pub scans_received: AtomicU64,
    /// Scans the pipeline processed.
    pub scans_processed: AtomicU64,
    /// Scans the pipeline rejected (registration failed).
    pub scans_failed: AtomicU64,
    /// Messages rejected as malformed (bad protobuf, NaN, over the limit, empty).
    pub messages_malformed: AtomicU64,
    /// Odometry samples received on `odom`.
    pub odom_received: AtomicU64,
    /// Odometry samples dropped because the buffer between two scans was full.
    pub odom_dropped: AtomicU64,
    /// IMU samples received on `imu`.
    pub imu_received: AtomicU64,
    /// IMU samples refused on arrival (bad protobuf, non-finite, bad covariance length), and
    /// samples the gyro track found non-finite.
    pub imu_rejected: AtomicU64,
    /// IMU samples dropped because the buffer between two scans was full.
    pub imu_dropped: AtomicU64,
    /// IMU samples the gyro track integrated.
    pub imu_accepted: AtomicU64,
    /// IMU samples skipped for a stamp not after the previous one's.
    pub imu_out_of_order: AtomicU64,
    /// IMU samples skipped while the gyro was stuck.
    pub imu_stuck: AtomicU64,
    /// Gaps in the IMU stream longer than `pipeline.imu.max_gap_secs`.
    pub imu_gaps: AtomicU64,
    /// Queries answered (with a result or an error).
    pub queries_answered: AtomicU64,
    /// Queries answered with an error.
    pub queries_failed: AtomicU64,
    /// Snapshot and control requests refused because the job lane was full.
    pub jobs_refused: AtomicU64,
    /// Snapshot requests answered from the snapshot of an identical queued request.
    pub snapshots_coalesced: AtomicU64,
    /// Lines received on `line` (the assembler's count).
    pub lines_received: AtomicU64,
    /// Lines the assembler dropped.
    pub lines_dropped: AtomicU64,
    /// Gaps and stops of the angle stream that cost lines.
    pub angle_gaps: AtomicU64,
    /// Lines that took an extrapolated angle.
    pub lines_extrapolated: AtomicU64,
}

impl Counters {
    /// Adds one to `counter`.
    pub fn bump(counter: &AtomicU64) {
        counter.fetch_add(1, Ordering::Relaxed);
    }

    /// Adds `n` to `counter`.
    pub fn add(counter: &AtomicU64, n: u64) {
        counter.fetch_add(n, Ordering::Relaxed);
    }

    /// Reads `counter`.
    pub fn read(counter: &AtomicU64) -> u64 {
        counter.load(Ordering::Relaxed)
    }
}

/// The most recent durations of one kind.
#[derive(Debug)]
pub struct TimingWindow {
    samples_ms: Mutex<VecDeque<f64>>,
    capacity: usize,
}

impl TimingWindow {
    /// A window of the last `capacity` samples.
    pub fn new(capacity: usize) -> Self {
        Self {
            samples_ms: Mutex::new(VecDeque::with_capacity(capacity)),
            capacity: capacity.max(1),
        }
    }

    /// Records one duration.
    pub fn record(&self, duration_ms: f64) {
        let mut samples = self.samples_ms.lock().unwrap_or_else(|p| p.into_inner());
        if samples.len() == self.capacity {
            samples.pop_front();
        }
        samples.push_back(duration_ms);
    }

    /// Last, median, p95 and max of the window (all 0 when empty).
    pub fn summary(&self) -> TimingSummary {
        let mut samples = self.samples_ms.lock().unwrap_or_else(|p| p.into_inner());
        TimingSummary::of(samples.make_contiguous())
    }
}

/// Everything the server measures about itself.
#[derive(Debug)]
pub struct Telemetry {
    /// The counters.
    pub counters: Counters,
    /// Dequeue to published, per scan.
    pub scan_time: TimingWindow,
    /// The pipeline alone, per scan.
    pub registration_time: TimingWindow,
    map_bytes: AtomicU64,
    started: Instant,
    recorder_dropped: Option<Arc<AtomicU64>>,
    /// The ROS 2 bridge's counters, when it runs.
    pub ros2: Option<Arc<Ros2Counters>>,
}

/// What the ROS 2 bridge counts (`status.ros2_*`).
#[derive(Debug, Default)]
pub struct Ros2Counters {
    /// Clouds and odometry samples forwarded into the server.
    pub forwarded: AtomicU64,
    /// Messages published (Odometry, TF, PointCloud2).
    pub published: AtomicU64,
    /// Messages refused for a type hash other than the configured distribution's.
    pub rejected_type_hash: AtomicU64,
    /// Messages refused as malformed.
    pub rejected_cdr: AtomicU64,
    /// Messages refused for a frame id that is not configured.
    pub rejected_frame: AtomicU64,
}

impl Ros2Counters {
    /// All rejections.
    pub fn rejected(&self) -> u64 {
        [
            &self.rejected_type_hash,
            &self.rejected_cdr,
            &self.rejected_frame,
        ]
        .iter()
        .map(|c| c.load(Ordering::Relaxed))
        .sum()
    }
}

/// The queue depths and capacity `status` reports, read from the inbox.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct QueueLevels {
    /// Scans waiting now.
    pub scans_waiting: usize,
    /// Scans the lane holds.
    pub scan_capacity: usize,
    /// Scans dropped (the oldest, when full) since start.
    pub scans_dropped: u64,
}

impl Telemetry {
    /// Zero counters, empty windows of 100 samples; `recorder_dropped` is a recorder's drop
    /// counter reported in `status`.
    pub fn new(recorder_dropped: Option<Arc<AtomicU64>>) -> Self {
        Self {
            counters: Counters::default(),
            scan_time: TimingWindow::new(100),
            registration_time: TimingWindow::new(100),
            map_bytes: AtomicU64::new(0),
            started: Instant::now(),
            recorder_dropped,
            ros2: None,
        }
    }

    /// Records the map's heap size.
    pub fn set_map_bytes(&self, bytes: usize) {
        self.map_bytes.store(bytes as u64, Ordering::Relaxed);
    }

    /// The status message now.
    ///
    /// `state` is read after the counters: the mapper publishes a scan's state before it counts
    /// the scan as processed, so the state is never older than `scans_processed` says.
    pub fn status(
        &self,
        robot: &str,
        state: impl FnOnce() -> proto::MapState,
        queue: QueueLevels,
    ) -> proto::Status {
        let c = &self.counters;
        let read = Counters::read;
        let ros2 = |counter: fn(&Ros2Counters) -> &AtomicU64| {
            (self.ros2.as_ref()).map_or(0, |r| counter(r).load(Ordering::Relaxed))
        };
        let mut status = proto::Status {
            robot: robot.to_owned(),
            state: None,
            scans_received: read(&c.scans_received),
            scans_processed: read(&c.scans_processed),
            scans_dropped: queue.scans_dropped,
            messages_malformed: read(&c.messages_malformed),
            scans_failed: read(&c.scans_failed),
            queue_depth: queue.scans_waiting as u32,
            queue_capacity: queue.scan_capacity as u32,
            scan_time: Some((&self.scan_time.summary()).into()),
            registration_time: Some((&self.registration_time.summary()).into()),
            queries_answered: read(&c.queries_answered),
            queries_failed: read(&c.queries_failed),
            map_bytes: self.map_bytes.load(Ordering::Relaxed),
            rss_bytes: rss_bytes().unwrap_or(0),
            uptime_secs: self.started.elapsed().as_secs_f64(),
            odom_received: read(&c.odom_received),
            recorder_dropped: (self.recorder_dropped.as_ref())
                .map_or(0, |d| d.load(Ordering::Relaxed)),
            odom_dropped: read(&c.odom_dropped),
            jobs_refused: read(&c.jobs_refused),
            snapshots_coalesced: read(&c.snapshots_coalesced),
            ros2_published: ros2(|r| &r.published),
            ros2_rejected_type_hash: ros2(|r| &r.rejected_type_hash),
            ros2_rejected_cdr: ros2(|r| &r.rejected_cdr),
            ros2_rejected_frame: ros2(|r| &r.rejected_frame),
            lines_received: read(&c.lines_received),
            lines_dropped: read(&c.lines_dropped),
            angle_gaps: read(&c.angle_gaps),
            lines_extrapolated: read(&c.lines_extrapolated),
            imu_received: read(&c.imu_received),
            imu_rejected: read(&c.imu_rejected),
            imu_dropped: read(&c.imu_dropped),
            imu_accepted: read(&c.imu_accepted),
            imu_out_of_order: read(&c.imu_out_of_order),
            imu_stuck: read(&c.imu_stuck),
            imu_gaps: read(&c.imu_gaps),
            // Filled in by the server when it runs a live view.
            viewers_connected: 0,
            viewer_frames_sent: 0,
            viewer_frames_dropped: 0,
            // Filled in by the server when the allocentric layer runs.
            slam_keyframes: 0,
            slam_edges: 0,
            slam_loops_accepted: 0,
            slam_loops_rejected: 0,
            slam_loops_switched_off: 0,
            slam_keyframes_rejected: 0,
            slam_keyframes_dropped: 0,
            slam_optimisations: 0,
            slam_last_optimisation_ms: 0.0,
            slam_queue_depth: 0,
        };
        std::sync::atomic::fence(Ordering::Acquire);
        status.state = Some(state());
        status
    }
}

/// Resident set size from `/proc/self/statm` (Linux), `None` elsewhere.
pub fn rss_bytes() -> Option<u64> {
    let statm = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4096)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_keeps_the_most_recent_samples() {
        let window = TimingWindow::new(3);
        assert_eq!(window.summary().samples, 0);
        for ms in [100.0, 1.0, 3.0, 2.0] {
            window.record(ms);
        }
        let summary = window.summary();
        assert_eq!(summary.samples, 3);
        assert_eq!(summary.last_ms, 2.0);
        assert_eq!(summary.median_ms, 2.0);
        assert_eq!(summary.max_ms, 3.0);
    }
}
