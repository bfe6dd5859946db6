//! `egomap replay --publish`: a recording's scans and odometry sent to a running server, as its
//! sensor driver would (blocking publishers: nothing is lost on the way).

use std::path::Path;
use std::time::{Duration, Instant};

use zenoh::Session;

use super::{McapScans, RunError};
use crate::io::mcap::read::ReadOptions;
use crate::server::Keys;
use crate::server::client::ScanPublisher;

/// What to send and how fast.
#[derive(Clone, Debug, PartialEq)]
pub struct PublishOptions {
    /// Key prefix of the server (`egomap/<robot>`).
    pub prefix: String,
    /// Read scans only from this topic (default: every scan channel).
    pub topic: Option<String>,
    /// Playback rate (1 = recorded speed); `None`: as fast as the server takes them.
    pub rate: Option<f64>,
    /// How long to wait for the server's scan subscriber.
    pub wait_for_server: Duration,
}

/// What was sent.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PublishReport {
    /// Scans published.
    pub scans: usize,
    /// Odometry samples published.
    pub odometry: usize,
    /// Messages of the file that could not be read (skipped).
    pub unreadable: usize,
    /// Why reading stopped early (a damaged file), if it did.
    pub warning: Option<String>,
    /// The scan key.
    pub key: String,
    /// Wall-clock seconds.
    pub wall_secs: f64,
}

/// Publishes the scans and odometry of the MCAP file `input` on `session`.
pub async fn publish_recording(
    session: &Session,
    input: &Path,
    options: &PublishOptions,
) -> Result<PublishReport, RunError> {
    let read = ReadOptions {
        scan_topic: options.topic.clone(),
        ..ReadOptions::default()
    };
    let mut scans = McapScans::open(input, read)?;
    let keys = Keys::new(options.prefix.clone());
    let transport = |e: crate::server::client::ClientError| RunError::Transport(e.to_string());
    let publisher = ScanPublisher::declare(session, &keys, options.wait_for_server)
        .await
        .map_err(transport)?;
    let started = Instant::now();
    let mut report = PublishReport {
        key: keys.scan(),
        ..PublishReport::default()
    };
    let mut first = None;
    for input in scans.by_ref() {
        let Ok(input) = input else {
            report.unreadable += 1;
            continue;
        };
        let t0 = *first.get_or_insert(input.scan.stamp_secs);
        if let Some(rate) = options.rate {
            let due = Duration::from_secs_f64(((input.scan.stamp_secs - t0) / rate).max(0.0));
            tokio::time::sleep(due.saturating_sub(started.elapsed())).await;
        }
        for sample in &input.odom {
            publisher.odom(sample).await.map_err(transport)?;
            report.odometry += 1;
        }
        publisher
            .scan(&input.scan, "sensor")
            .await
            .map_err(transport)?;
        report.scans += 1;
    }
    report.warning = scans.warning().map(|w| w.to_string());
    report.wall_secs = started.elapsed().as_secs_f64();
    Ok(report)
}
