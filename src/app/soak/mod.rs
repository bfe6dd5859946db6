//! Load and soak (`cargo bench --bench soak -- --secs 600`): a server on loopback under a
//! producer of large scans (first half at the nominal rate, second half overloaded), query
//! clients at full speed and a monitoring client pulling snapshots; a row of figures per interval
//! (RSS, query latency percentiles, scans sent, received, processed, dropped) and, at the end, the
//! checks of the drop policy: nothing lost on the wire, every scan accounted for (processed,
//! dropped by the keep-newest queue, or malformed), poses in increasing scan order, and the newest
//! scan processed once the producer stops.

mod load;
mod scans;

use std::time::Duration;

pub use load::{IntervalRow, SoakReport, table};
pub use scans::ScanSource;

/// What to run.
#[derive(Clone, Debug)]
pub struct SoakOptions {
    /// Total duration of the load.
    pub duration: Duration,
    /// One report row per interval.
    pub interval: Duration,
    /// Points per scan.
    pub points: usize,
    /// Scan rate of the first half (Hz).
    pub nominal_hz: f64,
    /// Scan rate of the second half (Hz): more than the mapper can take.
    pub overload_hz: f64,
    /// Query clients asking as fast as they are answered.
    pub query_clients: usize,
    /// Period of the monitoring client's snapshot and status requests.
    pub monitor_period: Duration,
    /// Register scans (the full pipeline) instead of inserting them at the odometry poses.
    pub registration: bool,
}

impl Default for SoakOptions {
    fn default() -> Self {
        Self {
            duration: Duration::from_secs(600),
            interval: Duration::from_secs(30),
            points: 120_000,
            nominal_hz: 10.0,
            overload_hz: 40.0,
            query_clients: 8,
            monitor_period: Duration::from_secs(1),
            registration: true,
        }
    }
}

/// Why the soak could not run.
#[derive(Debug, thiserror::Error)]
pub enum SoakError {
    /// A Zenoh session or declaration failed.
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// The server failed.
    #[error(transparent)]
    Server(#[from] crate::server::ServerError),
    /// The mapper could not be built.
    #[error(transparent)]
    Config(#[from] crate::ConfigError),
    /// A client request failed where it must not.
    #[error(transparent)]
    Client(#[from] crate::server::client::ClientError),
}

/// Resident set size of this process from `/proc/self/status` (MiB); `None` off Linux.
pub fn rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// Runs the soak (needs a multi-threaded tokio runtime).
pub async fn run(options: &SoakOptions) -> Result<SoakReport, SoakError> {
    load::run(options).await
}
