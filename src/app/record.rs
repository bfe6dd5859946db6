//! Recording a server's key space over Zenoh (`egomap record`, and `serve` with a `[recording]`
//! section): scans, odometry, IMU samples, poses, map deltas, status and the allocentric layer's
//! `global/trajectory` (with a Foxglove `PosesInFrame`) and `global/keyframes` as they are
//! published, plus periodic
//! `map/snapshot` queries (occupied cells) and, when asked, `global/map` queries (the global map
//! as a Foxglove `PointCloud` on `/foxglove/global/map`), into MCAP with Foxglove's map and
//! trajectory.
//!
//! Callbacks only decode and hand the message to the [`Recorder`]'s bounded queue without
//! waiting (a full queue drops, counted), so recording never slows the publisher down.

use std::future::Future;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use prost::Message;
use zenoh::Session;
use zenoh::pubsub::Subscriber;

use super::RunError;
use crate::io::mcap::foxglove;
use crate::io::mcap::record::{Entry, Recorder, RecorderStats};
use crate::math::Pose;
use crate::server::Keys;
use crate::server::client::Client;
use crate::wire::proto;

/// What a live recording did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LiveReport {
    /// The recorder's statistics (messages per topic, drops, file size).
    pub stats: RecorderStats,
    /// Messages that failed to decode (not recorded).
    pub malformed: u64,
    /// Snapshots recorded.
    pub snapshots: u64,
    /// Snapshot queries that failed (no server, timeout, error reply).
    pub snapshot_failures: u64,
    /// Global maps recorded.
    pub global_maps: u64,
    /// `global/map` queries that failed.
    pub global_map_failures: u64,
}

type Decoder = fn(&[u8]) -> Option<Vec<Entry>>;

fn decode_scan(b: &[u8]) -> Option<Vec<Entry>> {
    Some(vec![Entry::WireScan(Box::new(
        proto::Scan::decode(b).ok()?,
    ))])
}

fn decode_odom(b: &[u8]) -> Option<Vec<Entry>> {
    Some(vec![Entry::Odometry(Box::new(
        proto::OdometrySample::decode(b).ok()?,
    ))])
}

fn decode_imu(b: &[u8]) -> Option<Vec<Entry>> {
    Some(vec![Entry::Imu(Box::new(
        proto::ImuSample::decode(b).ok()?,
    ))])
}

fn decode_delta(b: &[u8]) -> Option<Vec<Entry>> {
    Some(vec![Entry::MapDelta(Box::new(
        proto::MapDelta::decode(b).ok()?,
    ))])
}

fn decode_status(b: &[u8]) -> Option<Vec<Entry>> {
    Some(vec![Entry::Status(Box::new(
        proto::Status::decode(b).ok()?,
    ))])
}

/// The optimised trajectory, with its Foxglove `PosesInFrame`.
fn decode_trajectory(b: &[u8]) -> Option<Vec<Entry>> {
    let trajectory = proto::GlobalTrajectory::decode(b).ok()?;
    Some(foxglove::global_trajectory_entries(&trajectory).into())
}

fn decode_keyframe(b: &[u8]) -> Option<Vec<Entry>> {
    Some(vec![Entry::KeyframeAdded(Box::new(
        proto::KeyframeAdded::decode(b).ok()?,
    ))])
}

/// A pose, with its Foxglove transform and pose when it is a valid pose.
fn decode_pose(b: &[u8]) -> Option<Vec<Entry>> {
    let estimate = proto::PoseEstimate::decode(b).ok()?;
    let mut entries = Vec::new();
    if let Some(pose) = estimate
        .world_from_sensor
        .as_ref()
        .and_then(|p| Pose::try_from(p).ok())
    {
        let frame = match estimate.child_frame_id.as_str() {
            "" => "sensor",
            name => name,
        };
        entries.extend(foxglove::pose_entries(estimate.stamp_secs, &pose, frame));
    }
    entries.push(Entry::Pose(Box::new(estimate)));
    Some(entries)
}

async fn subscribe(
    session: &Session,
    key: String,
    decode: Decoder,
    recorder: &Arc<Recorder>,
    malformed: &Arc<AtomicU64>,
) -> Result<Subscriber<()>, RunError> {
    let (recorder, malformed) = (recorder.clone(), malformed.clone());
    session
        .declare_subscriber(key.clone())
        .callback(move |sample| match decode(&sample.payload().to_bytes()) {
            Some(entries) => entries.into_iter().for_each(|e| {
                recorder.record(e);
            }),
            None => {
                malformed.fetch_add(1, Ordering::Relaxed);
            }
        })
        .await
        .map_err(|e| RunError::Transport(format!("subscriber {key}: {e}")))
}

