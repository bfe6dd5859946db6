//! `egomap replay --publish`: a recording's scans, odometry and IMU samples sent to a running
//! server, as its sensor driver would (blocking publishers: nothing is lost on the way). The
//! server integrates the IMU with its own `pipeline.imu` mount, not the recording's.

use std::path::Path;
use std::time::{Duration, Instant};

use zenoh::Session;

use super::{McapScans, RunError};
use crate::io::mcap::read::ReadOptions;
use crate::server::Keys;
use crate::server::client::{Client, ScanPublisher};

/// What to send and how fast.
#[derive(Clone, Debug, PartialEq)]
pub struct PublishOptions {
    /// Key prefix of the server (`egomap/<robot>`).
    pub prefix: String,
    /// Read scans only from this topic (default: every scan channel).
    pub topic: Option<String>,
    /// Playback rate (1 = recorded speed); `None`: as fast as the server takes them.
    pub rate: Option<f64>,
    /// How long to wait for the server's scan subscriber, and at the end for its `status` to
    /// count every scan sent.
    pub wait_for_server: Duration,
}

/// What was sent.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PublishReport {
    /// Scans published.
    pub scans: usize,
    /// Odometry samples published.
    pub odometry: usize,
    /// IMU samples published.
    pub imu: usize,
    /// Messages of the file that could not be read (skipped).
    pub unreadable: usize,
    /// Why reading stopped early (a damaged file), if it did.
    pub warning: Option<String>,
    /// Scans the server's `status` counted as received while this ran (`scans_received`, its
    /// rise from before the first scan): equal to `scans` when all arrived; `None` when the
    /// server's `status` did not answer.
    pub server_received: Option<u64>,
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
    // The server's count before and after: a put returns once Zenoh has queued it, and a
    // session closed right after the last one can lose it; the end waits for the count.
    let client = Client::new(session, &options.prefix, options.wait_for_server)
        .await
        .map_err(transport)?;
    let received_before = client.status().await.ok().map(|s| s.scans_received);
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
        for sample in &input.imu {
            publisher.imu(sample, "imu").await.map_err(transport)?;
            report.imu += 1;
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
    if let Some(before) = received_before {
        report.server_received = server_count(
            &client,
            before,
            report.scans as u64,
            options.wait_for_server,
        )
        .await;
    }
    report.wall_secs = started.elapsed().as_secs_f64();
    Ok(report)
}

/// Polls the server's `status` until `scans_received` rose from `before` by `sent`, or
/// `timeout`: the rise last seen.
async fn server_count(client: &Client, before: u64, sent: u64, timeout: Duration) -> Option<u64> {
    let deadline = Instant::now() + timeout;
    let mut seen = None;
    loop {
        if let Ok(status) = client.status().await {
            let rise = status.scans_received.saturating_sub(before);
            seen = Some(rise);
            if rise >= sent {
                return seen;
            }
        }
        if Instant::now() >= deadline {
            return seen;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}
