//! The monitor of many robots (`egomap view`): a Zenoh session (a client of a router, or a peer
//! of the robots) that follows every server under `egomap/*` and shows them all in one Foxglove
//! WebSocket view, each robot under its own topics and frames ([`Names::robot`]).
//!
//! Discovery: the servers' liveliness tokens `egomap/<robot>/alive` (with history, so robots
//! already running are found too), and any `pose`, `map/delta` or `status` of a robot not yet
//! seen. A robot that appears is asked for a snapshot of its occupied cells; its `map/delta`
//! stream is then applied in order to that copy ([`MapReplica`]): deltas the snapshot already
//! holds are skipped, and a delta that does not follow the copy (a missed delta, a reset) is
//! counted as a gap and a new snapshot is asked. `pose` and `status` are shown as they come.
//! A robot whose token goes away keeps its last map and pose in the view and is marked
//! `alive: false` in the monitor's status (`/egomap/monitor`, `egomap.v1.MonitorStatus`); if it
//! comes back, it is asked a new snapshot.
//!
//! A robot served with `--slam` also publishes its allocentric layer (`global.rs`): the monitor
//! draws the optimised keyframe poses of each `global/trajectory`, extended by the keyframes
//! `global/keyframes` announces after it, and asks the robot's `global/map` when either came,
//! at most every `global_map_period`, without waiting (as for snapshots).
//!
//! Isolation: the Zenoh callbacks only decode the key and `try_send` the payload into one bounded
//! queue; when it is full the message is dropped and counted (`events_dropped`; a dropped delta
//! then shows up as a gap). The copies, snapshots and drawing run on the monitor's own thread,
//! which draws a robot's map once per batch of deltas, not once per delta. It never waits for a
//! snapshot: the reply comes back through the same queue, after the deltas that came before it,
//! so a robot that is slow to answer (or never does) holds up no other robot.
//!
//! Per robot (`<robot>` = its name): `/<robot>/foxglove/map/level<i>` (`foxglove.VoxelGrid`, every
//! occupied cell of the level in the copy), `/<robot>/tf`, `/<robot>/foxglove/pose`,
//! `/<robot>/foxglove/odometry`, `/<robot>/foxglove/path`, `/<robot>/egomap/status`, and with
//! `--slam` `/<robot>/foxglove/global/map` and `/<robot>/foxglove/global/trajectory`; frames
//! `<robot>/world` and `<robot>/sensor`; services `<robot>/control/reset` and
//! `<robot>/control/clear` through that robot's own queryables.

mod global;
mod robots;

use std::future::Future;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use ::foxglove::WebSocketServer;
use ::foxglove::websocket::Capability;

use super::foxglove::channels::{Channels, Listener};
use super::foxglove::{DEFAULT_ADDR, LiveViewError};
use crate::wire::foxglove::Names;
use crate::wire::proto;

pub use super::replica::MapReplica;

/// Topic of the monitor's own status (`egomap.v1.MonitorStatus`).
pub const TOPIC_MONITOR: &str = "/egomap/monitor";

/// Where and how the monitor serves and follows.
#[derive(Clone, Debug, PartialEq)]
pub struct MonitorOptions {
    /// The Foxglove WebSocket address (default `127.0.0.1:8765`, loopback; port 0 picks one).
    pub addr: SocketAddr,
    /// The first chunk of the servers' key prefixes (`egomap`: servers under `egomap/<robot>`).
    pub root: String,
    /// Messages queued per viewer before its oldest are dropped.
    pub message_backlog: usize,
    /// Poses kept in each robot's path.
    pub path_capacity: usize,
    /// Messages from Zenoh queued for the monitor's thread before new ones are dropped.
    pub queue_capacity: usize,
    /// How long a snapshot may take before it is counted as failed and asked again.
    pub snapshot_timeout: Duration,
    /// How often the monitor's status is sent (and a failed snapshot at most retried).
    pub status_period: Duration,
    /// The least time between two `global/map` requests to one robot (each costs its SLAM
    /// thread a build of the map: a few hundred ms for a few dozen keyframes).
    pub global_map_period: Duration,
}

