//! Recordings at the system level: pipeline runs into MCAP with the map and trajectory in
//! Foxglove's schemas, offline runs and replays of MCAP files (`egomap run`, `egomap replay`),
//! ground truth inside recordings, and (with `zenoh`) recording a server's key space
//! (`egomap record`).

mod config;
pub use config::RecordingConfig;

#[cfg(feature = "mcap")]
pub mod foxglove;
#[cfg(feature = "mcap")]
mod ground_truth;
#[cfg(all(feature = "zenoh", feature = "mcap"))]
mod live;
#[cfg(feature = "mcap")]
mod offline;
#[cfg(feature = "mcap")]
mod outputs;
#[cfg(feature = "mcap")]
mod sim;
#[cfg(feature = "mcap")]
mod source;

#[cfg(feature = "mcap")]
pub use ground_truth::{TOPIC_GT_POSE, gt_entry, read_ground_truth};
#[cfg(all(feature = "zenoh", feature = "mcap"))]
pub use live::{LiveReport, record_server};
#[cfg(feature = "mcap")]
pub(crate) use offline::RunLog;
#[cfg(feature = "mcap")]
pub use offline::{RunOptions, RunSummary, run_offline};
#[cfg(feature = "mcap")]
pub(crate) use outputs::write_outputs;
#[cfg(feature = "mcap")]
pub use outputs::{Outputs, map_cells};
#[cfg(feature = "mcap")]
pub use sim::{SimMcapError, SimMcapSummary, write_sim_mcap};
#[cfg(feature = "mcap")]
pub use source::{McapScans, ScanInput};

#[cfg(feature = "mcap")]
use std::path::{Path, PathBuf};

/// Why a run or a recording failed.
#[cfg(feature = "mcap")]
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
    /// The input file could not be opened.
    #[error(transparent)]
    Read(#[from] crate::io::mcap_read::McapReadError),
    /// The recording failed.
    #[error(transparent)]
    Record(#[from] crate::io::mcap_record::RecordError),
    /// A picture failed.
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    /// The input yielded no scan at all; the first unreadable one says why, if any.
    #[error("no scans read{}", .0.as_ref().map(|e| format!(": {e}")).unwrap_or_default())]
    NoScans(Option<String>),
    /// A Zenoh declaration or query failed.
    #[error("zenoh: {0}")]
    Transport(String),
}

#[cfg(feature = "mcap")]
impl RunError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_owned(),
            source,
        }
    }
}
