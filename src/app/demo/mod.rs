//! `egomap demo`: a simulated MAV flight with the rotating 2D scanner through the mixed world,
//! mapped live by the Zenoh server running in this process on a loopback (unix socket) link.
//!
//! The flight publishes each scan's 2D lines and rotator readings (or, with
//! [`DemoInput::Scans`], the assembled scan), and the odometry before them, on the server's key
//! space and waits for the pose, so it runs as fast as the pipeline and nothing is dropped (the
//! server closes a scan of lines when the next scan's first line arrives, so the flight waits
//! for a scan's pose after sending the next one's lines); a second
//! client asks obstacle queries meanwhile. Everything is recorded into `recording.mcap`
//! (scans, odometry, ground truth, poses, Foxglove map clouds and transforms), and the run ends
//! with `trajectory.tum`, `metrics.json`, `trajectory.png` and `map.png`.

mod flight;
mod mapper;
mod queries;
mod report;

pub use mapper::{MapTap, SeenCells, TappedMapper};
pub use queries::QueryStats;

use std::path::PathBuf;

use crate::Config;
use crate::app::{Outputs, RunError};
use crate::io::mcap::record::RecorderStats;
use crate::wire::proto;

/// What the demo flies and where it writes.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoOptions {
    /// Output folder (created if missing).
    pub out_dir: PathBuf,
    /// Seconds of flight.
    pub seconds: f64,
    /// Seed of the simulation.
    pub seed: u64,
    /// The simulated world (`mixed` by default).
    pub world: String,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// The pipeline and server configuration.
    pub config: Config,
    /// What the MAV sends: its raw 2D lines and rotator angles, assembled by the server as a
    /// real MAV's are (the default), or the simulator's assembled 3D scans.
    pub input: DemoInput,
}

/// What the demo's MAV sends to the server.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DemoInput {
    /// 2D scan lines and the rotator's angle readings (`line`, `rotator` keys).
    #[default]
    Lines,
    /// Assembled 3D scans (`scan` key).
    Scans,
}

impl Default for DemoOptions {
    /// 40 s through the mixed world into `out/demo`, with a progress bar.
    fn default() -> Self {
        Self {
            out_dir: PathBuf::from("out/demo"),
            seconds: 40.0,
            seed: 0,
            world: "mixed".into(),
            progress: true,
            config: Config::default(),
            input: DemoInput::Lines,
        }
    }
}

/// What the demo did.
#[derive(Clone, Debug)]
pub struct DemoSummary {
    /// The run's files and metrics (ATE, RPE, time per scan).
    pub outputs: Outputs,
    /// The recording.
    pub recording: PathBuf,
    /// What the recording holds.
    pub recorder: RecorderStats,
    /// What the query client saw.
    pub queries: QueryStats,
    /// Scans published.
    pub scans_published: usize,
    /// Scans that got no pose in time.
    pub scans_without_pose: usize,
    /// Seconds of simulated flight.
    pub flight_secs: f64,
    /// Wall-clock seconds of the flight.
    pub wall_secs: f64,
    /// The server's last status.
    pub server: proto::Status,
}

/// Why the demo failed.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// The simulation could not be set up.
    #[error(transparent)]
    Sim(#[from] crate::sim::SimError),
    /// Writing the outputs or the recording failed.
    #[error(transparent)]
    Run(#[from] RunError),
    /// The server failed.
    #[error(transparent)]
    Server(#[from] crate::server::ServerError),
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] crate::ConfigError),
    /// The query client failed to start.
    #[error(transparent)]
    Client(#[from] crate::server::client::ClientError),
    /// Zenoh or the runtime failed.
    #[error("{0}")]
    Transport(String),
}

/// Runs the demo (blocking; starts its own multi-threaded tokio runtime).
pub fn run_demo(options: &DemoOptions) -> Result<DemoSummary, DemoError> {
    let runtime = crate::server::client::runtime()
        .map_err(|e| DemoError::Transport(format!("tokio runtime: {e}")))?;
    runtime.block_on(flight::fly(options))
}

pub use report::report;