/// Asks for the occupied cells and records them (ours and Foxglove's clouds).
async fn snapshot(client: &Client, recorder: &Recorder) -> bool {
    let request = proto::MapSnapshotRequest {
        content: proto::SnapshotContent::OccupiedCells as u32,
        ..Default::default()
    };
    let Ok(snapshot) = client.snapshot(&request).await else {
        return false;
    };
    for entry in foxglove::snapshot_entries(&snapshot) {
        recorder.record(entry);
    }
    recorder.record(Entry::MapSnapshot(Box::new(snapshot)));
    true
}

/// Asks for the global map at `voxel_m` and records it (ours is not recorded: Foxglove's cloud
/// holds the same points).
async fn global_map(client: &Client, recorder: &Recorder, voxel_m: f64) -> bool {
    let request = proto::GlobalMapRequest {
        voxel_m,
        ..Default::default()
    };
    let Ok(map) = client.global_map(&request).await else {
        return false;
    };
    let Ok(points) = crate::wire::global_map_points(&map) else {
        return false;
    };
    recorder.record(foxglove::global_map_entry(&points, map.stamp_secs));
    true
}

/// What [`record_server`] asks for besides what is published.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RecordQueries {
    /// Period of the `map/snapshot` queries (s); `None`: none.
    pub snapshot_period_secs: Option<f64>,
    /// With each snapshot also `global/map` at this voxel (m); `None`: not asked (a server
    /// without `--slam` refuses it).
    pub global_map_voxel_m: Option<f64>,
}

/// Records the key space under `prefix` on `session` into `recorder` until `shutdown`
/// resolves; a snapshot (and a global map) every `queries.snapshot_period_secs`.
pub async fn record_server(
    session: &Session,
    prefix: &str,
    recorder: Recorder,
    queries: RecordQueries,
    shutdown: impl Future<Output = ()>,
) -> Result<LiveReport, RunError> {
    let snapshot_period_secs = queries.snapshot_period_secs;
    let keys = Keys::new(prefix);
    let recorder = Arc::new(recorder);
    let malformed = Arc::new(AtomicU64::new(0));
    let mut subscribers = Vec::new();
    let topics: [(String, Decoder); 8] = [
        (keys.scan(), decode_scan),
        (keys.odom(), decode_odom),
        (keys.imu(), decode_imu),
        (keys.pose(), decode_pose),
        (keys.delta(), decode_delta),
        (keys.status(), decode_status),
        (keys.global_trajectory(), decode_trajectory),
        (keys.global_keyframes(), decode_keyframe),
    ];
    for (key, decode) in topics {
        subscribers.push(subscribe(session, key, decode, &recorder, &malformed).await?);
    }
    let mut report = LiveReport::default();
    let period = Duration::from_secs_f64(snapshot_period_secs.unwrap_or(3600.0));
    let client = match snapshot_period_secs {
        Some(_) => Some(
            Client::new(session, prefix, period.min(Duration::from_secs(10)))
                .await
                .map_err(|e| RunError::Transport(e.to_string()))?,
        ),
        None => None,
    };
    let mut ticks = tokio::time::interval(period);
    ticks.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    ticks.tick().await;
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            () = &mut shutdown => break,
            _ = ticks.tick() => {
                if let Some(client) = &client {
                    match snapshot(client, &recorder).await {
                        true => report.snapshots += 1,
                        false => report.snapshot_failures += 1,
                    }
                    if let Some(voxel_m) = queries.global_map_voxel_m {
                        match global_map(client, &recorder, voxel_m).await {
                            true => report.global_maps += 1,
                            false => report.global_map_failures += 1,
                        }
                    }
                }
            }
        }
    }
    drop(subscribers);
    drop(client);
    let recorder = unwrap_recorder(recorder).await?;
    report.stats = recorder.finish()?;
    report.malformed = malformed.load(Ordering::Relaxed);
    Ok(report)
}

/// The recorder once the undeclared subscribers' callbacks have let go of it (Zenoh drops them
/// shortly after the undeclaration).
async fn unwrap_recorder(mut recorder: Arc<Recorder>) -> Result<Recorder, RunError> {
    for _ in 0..200 {
        match Arc::try_unwrap(recorder) {
            Ok(r) => return Ok(r),
            Err(shared) => recorder = shared,
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    Err(RunError::Transport(
        "a subscriber still holds the recorder".into(),
    ))
}