impl Default for MonitorOptions {
    fn default() -> Self {
        Self {
            addr: DEFAULT_ADDR,
            root: "egomap".into(),
            message_backlog: 256,
            path_capacity: 10_000,
            queue_capacity: 1024,
            snapshot_timeout: Duration::from_secs(10),
            status_period: Duration::from_millis(500),
            global_map_period: Duration::from_secs(2),
        }
    }
}

/// Why the monitor could not start.
#[derive(Debug, thiserror::Error)]
pub enum MonitorError {
    /// The Foxglove server or a channel failed.
    #[error(transparent)]
    View(#[from] LiveViewError),
    /// A Zenoh subscriber could not be declared.
    #[error("monitor: cannot subscribe to {key}: {message}")]
    Subscribe {
        /// The key expression.
        key: String,
        /// Zenoh's message.
        message: String,
    },
}

/// What the monitor saw, when it stops.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MonitorReport {
    /// The last status.
    pub status: proto::MonitorStatus,
}

/// What a Zenoh callback hands to the monitor's thread.
enum Event {
    /// A robot's token appeared (`true`) or went away.
    Alive(String, bool),
    /// A `pose` payload.
    Pose(String, Vec<u8>),
    /// A `map/delta` payload.
    Delta(String, Vec<u8>),
    /// A `status` payload.
    Status(String, Vec<u8>),
    /// The reply to a snapshot request (the encoded snapshot, or why there is none).
    Snapshot(String, Result<Vec<u8>, String>),
    /// A `global/trajectory` payload.
    Trajectory(String, Vec<u8>),
    /// A `global/keyframes` payload.
    Keyframe(String, Vec<u8>),
    /// The reply to a `global/map` request (the encoded map, or why there is none).
    GlobalMap(String, Result<Vec<u8>, String>),
}

/// The counters the callbacks share with the thread.
#[derive(Default)]
struct Intake {
    dropped: AtomicU64,
    unknown_keys: AtomicU64,
}

/// The robot of a key `<root>/<robot>/…` (`None` for anything else).
fn robot_of<'a>(root: &str, key: &'a str) -> Option<&'a str> {
    let rest = key.strip_prefix(root)?.strip_prefix('/')?;
    let (robot, _) = rest.split_once('/')?;
    (!robot.is_empty()).then_some(robot)
}

/// Hands `event` to the thread without waiting; counts it when the queue is full.
fn hand_over(queue: &SyncSender<Event>, intake: &Intake, event: Event) {
    if let Err(TrySendError::Full(_)) = queue.try_send(event) {
        intake.dropped.fetch_add(1, Ordering::Relaxed);
    }
}

type Kind = fn(String, Vec<u8>) -> Event;

