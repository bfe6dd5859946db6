//! Applications: what the binary's verbs do, as library functions the tests call: the whole
//! [`Config`](config::Config), the offline runner over folders, sim datasets and MCAP files
//! and its outputs, recordings of a server's key space, simulated datasets into MCAP, the demo
//! and the soak.

pub mod config;
#[cfg(all(feature = "zenoh", feature = "mcap"))]
pub mod demo;
pub mod detection;
pub mod evaluate;
mod outputs;
#[cfg(all(feature = "zenoh", feature = "mcap"))]
pub mod publish;
#[cfg(all(feature = "zenoh", feature = "mcap"))]
mod record;
mod recording_config;
mod run;
#[cfg(feature = "zenoh")]
pub mod serve;
#[cfg(feature = "mcap")]
mod sim;
#[cfg(feature = "zenoh")]
pub mod soak;
mod source;

pub use recording_config::{IMU_METADATA, RecordingConfig};
#[cfg(feature = "mcap")]
pub use recording_config::{imu_metadata, imu_mount_of};

#[cfg(feature = "mcap")]
pub use crate::io::mcap::{TOPIC_GT_POSE, gt_entry, read_ground_truth};
pub use outputs::{Outputs, map_cells, map_cells_in};
#[cfg(all(feature = "zenoh", feature = "mcap"))]
pub(crate) use outputs::{RunLog, write_outputs};
#[cfg(all(feature = "zenoh", feature = "mcap"))]
pub use record::{LiveReport, RecordQueries, record_server};
pub use run::{RunOptions, RunSummary, run, run_offline};
#[cfg(feature = "mcap")]
pub use sim::{SimMcapError, SimMcapSummary, write_sim_lines_mcap, write_sim_mcap};
#[cfg(feature = "mcap")]
pub use source::McapScans;
pub use source::{
    DEFAULT_FRAME_PERIOD_SECS, FrameScans, GroundTruth, ScanInput, ScanSource, SourceOptions,
    is_mcap,
};

use std::path::{Path, PathBuf};

/// Why a run, a recording or one of its inputs failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// A file could not be written or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A frame, a folder or a ground-truth file could not be read.
    #[error(transparent)]
    Input(#[from] crate::io::IoError),
    /// The input is a single file that is neither a folder of frames nor an MCAP file.
    #[error(
        "{0}: not a folder of frames or an MCAP file (`egomap run` takes a folder of .pcd/.bin \
         frames, an `egomap sim` dataset folder or a .mcap file; `egomap align` takes two frames)"
    )]
    NotASequence(PathBuf),
    /// The format of a ground-truth file could not be told from its content.
    #[error("cannot tell the format of {0} (kitti, tum or balm): pass --gt-format")]
    UnknownPoseFormat(PathBuf),
    /// MCAP input in a build without the `mcap` feature.
    #[error("{0}: MCAP input needs the `mcap` feature")]
    McapDisabled(PathBuf),
    /// The MCAP input could not be opened, or a message of it could not be read.
    #[cfg(feature = "mcap")]
    #[error(transparent)]
    Read(#[from] crate::io::mcap::read::McapReadError),
    /// The recording failed.
    #[cfg(feature = "mcap")]
    #[error(transparent)]
    Record(#[from] crate::io::mcap::record::RecordError),
    /// A picture failed.
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    /// The pipeline gave a scan no pose.
    #[error("{input}: {source}")]
    Process {
        /// The scan (its file, or its topic and sequence number).
        input: String,
        /// Why.
        source: crate::pipeline::ProcessError,
    },
    /// A scan got no pose from a server (the demo).
    #[error("{0}")]
    NoPose(String),
    /// The input yielded nothing at all: no scan, and no input that failed to be one.
    #[error(
        "{}: no scans{}{}",
        input.display(),
        warning.as_ref().map(|w| format!(" ({w})")).unwrap_or_default(),
        topics.as_ref().map(|t| format!("; topics: {}", if t.is_empty() { "none".into() } else { t.join(", ") })).unwrap_or_default()
    )]
    NoScans {
        /// The input.
        input: PathBuf,
        /// Why reading stopped early, if it did.
        warning: Option<Box<RunError>>,
        /// The channels of an MCAP input (topic and schema).
        topics: Option<Vec<String>>,
    },
    /// A Zenoh declaration or query failed.
    #[error("zenoh: {0}")]
    Transport(String),
    /// An option or an auxiliary file of the run is wrong (what, and why).
    #[error("{0}")]
    BadInput(String),
    /// A setting is invalid.
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
}

impl RunError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_owned(),
            source,
        }
    }
}
