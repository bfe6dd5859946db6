//! The monitor's thread: one entry per robot (its map copy, its channels, its counters), fed by
//! the Zenoh callbacks' queue; snapshots are asked from here, never from a callback.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use ::foxglove::WebSocketServerHandle;
use nalgebra::Matrix6;
use prost::Message;
use zenoh::Wait;

use super::global::GlobalLayer;
use super::{Event, Intake, MonitorOptions, TOPIC_MONITOR, hand_over, names};
use crate::math::Pose;
use crate::server::client::{Client, server_error};
use crate::server::foxglove::channels::Channels;
use crate::server::foxglove::robot::RobotView;
use crate::server::foxglove::services;
use crate::server::keys::{Endpoint, Keys};
use crate::server::query::request::Request;
use crate::server::replica::{Applied, MapReplica, ReplicaError};
use crate::wire::{self, proto};

/// One robot.
pub(super) struct Robot {
    view: RobotView,
    keys: Keys,
    copy: Option<MapReplica>,
    /// A snapshot is needed (appeared, gap, failure).
    wants_snapshot: bool,
    /// When the last snapshot was asked.
    asked: Option<Instant>,
    /// The last snapshot asked has not been answered yet.
    pending: bool,
    /// Levels whose drawing is out of date.
    dirty: BTreeSet<usize>,
    /// Map channels declared so far.
    levels_declared: usize,
    /// The services were added to the view.
    services: bool,
    /// Its allocentric layer (`--slam`).
    global: GlobalLayer,
    counters: proto::MonitorRobot,
}

/// The thread's state.
pub(super) struct Worker {
    pub(super) session: zenoh::Session,
    pub(super) runtime: tokio::runtime::Handle,
    pub(super) server: Arc<WebSocketServerHandle>,
    pub(super) channels: Arc<Channels>,
    pub(super) options: MonitorOptions,
    pub(super) intake: Arc<Intake>,
    /// The queue's own sender: snapshot replies come back through it.
    pub(super) queue: SyncSender<Event>,
    pub(super) stop: Arc<AtomicBool>,
    pub(super) report: Arc<Mutex<proto::MonitorStatus>>,
    pub(super) robots: BTreeMap<String, Robot>,
}

