//! `sensor_msgs/msg/PointCloud2` in CDR (as `ros2 bag` writes it to MCAP and rmw_zenoh publishes
//! it), decoded without a ROS installation, and turned into a [`Scan`].
//!
//! Every length, offset and count comes from the input and is checked before use: a lying field
//! offset, a data length that does not match, an unknown datatype or a cut message is a
//! [`PointCloud2Error`], never a panic.

mod cdr;
mod fields;

pub use fields::{PointField, TimeEncoding, datatype_size};

use crate::Scan;

/// A decoded `sensor_msgs/msg/PointCloud2`.
#[derive(Clone, Debug, PartialEq)]
pub struct PointCloud2 {
    /// `header.stamp` (s).
    pub stamp_secs: f64,
    /// `header.frame_id`.
    pub frame_id: String,
    /// Rows (1 for an unorganised cloud).
    pub height: u32,
    /// Points per row.
    pub width: u32,
    /// The layout of one point.
    pub fields: Vec<PointField>,
    /// Whether `data` is big-endian.
    pub is_bigendian: bool,
    /// Bytes per point.
    pub point_step: u32,
    /// Bytes per row.
    pub row_step: u32,
    /// `height · row_step` bytes of points.
    pub data: Vec<u8>,
    /// Whether the cloud is free of invalid (NaN) points.
    pub is_dense: bool,
}

/// Why a PointCloud2 message was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PointCloud2Error {
    /// The CDR encoding is broken (truncated, bad header or string).
    #[error(transparent)]
    Cdr(#[from] crate::io::cdr::CdrError),
    /// A field has a datatype outside 1..=8.
    #[error("field `{name}` has unknown datatype {datatype}")]
    UnknownDatatype {
        /// The field.
        name: String,
        /// Its datatype code.
        datatype: u8,
    },
    /// A field does not fit in `point_step`.
    #[error("field `{name}` at offset {offset} with {bytes} bytes exceeds point_step {point_step}")]
    FieldOutOfBounds {
        /// The field.
        name: String,
        /// Its offset.
        offset: u32,
        /// Its size in bytes (datatype size × count).
        bytes: u64,
        /// The point step.
        point_step: u32,
    },
    /// A required field is absent.
    #[error("no field `{0}`")]
    MissingField(&'static str),
    /// A field has a type it cannot have.
    #[error("field `{name}` has datatype {datatype}, expected {expected}")]
    FieldType {
        /// The field.
        name: String,
        /// Its datatype code.
        datatype: u8,
        /// The accepted types.
        expected: &'static str,
    },
    /// `row_step`, `width`, `height`, `point_step` and the data length disagree.
    #[error("inconsistent layout: {0}")]
    Layout(String),
    /// More points than allowed.
    #[error("{count} points, more than the limit of {max}")]
    TooManyPoints {
        /// Points in the cloud.
        count: u64,
        /// The limit.
        max: usize,
    },
    /// The time field's values cannot be turned into times.
    #[error("time field `{name}`: {reason}")]
    BadTime {
        /// The field.
        name: String,
        /// What is wrong.
        reason: String,
    },
}

impl PointCloud2 {
    /// Decodes a CDR-serialised message (4-byte encapsulation header first).
    pub fn from_cdr(bytes: &[u8]) -> Result<Self, PointCloud2Error> {
        cdr::decode_point_cloud2(bytes)
    }

    /// Number of points (`width · height`).
    pub fn len(&self) -> u64 {
        u64::from(self.width) * u64::from(self.height)
    }

    /// `true` without points.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The field called `name`.
    pub fn field(&self, name: &str) -> Option<&PointField> {
        self.fields.iter().find(|f| f.name == name)
    }

    /// Checks that every field fits in a point and the data length matches the layout.
    pub fn check_layout(&self) -> Result<(), PointCloud2Error> {
        fields::check_layout(self)
    }
}

/// How a PointCloud2 becomes a scan.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanConversion {
    /// How the per-point time field is interpreted.
    pub time: TimeEncoding,
    /// Most points accepted.
    pub max_points: usize,
}

impl Default for ScanConversion {
    fn default() -> Self {
        Self {
            time: TimeEncoding::Auto,
            max_points: crate::wire::DEFAULT_MAX_POINTS,
        }
    }
}

/// The scan of a cloud: finite, non-zero points in data order; the stamp is the earliest point
/// time (the header stamp without a time field) and every point keeps its offset from it.
/// Intensity from `intensity`, ring from `ring` (or `line`, `channel`) when present.
pub fn to_scan(
    cloud: &PointCloud2,
    seq: u64,
    conversion: &ScanConversion,
) -> Result<Scan, PointCloud2Error> {
    fields::to_scan(cloud, seq, conversion)
}

/// Decodes a CDR PointCloud2 straight into a scan.
pub fn scan_from_cdr(
    bytes: &[u8],
    seq: u64,
    conversion: &ScanConversion,
) -> Result<Scan, PointCloud2Error> {
    to_scan(&PointCloud2::from_cdr(bytes)?, seq, conversion)
}
