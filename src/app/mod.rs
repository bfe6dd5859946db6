//! Applications: what the binary's verbs do, as library functions the tests call: the whole
//! [`Config`](config::Config), offline runs over folders and MCAP files and their outputs,
//! recordings of a server's key space, simulated datasets into MCAP, the demo and the soak.

pub mod config;
#[cfg(all(feature = "zenoh", feature = "mcap"))]
pub mod demo;
pub mod evaluate;
pub mod folder;
#[cfg(feature = "mcap")]
mod outputs;
#[cfg(all(feature = "zenoh", feature = "mcap"))]
mod record;
mod recording_config;
#[cfg(feature = "mcap")]
mod replay;
#[cfg(feature = "zenoh")]
pub mod serve;
#[cfg(feature = "mcap")]
mod sim;
#[cfg(feature = "zenoh")]
pub mod soak;
#[cfg(feature = "mcap")]
mod source;

pub use recording_config::RecordingConfig;

#[cfg(feature = "mcap")]
pub use crate::io::mcap::{TOPIC_GT_POSE, gt_entry, read_ground_truth};
#[cfg(feature = "mcap")]
pub(crate) use outputs::write_outputs;
#[cfg(feature = "mcap")]
pub use outputs::{Outputs, map_cells};
#[cfg(all(feature = "zenoh", feature = "mcap"))]
pub use record::{LiveReport, record_server};
#[cfg(feature = "mcap")]
pub(crate) use replay::RunLog;
#[cfg(feature = "mcap")]
pub use replay::{RunOptions, RunSummary, run_offline};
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
    Read(#[from] crate::io::mcap::read::McapReadError),
    /// The recording failed.
    #[error(transparent)]
    Record(#[from] crate::io::mcap::record::RecordError),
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