impl Worker {
    /// Handles events until stopped: each batch (what is queued) first, then the snapshots it
    /// calls for, then one drawing of what changed; the status every `status_period`.
    pub(super) fn run(mut self, events: &Receiver<Event>) {
        let period = self.options.status_period;
        let mut last_status = Instant::now();
        while !self.stop.load(Ordering::Relaxed) {
            match events.recv_timeout(period.min(Duration::from_millis(100))) {
                Ok(event) => {
                    self.handle(event);
                    // At most one queue's worth before drawing, so a flood cannot starve it.
                    for event in events.try_iter().take(self.options.queue_capacity) {
                        self.handle(event);
                    }
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
            self.ask_snapshots();
            self.ask_global_maps();
            self.draw_maps();
            if last_status.elapsed() >= period {
                self.publish_status();
                last_status = Instant::now();
            }
        }
        self.publish_status();
    }

    fn robot(&mut self, name: &str) -> &mut Robot {
        let Self {
            robots,
            channels,
            options,
            ..
        } = self;
        robots.entry(name.to_owned()).or_insert_with(|| {
            tracing::info!("egomap view: robot {name} appeared");
            let view = RobotView::new(names(name), options.path_capacity);
            if let Err(e) = view.declare_pose_and_status(channels) {
                tracing::warn!("egomap view: channels of {name}: {e}");
            }
            Robot {
                view,
                keys: Keys::new(format!("{}/{name}", options.root)),
                copy: None,
                wants_snapshot: true,
                asked: None,
                pending: false,
                dirty: BTreeSet::new(),
                levels_declared: 0,
                services: false,
                global: GlobalLayer::default(),
                counters: proto::MonitorRobot {
                    robot: name.to_owned(),
                    alive: true,
                    ..Default::default()
                },
            }
        })
    }

    fn handle(&mut self, event: Event) {
        match event {
            Event::Alive(name, present) => {
                let robot = self.robot(&name);
                if present && !robot.counters.alive {
                    tracing::info!("egomap view: robot {name} is back");
                    robot.wants_snapshot = true;
                    robot.asked = None;
                } else if !present {
                    tracing::info!("egomap view: robot {name} went away (its last map stays)");
                }
                robot.counters.alive = present;
            }
            Event::Pose(name, bytes) => self.pose(&name, &bytes),
            Event::Delta(name, bytes) => self.delta(&name, &bytes),
            Event::Status(name, bytes) => {
                let channels = self.channels.clone();
                let robot = self.robot(&name);
                match proto::Status::decode(bytes.as_slice()) {
                    Ok(status) => robot.view.draw_status(&channels, &status),
                    Err(e) => malformed(robot, "status", &e),
                }
            }
            Event::Snapshot(name, reply) => self.snapshot_reply(&name, reply),
            Event::Trajectory(name, bytes) => {
                let channels = self.channels.clone();
                let robot = self.robot(&name);
                let (view, counters) = (&robot.view, &mut robot.counters);
                if let Err(e) = robot.global.trajectory(view, &channels, counters, &bytes) {
                    malformed(robot, "global trajectory", &e);
                }
            }
            Event::Keyframe(name, bytes) => {
                let channels = self.channels.clone();
                let robot = self.robot(&name);
                let (view, counters) = (&robot.view, &mut robot.counters);
                if let Err(e) = robot.global.keyframe(view, &channels, counters, &bytes) {
                    malformed(robot, "global keyframe", &e);
                }
            }
            Event::GlobalMap(name, reply) => {
                let channels = self.channels.clone();
                let robot = self.robot(&name);
                let (view, counters) = (&robot.view, &mut robot.counters);
                if let Err(e) = robot.global.map_reply(view, &channels, counters, reply) {
                    tracing::warn!("egomap view: global map of {name}: {e}");
                }
            }
        }
    }

    fn pose(&mut self, name: &str, bytes: &[u8]) {
        let channels = self.channels.clone();
        let robot = self.robot(name);
        let decoded = proto::PoseEstimate::decode(bytes)
            .map_err(wire::WireError::from)
            .and_then(|p| {
                let pose = p
                    .world_from_sensor
                    .as_ref()
                    .ok_or(wire::WireError::Missing("world_from_sensor"))?;
                let pose = Pose::try_from(pose)?;
                let covariance = wire::covariance_from_proto(&p.covariance)?;
                Ok((
                    p.stamp_secs,
                    pose,
                    covariance.unwrap_or_else(Matrix6::zeros),
                ))
            });
        match decoded {
            Ok((stamp, pose, covariance)) => {
                robot.counters.poses += 1;
                let integrated = robot.counters.poses;
                robot
                    .view
                    .draw_pose(&channels, stamp, integrated, &pose, &covariance);
            }
            Err(e) => malformed(robot, "pose", &e),
        }
    }

    fn delta(&mut self, name: &str, bytes: &[u8]) {
        let robot = self.robot(name);
        let delta = match proto::MapDelta::decode(bytes) {
            Ok(d) => d,
            Err(e) => return malformed(robot, "delta", &e),
        };
        let Some(copy) = robot.copy.as_mut() else {
            // Before the first snapshot: the snapshot, asked next, holds it.
            robot.wants_snapshot = true;
            return;
        };
        match copy.apply_listing(&delta) {
            Ok((Applied::Applied, levels)) => {
                robot.counters.deltas_applied += 1;
                robot.dirty.extend(levels);
            }
            Ok((Applied::Stale, _)) => robot.counters.deltas_stale += 1,
            Err(ReplicaError::Malformed { source, .. }) => malformed(robot, "delta", &source),
            Err(e) => {
                tracing::info!("egomap view: {name}: {e}; asking a new snapshot");
                robot.counters.gaps += 1;
                robot.wants_snapshot = true;
            }
        }
    }

    /// Asks a snapshot of every robot that wants one and has none pending (a failed one again
    /// after `status_period`; a reply lost in a full queue counts as failed after the timeout).
    fn ask_snapshots(&mut self) {
        let retry = self.options.status_period;
        let lost = self.options.snapshot_timeout + retry;
        let wanting: Vec<String> = self
            .robots
            .iter()
            .filter(|(_, r)| {
                let since = |d: Duration| r.asked.is_none_or(|t| t.elapsed() >= d);
                r.wants_snapshot && since(retry) && (!r.pending || since(lost))
            })
            .map(|(name, _)| name.clone())
            .collect();
        for name in wanting {
            self.snapshot(&name);
        }
    }

    /// Asks the global map of every robot whose graph changed since its last one was asked,
    /// at most every `global_map_period` (a reply lost in a full queue counts as failed after
    /// the timeout).
    fn ask_global_maps(&mut self) {
        let period = self.options.global_map_period;
        let lost = self.options.snapshot_timeout + period;
        let wanting: Vec<String> = (self.robots.iter())
            .filter(|(_, r)| r.global.map_due(period, lost))
            .map(|(name, _)| name.clone())
            .collect();
        for name in wanting {
            let reply = self.reply(&name, Event::GlobalMap);
            let (session, timeout) = (self.session.clone(), self.options.snapshot_timeout);
            let robot = self.robot(&name);
            let key = robot.keys.endpoint(Endpoint::GlobalMap);
            // The server's default voxel (0.2 m, `query::global_map::DEFAULT_VOXEL_M`).
            let request = Request::message(&proto::GlobalMapRequest::default());
            let sent = ask(&session, &key, request, timeout, reply);
            if let Err(e) = &sent {
                tracing::warn!("egomap view: global map of {name}: {e}");
            }
            robot.global.asked(sent.is_ok(), &mut robot.counters);
        }
    }

    /// Where the reply to a request about `name` goes: back into the queue as `kind`.
    fn reply(&self, name: &str, kind: fn(String, Result<Vec<u8>, String>) -> Event) -> Reply {
        Reply {
            robot: name.to_owned(),
            kind,
            queue: self.queue.clone(),
            intake: self.intake.clone(),
            answered: AtomicBool::new(false),
        }
    }

    /// Asks `name`'s snapshot; the reply (or its absence at the timeout) comes back as an
    /// [`Event::Snapshot`].
    fn snapshot(&mut self, name: &str) {
        let timeout = self.options.snapshot_timeout;
        let session = self.session.clone();
        let reply = self.reply(name, Event::Snapshot);
        let robot = self.robot(name);
        robot.asked = Some(Instant::now());
        robot.pending = true;
        let key = robot.keys.endpoint(Endpoint::Snapshot);
        let request = Request::message(&proto::MapSnapshotRequest {
            content: proto::SnapshotContent::OccupiedCells as u32,
            ..Default::default()
        });
        if let Err(e) = ask(&session, &key, request, timeout, reply) {
            robot.pending = false;
            robot.counters.snapshot_failures += 1;
            tracing::warn!("egomap view: snapshot of {name}: {e}");
        }
    }

    /// Installs `name`'s snapshot reply as its copy.
    fn snapshot_reply(&mut self, name: &str, reply: Result<Vec<u8>, String>) {
        let channels = self.channels.clone();
        let robot = self.robot(name);
        robot.pending = false;
        let got = reply.and_then(|bytes| {
            let copy = proto::MapSnapshot::decode(bytes.as_slice())
                .map_err(|e| ReplicaError::Malformed {
                    what: "snapshot",
                    source: e.into(),
                })
                .and_then(|snapshot| MapReplica::from_snapshot(&snapshot));
            copy.map_err(|e| {
                robot.counters.malformed += 1;
                e.to_string()
            })
        });
        match got {
            Ok(copy) => {
                let levels = copy.levels().len();
                if levels > robot.levels_declared {
                    if let Err(e) = robot.view.declare_levels(&channels, levels) {
                        tracing::warn!("egomap view: map channels of {name}: {e}");
                    }
                    robot.levels_declared = levels;
                }
                robot.dirty.extend(0..levels);
                let integrated = |c: &MapReplica| c.state().scans_integrated;
                if robot
                    .copy
                    .as_ref()
                    .is_some_and(|old| integrated(&copy) < integrated(old))
                {
                    // Reset or restarted: the path starts again.
                    robot.view.clear_path();
                }
                robot.copy = Some(copy);
                robot.wants_snapshot = false;
                robot.counters.snapshots += 1;
            }
            Err(e) => {
                tracing::warn!("egomap view: snapshot of {name}: {e}");
                robot.counters.snapshot_failures += 1;
            }
        }
        self.add_services(name);
    }

    /// Adds the robot's reset and clear services to the view, once.
    fn add_services(&mut self, name: &str) {
        let (session, runtime) = (self.session.clone(), self.runtime.clone());
        let server = self.server.clone();
        let timeout = self.options.snapshot_timeout;
        let robot = self.robot(name);
        if robot.services {
            return;
        }
        let prefix = robot.keys.prefix.clone();
        match runtime.block_on(Client::new(&session, &prefix, timeout)) {
            Ok(client) => {
                let added =
                    server.add_services(services::services(Arc::new(client), &format!("{name}/")));
                match added {
                    Ok(()) => robot.services = true,
                    Err(e) => tracing::warn!("egomap view: services of {name}: {e}"),
                }
            }
            Err(e) => tracing::warn!("egomap view: client of {prefix}: {e}"),
        }
    }

    /// Draws the levels that changed since they were last drawn.
    fn draw_maps(&mut self) {
        for robot in self.robots.values_mut() {
            let Some(copy) = &robot.copy else {
                continue;
            };
            let stamp = copy.state().stamp_secs;
            for level in std::mem::take(&mut robot.dirty) {
                let Some(l) = copy.levels().get(level) else {
                    continue;
                };
                let cells = copy.cells(level);
                robot
                    .view
                    .draw_level(&self.channels, level, &cells, l.cell_size_m, stamp);
            }
        }
    }

    fn publish_status(&mut self) {
        let mut status = proto::MonitorStatus {
            robots: Vec::with_capacity(self.robots.len()),
            events_dropped: self.intake.dropped.load(Ordering::Relaxed),
            unknown_keys: self.intake.unknown_keys.load(Ordering::Relaxed),
        };
        for robot in self.robots.values() {
            let mut counters = robot.counters.clone();
            counters.snapshot_pending = robot.pending;
            if let Some(copy) = &robot.copy {
                counters.state = Some(copy.state());
                counters.cells = copy.levels().iter().map(|l| l.cells.len() as u64).sum();
            }
            status.robots.push(counters);
        }
        self.channels.log(TOPIC_MONITOR, &status);
        *self.report.lock().unwrap_or_else(|p| p.into_inner()) = status;
    }
}

fn malformed(robot: &mut Robot, what: &str, error: &dyn std::fmt::Display) {
    robot.counters.malformed += 1;
    tracing::warn!(
        "egomap view: malformed {what} from {}: {error}",
        robot.counters.robot
    );
}

/// Where a request's reply goes: the monitor's queue, once, as `kind`; when the query ends
/// without a reply (the timeout), its drop says so.
struct Reply {
    robot: String,
    kind: fn(String, Result<Vec<u8>, String>) -> Event,
    queue: SyncSender<Event>,
    intake: Arc<Intake>,
    answered: AtomicBool,
}

impl Reply {
    fn send(&self, result: Result<Vec<u8>, String>) {
        if !self.answered.swap(true, Ordering::Relaxed) {
            let event = (self.kind)(self.robot.clone(), result);
            hand_over(&self.queue, &self.intake, event);
        }
    }
}

impl Drop for Reply {
    fn drop(&mut self) {
        self.send(Err(format!("no reply from {} in time", self.robot)));
    }
}

/// Sends `request` to the queryable `key` without waiting: the first reply, or the query's end
/// after `timeout`, goes to `reply`.
fn ask(
    session: &zenoh::Session,
    key: &str,
    request: Request,
    timeout: Duration,
    reply: Reply,
) -> Result<(), String> {
    let encoding = zenoh::bytes::Encoding::APPLICATION_PROTOBUF
        .with_schema(request.schema.clone().unwrap_or_default());
    session
        .get(key)
        .payload(request.payload.unwrap_or_default())
        .encoding(encoding)
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .timeout(timeout)
        .callback(move |answer| {
            reply.send(match answer.result() {
                Ok(sample) => Ok(sample.payload().to_bytes().into_owned()),
                Err(error) => Err(server_error(&error.payload().to_bytes()).to_string()),
            });
        })
        .wait()
        .map_err(|e| e.to_string())
}
