//! The wire layer: protobuf messages of `proto/egomap/v1/*.proto` (package `egomap.v1`) and their
//! conversions to and from the domain types. Wire types stay at the edge: the core never sees them.
//!
//! Conversions from the wire validate (finite numbers, consistent array lengths, limits) and
//! report a [`WireError`]; conversions to the wire cannot fail.

mod error;
mod estimate;
#[cfg(any(feature = "mcap", feature = "zenoh"))]
pub mod foxglove;
mod imu;
mod line;
mod map;
mod pose;
mod query;
mod scan;
mod slam;
mod status;

pub use error::WireError;
pub use estimate::pose_to_proto;
pub use imu::{MAX_IMU_BYTES, decode_imu, imu_to_proto};
pub use line::{MAX_LINE_BYTES, decode_line, decode_rotator, line_to_proto};
pub use pose::{covariance_from_proto, covariance_to_proto, decode_odom, vec3_from_proto};
pub use query::{cell_state, unknown_from_proto, unknown_to_proto};
pub use scan::{
    DEFAULT_MAX_POINTS, ScanLimits, decode_scan, max_scan_bytes, scan_from_proto, scan_to_proto,
};
pub use slam::{
    global_keyframe, global_map_points, keyframe_added, optimised_poses, trajectory_to_proto,
};

/// The generated protobuf types of package `egomap.v1`.
#[allow(missing_docs, clippy::all, clippy::pedantic)]
pub mod proto {
    include!(concat!(env!("OUT_DIR"), "/egomap.v1.rs"));
}

/// The encoded `google.protobuf.FileDescriptorSet` of every `egomap.v1` file with its imports:
/// the schema of MCAP channels (`encoding = "protobuf"`, schema name e.g. `egomap.v1.Scan`).
pub const FILE_DESCRIPTOR_SET: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/egomap_v1_descriptor.bin"));

/// The protobuf package of every egomap message.
pub const PACKAGE: &str = "egomap.v1";
