//! What a recording is made of: the [`Entry`] a recorder is given, the [`EncodedMessage`] it
//! writes (protobuf channels with the `egomap.v1` FileDescriptorSet as schema), its settings,
//! errors and statistics. Below both the recorder ([`super::record`]) and its writer.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use prost::{Message, Name};
use serde::{Deserialize, Serialize};

use crate::Scan;
use crate::config::ConfigError;
use crate::wire::{self, proto};

/// Topic of the received scans (`egomap.v1.Scan`).
pub const TOPIC_SCAN: &str = "/egomap/scan";
/// Topic of the pose estimates (`egomap.v1.PoseEstimate`).
pub const TOPIC_POSE: &str = "/egomap/pose";
/// Topic of the map deltas (`egomap.v1.MapDelta`).
pub const TOPIC_MAP_DELTA: &str = "/egomap/map/delta";
/// Topic of the map snapshots (`egomap.v1.MapSnapshot`).
pub const TOPIC_MAP_SNAPSHOT: &str = "/egomap/map/snapshot";
/// Topic of the odometry prior (`egomap.v1.OdometrySample`).
pub const TOPIC_ODOM: &str = "/egomap/odom";
/// Topic of the IMU samples (`egomap.v1.ImuSample`).
pub const TOPIC_IMU: &str = "/egomap/imu";
/// Topic of the server status (`egomap.v1.Status`).
pub const TOPIC_STATUS: &str = "/egomap/status";
/// Topic of a rotating 2D laser's lines (`egomap.v1.LaserLine`).
pub const TOPIC_LINE: &str = "/egomap/line";
/// Topic of the rotator's angle readings (`egomap.v1.RotatorAngle`).
pub const TOPIC_ROTATOR: &str = "/egomap/rotator";
/// Topic of the optimised keyframe poses (`egomap.v1.GlobalTrajectory`).
pub const TOPIC_GLOBAL_TRAJECTORY: &str = "/egomap/global/trajectory";
/// Topic of the keyframes as they join the graph (`egomap.v1.KeyframeAdded`).
pub const TOPIC_GLOBAL_KEYFRAMES: &str = "/egomap/global/keyframes";

/// How a recording is written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecorderConfig {
    /// Messages waiting for the writer thread before new ones are dropped.
    pub queue_len: usize,
    /// The open chunk is closed and flushed at least this often (s): what a crash can lose.
    pub chunk_interval_secs: f64,
    /// A chunk is closed when its uncompressed size exceeds this (bytes).
    pub chunk_bytes: u64,
    /// zstd level (1..=19; 3 is zstd's default: fast, ~3x on point clouds).
    pub zstd_level: u32,
    /// MCAP metadata records written at the start (name, key → value), e.g. the egomap version
    /// and the configuration. Not a configuration key: the application fills it in.
    #[serde(skip)]
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
}

impl Default for RecorderConfig {
    fn default() -> Self {
        Self {
            queue_len: 64,
            chunk_interval_secs: 1.0,
            chunk_bytes: 8 << 20,
            zstd_level: 3,
            metadata: Vec::new(),
        }
    }
}

impl RecorderConfig {
    /// Rejects values the recorder cannot work with.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.queue_len == 0 {
            return Err(ConfigError::invalid("recording.queue_len", "must be >= 1"));
        }
        if !(self.chunk_interval_secs > 0.0 && self.chunk_interval_secs <= 3600.0) {
            return Err(ConfigError::invalid(
                "recording.chunk_interval_secs",
                "must be in (0, 3600]",
            ));
        }
        if self.chunk_bytes < 1024 {
            return Err(ConfigError::invalid(
                "recording.chunk_bytes",
                "must be >= 1024",
            ));
        }
        if !(1..=19).contains(&self.zstd_level) {
            return Err(ConfigError::invalid(
                "recording.zstd_level",
                "must be 1..=19",
            ));
        }
        Ok(())
    }
}

/// One message for the recording. Domain scans are converted on the writer thread.
#[derive(Clone, Debug)]
pub enum Entry {
    /// A scan as the pipeline received it, in the frame `frame_id`.
    Scan {
        /// The scan (shared: the pipeline keeps using it).
        scan: Arc<Scan>,
        /// Its sensor frame name.
        frame_id: String,
    },
    /// A scan already in wire form.
    WireScan(Box<proto::Scan>),
    /// A pose estimate.
    Pose(Box<proto::PoseEstimate>),
    /// A map delta.
    MapDelta(Box<proto::MapDelta>),
    /// A map snapshot.
    MapSnapshot(Box<proto::MapSnapshot>),
    /// An odometry sample.
    Odometry(Box<proto::OdometrySample>),
    /// An IMU sample.
    Imu(Box<proto::ImuSample>),
    /// A status message.
    Status(Box<proto::Status>),
    /// A line of a rotating 2D laser (logged at its last beam's time, when it is published).
    Line(Box<proto::LaserLine>),
    /// A reading of the rotator's angle.
    Rotator(Box<proto::RotatorAngle>),
    /// The allocentric layer's optimised trajectory.
    GlobalTrajectory(Box<proto::GlobalTrajectory>),
    /// A keyframe as it joined the pose graph.
    KeyframeAdded(Box<proto::KeyframeAdded>),
    /// A message already encoded in its own schema (Foxglove's, for viewers).
    Encoded(Box<EncodedMessage>),
}