/// Runs the monitor on `session` until `shutdown` resolves. Needs a multi-threaded tokio runtime.
pub async fn run(
    session: &zenoh::Session,
    options: MonitorOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<MonitorReport, MonitorError> {
    let context = ::foxglove::Context::new();
    let channels = Arc::new(Channels::new(context.clone()));
    channels
        .declare_egomap(TOPIC_MONITOR, "egomap.v1.MonitorStatus")
        .map_err(LiveViewError::from)?;
    let viewers = Arc::new(AtomicU64::new(0));
    let listener = Listener {
        channels: channels.clone(),
        viewers,
    };
    let handle = WebSocketServer::new()
        .name("egomap view")
        .bind(options.addr.ip().to_string(), options.addr.port())
        .context(&context)
        .message_backlog_size(options.message_backlog)
        .capabilities([Capability::Services])
        .listener(Arc::new(listener))
        .start()
        .await
        .map_err(LiveViewError::from)?;
    tracing::info!(
        "egomap view: Foxglove on ws://{}:{}",
        options.addr.ip(),
        handle.port()
    );
    let handle = Arc::new(handle);
    let (queue, events) = std::sync::mpsc::sync_channel(options.queue_capacity.max(1));
    let intake = Arc::new(Intake::default());
    let root = options.root.clone();
    let alive_key = format!("{root}/*/alive");
    let tokens = {
        let (queue, intake, root) = (queue.clone(), intake.clone(), root.clone());
        session
            .liveliness()
            .declare_subscriber(&alive_key)
            .history(true)
            .callback(move |sample| {
                let Some(robot) = robot_of(&root, sample.key_expr().as_str()) else {
                    intake.unknown_keys.fetch_add(1, Ordering::Relaxed);
                    return;
                };
                let present = sample.kind() == zenoh::sample::SampleKind::Put;
                hand_over(&queue, &intake, Event::Alive(robot.to_owned(), present));
            })
            .await
            .map_err(|e| MonitorError::Subscribe {
                key: alive_key.clone(),
                message: e.to_string(),
            })?
    };
    let kinds: [(&str, Kind); 5] = [
        ("pose", Event::Pose),
        ("map/delta", Event::Delta),
        ("status", Event::Status),
        ("global/trajectory", Event::Trajectory),
        ("global/keyframes", Event::Keyframe),
    ];
    let mut subscribers = Vec::new();
    for (suffix, kind) in kinds {
        let key = format!("{root}/*/{suffix}");
        let (queue, intake, root) = (queue.clone(), intake.clone(), root.clone());
        let subscriber = session
            .declare_subscriber(&key)
            .callback(move |sample| {
                let Some(robot) = robot_of(&root, sample.key_expr().as_str()) else {
                    intake.unknown_keys.fetch_add(1, Ordering::Relaxed);
                    return;
                };
                let payload = sample.payload().to_bytes().into_owned();
                hand_over(&queue, &intake, kind(robot.to_owned(), payload));
            })
            .await
            .map_err(|e| MonitorError::Subscribe {
                key: key.clone(),
                message: e.to_string(),
            })?;
        subscribers.push(subscriber);
    }
    let stop = Arc::new(AtomicBool::new(false));
    let report = Arc::new(Mutex::new(proto::MonitorStatus::default()));
    let worker = robots::Worker {
        session: session.clone(),
        runtime: tokio::runtime::Handle::current(),
        server: handle.clone(),
        channels,
        options: options.clone(),
        intake: intake.clone(),
        queue,
        stop: stop.clone(),
        report: report.clone(),
        robots: Default::default(),
    };
    let thread = std::thread::Builder::new()
        .name("egomap-monitor".into())
        .spawn(move || worker.run(&events))
        .map_err(LiveViewError::from)?;
    shutdown.await;
    drop(tokens);
    drop(subscribers);
    stop.store(true, Ordering::Relaxed);
    let joined = tokio::task::spawn_blocking(move || thread.join()).await;
    if !matches!(joined, Ok(Ok(()))) {
        tracing::error!("the monitor's thread panicked");
    }
    match Arc::try_unwrap(handle) {
        Ok(handle) => {
            let _ = handle.stop().wait().await;
        }
        Err(_) => tracing::warn!("monitor: the Foxglove server is still shared; not stopped"),
    }
    let status = report.lock().unwrap_or_else(|p| p.into_inner()).clone();
    Ok(MonitorReport { status })
}

/// The names of `robot` in the view.
fn names(robot: &str) -> Names {
    Names::robot(robot)
}

#[cfg(test)]
mod tests {
    use super::robot_of;

    #[test]
    fn the_robot_is_the_chunk_after_the_root() {
        assert_eq!(robot_of("egomap", "egomap/r1/map/delta"), Some("r1"));
        assert_eq!(robot_of("egomap", "egomap/r1/pose"), Some("r1"));
        assert_eq!(robot_of("egomap", "egomapx/r1/pose"), None);
        assert_eq!(robot_of("egomap", "egomap//pose"), None);
        assert_eq!(robot_of("egomap", "other/r1/pose"), None);
    }
}
