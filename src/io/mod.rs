//! Input at the edge: readers for lidar datasets on disk: PCD and KITTI `.bin` frames, folders of frames, and
//! ground-truth pose files (KITTI, TUM, BALM), MCAP recordings and ROS 2 PointCloud2 messages. Every reader returns a clear [`IoError`] for a
//! malformed file and never panics on one.

pub mod cdr;
pub mod cloud;
pub mod frames;
pub mod imu_csv;
pub mod kitti;
pub mod laser_scan;
pub mod map_export;
#[cfg(feature = "mcap")]
pub mod mcap;
pub mod pcd;
pub mod pointcloud2;
pub mod poses;

pub use cloud::PointCloud;

use std::path::{Path, PathBuf};

/// Why a file could not be read: always names the file and says what is wrong with it.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    /// The operating system could not read (or list) the path.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file or folder.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The file was read but its content is not valid for its format.
    #[error("{path}: {reason}")]
    Format {
        /// The file (`<memory>` for parsers given bytes).
        path: PathBuf,
        /// What is wrong with it.
        reason: FormatError,
    },
    /// A folder of frames holds no `.pcd` or `.bin` file.
    #[error("{path}: no .pcd or .bin frames in this folder")]
    NoFrames {
        /// The folder.
        path: PathBuf,
    },
}

/// What is wrong inside a file, independent of where it came from.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FormatError {
    /// The data ends before the header (or the layout) says it should.
    #[error("truncated: {what}: need {needed}, have {have}")]
    Truncated {
        /// What was being read, with its unit.
        what: String,
        /// Amount required.
        needed: usize,
        /// Amount present.
        have: usize,
    },
    /// The header contradicts itself or the data (POINTS ≠ WIDTH·HEIGHT, data length, ...).
    #[error("header lies: {0}")]
    Inconsistent(String),
    /// A headerless file whose size is no whole number of its records (KITTI `.bin`, raw times).
    #[error("wrong size: {0}")]
    BadSize(String),
    /// A header line (or text line) that cannot be understood.
    #[error("line {line}: {reason}")]
    BadLine {
        /// 1-based line number.
        line: usize,
        /// What is wrong with it.
        reason: String,
    },
    /// A field that is missing or has an unusable type, size or value.
    #[error("field `{field}`: {reason}")]
    BadField {
        /// The field name.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A number that must be finite is NaN or infinite.
    #[error("non-finite value in {0}")]
    NonFinite(String),
    /// Valid for the format in general, but a variant this reader does not support.
    #[error("unsupported: {0}")]
    Unsupported(String),
}

impl FormatError {
    /// This error, attributed to `path`.
    pub fn at(self, path: impl Into<PathBuf>) -> IoError {
        IoError::Format {
            path: path.into(),
            reason: self,
        }
    }
}

impl IoError {
    /// The same error attributed to `path` (parsers given bytes report `<memory>`).
    pub fn with_path(self, path: &Path) -> Self {
        match self {
            IoError::Format { reason, .. } => reason.at(path),
            other => other,
        }
    }

    /// The format problem, when this is one.
    pub fn format_reason(&self) -> Option<&FormatError> {
        match self {
            IoError::Format { reason, .. } => Some(reason),
            _ => None,
        }
    }
}

/// The path name used for data parsed from memory.
pub(crate) const MEMORY: &str = "<memory>";

/// Reads a whole file, with the path in the error.
/// Reads the text file at `path` and parses it with `parse`; a file that is not UTF-8 is
/// refused as not a text file, and a parse error is attributed to `path`.
pub(crate) fn parse_text_file<T>(
    path: &Path,
    parse: impl FnOnce(&str) -> Result<T, FormatError>,
) -> Result<T, IoError> {
    let bytes = read_file(path)?;
    let text = std::str::from_utf8(&bytes).map_err(|_| {
        FormatError::BadLine {
            line: 1,
            reason: "not a text file".into(),
        }
        .at(path)
    })?;
    parse(text).map_err(|reason| reason.at(path))
}

pub(crate) fn read_file(path: &Path) -> Result<Vec<u8>, IoError> {
    std::fs::read(path).map_err(|source| IoError::Read {
        path: path.to_path_buf(),
        source,
    })
}