/// One encoded message with its channel's topic and schema: what the writer thread writes.
#[derive(Clone, Debug, PartialEq)]
pub struct EncodedMessage {
    /// The topic (one channel per topic).
    pub topic: String,
    /// Schema name (`egomap.v1.Scan`, `foxglove.PointCloud`, ...).
    pub schema_name: String,
    /// Schema encoding (`protobuf`).
    pub schema_encoding: String,
    /// The schema (a FileDescriptorSet for protobuf).
    pub schema_data: std::borrow::Cow<'static, [u8]>,
    /// Message encoding (`protobuf`).
    pub message_encoding: String,
    /// MCAP log time (ns).
    pub log_time_ns: u64,
    /// The message bytes.
    pub data: Vec<u8>,
}

/// Why a recording failed.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The file could not be created or written.
    #[error("recording {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The MCAP writer failed.
    #[error("recording {path}: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: mcap::McapError,
    },
    /// The writer thread panicked (a bug).
    #[error("recording {0}: the writer thread panicked")]
    Panicked(PathBuf),
}

/// What a finished recording holds.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RecorderStats {
    /// Messages written, per topic.
    pub messages: BTreeMap<String, u64>,
    /// Messages dropped because the queue was full.
    pub dropped: u64,
    /// Times the open chunk was closed and flushed because the interval was over (chunks closed
    /// by the size limit or at the end are not counted).
    pub interval_flushes: u64,
    /// Size of the file (bytes).
    pub file_bytes: u64,
}

/// An entry encoded for its channel (the `egomap.v1` FileDescriptorSet as schema).
pub(super) fn encode(entry: Entry) -> EncodedMessage {
    fn pack<M: Message + Name>(topic: &str, stamp_secs: f64, m: &M) -> EncodedMessage {
        EncodedMessage {
            topic: topic.to_owned(),
            schema_name: M::full_name(),
            schema_encoding: "protobuf".into(),
            schema_data: std::borrow::Cow::Borrowed(wire::FILE_DESCRIPTOR_SET),
            message_encoding: "protobuf".into(),
            log_time_ns: nanos(stamp_secs),
            data: m.encode_to_vec(),
        }
    }
    let state_stamp = |s: &Option<proto::MapState>| s.as_ref().map_or(0.0, |s| s.stamp_secs);
    match entry {
        Entry::Scan { scan, frame_id } => {
            let msg = wire::scan_to_proto(&scan, &frame_id);
            pack(TOPIC_SCAN, msg.stamp_secs, &msg)
        }
        Entry::WireScan(m) => pack(TOPIC_SCAN, m.stamp_secs, m.as_ref()),
        Entry::Pose(m) => pack(TOPIC_POSE, m.stamp_secs, m.as_ref()),
        Entry::MapDelta(m) => pack(TOPIC_MAP_DELTA, state_stamp(&m.state), m.as_ref()),
        Entry::MapSnapshot(m) => pack(TOPIC_MAP_SNAPSHOT, state_stamp(&m.state), m.as_ref()),
        Entry::Odometry(m) => pack(TOPIC_ODOM, m.stamp_secs, m.as_ref()),
        Entry::Imu(m) => pack(TOPIC_IMU, m.stamp_secs, m.as_ref()),
        Entry::Status(m) => pack(TOPIC_STATUS, state_stamp(&m.state), m.as_ref()),
        Entry::Line(m) => {
            let beams = m.echoes.first().map_or(0, |e| e.ranges.len());
            let end = m.stamp_secs + beams.saturating_sub(1) as f64 * f64::from(m.time_increment);
            pack(TOPIC_LINE, end, m.as_ref())
        }
        Entry::Rotator(m) => pack(TOPIC_ROTATOR, m.stamp_secs, m.as_ref()),
        Entry::GlobalTrajectory(m) => pack(TOPIC_GLOBAL_TRAJECTORY, m.stamp_secs, m.as_ref()),
        Entry::KeyframeAdded(m) => {
            let stamp = m.keyframe.as_ref().map_or(0.0, |k| k.stamp_secs);
            pack(TOPIC_GLOBAL_KEYFRAMES, stamp, m.as_ref())
        }
        Entry::Encoded(m) => *m,
    }
}

/// Seconds to MCAP nanoseconds (negative or non-finite times become 0).
pub fn nanos(secs: f64) -> u64 {
    if secs.is_finite() && secs > 0.0 {
        (secs * 1e9).round() as u64
    } else {
        0
    }
}
