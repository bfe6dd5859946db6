//! The live view: a Foxglove WebSocket server (the `foxglove` crate's, protocol
//! `foxglove.sdk.v1`) that shows the map server's state as it maps.
//!
//! Channels (Foxglove's own schemas from [`crate::wire::foxglove`], protobuf encoded): the map
//! per level (`/foxglove/map/level<i>`, `foxglove.VoxelGrid`), the scan
//! (`/foxglove/scan`, `foxglove.PointCloud` in the sensor frame), `/tf` (world → sensor),
//! the pose (`/foxglove/pose`), the pose with its covariance (`/foxglove/odometry`), the path
//! (`/foxglove/path`), the server's status (`/egomap/status`, `egomap.v1.Status`) and, with
//! `--slam`, the global map (`/foxglove/global/map`, `foxglove.PointCloud` in the world frame)
//! and the optimised trajectory (`/foxglove/global/trajectory`, `foxglove.PosesInFrame`), which
//! the SLAM thread hands to the same feed (`GlobalFrame`). A viewer
//! that subscribes late gets each channel's newest message at once. Services `control/reset` and
//! `control/clear` go to the server's own queryables over Zenoh, so they take the same path
//! (job lane, permission, reply) as any other client's.
//!
//! Cost and isolation: the mapping thread only hands a frame (the published state, which it
//! makes anyway, the scan's points and the covariance) to a keep-newest [`super::feed::Feed`]; the
//! drawing runs on the view's own thread. A frame the view had no time to draw is replaced and
//! counted (`status.viewer_frames_dropped`). The crate never blocks the drawing thread on a
//! viewer either: each viewer has a bounded queue (`message_backlog` messages) that loses its
//! oldest messages when the viewer does not read (the crate does not report how many).

pub(crate) mod channels;
pub(crate) mod robot;
pub(crate) mod services;

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use ::foxglove::{WebSocketServer, WebSocketServerHandle};

use self::channels::{Channels, Listener};
use self::robot::RobotView;
pub use self::robot::TOPIC_STATUS;
use super::client::Client;
use super::feed::{Feed, Frame, GlobalFrame, ViewerCounters, Waited};
use super::transport::Context;
use crate::wire::foxglove::Names;

/// Where and how the live view serves.
#[derive(Clone, Debug, PartialEq)]
pub struct LiveViewOptions {
    /// The address to listen on (default `127.0.0.1:8765`: loopback, never a public address
    /// unless asked; port 0 picks a free port).
    pub addr: SocketAddr,
    /// Messages queued per viewer before its oldest are dropped.
    pub message_backlog: usize,
    /// Poses kept in the path (the oldest go first).
    pub path_capacity: usize,
}

/// The default address of the live view.
pub const DEFAULT_ADDR: SocketAddr =
    SocketAddr::new(std::net::IpAddr::V4(std::net::Ipv4Addr::LOCALHOST), 8765);

impl Default for LiveViewOptions {
    fn default() -> Self {
        Self {
            addr: DEFAULT_ADDR,
            message_backlog: 256,
            path_capacity: 10_000,
        }
    }
}

/// Why the live view could not start.
#[derive(Debug, thiserror::Error)]
pub enum LiveViewError {
    /// The WebSocket server or a channel failed.
    #[error("foxglove live view: {0}")]
    Foxglove(#[from] ::foxglove::FoxgloveError),
    /// The Zenoh client of the services failed.
    #[error("foxglove live view services: {0}")]
    Client(String),
    /// The drawing thread could not be started.
    #[error("cannot start the live view's thread: {0}")]
    Thread(#[from] std::io::Error),
}

/// A running live view.
pub(crate) struct LiveView {
    handle: WebSocketServerHandle,
    thread: std::thread::JoinHandle<()>,
    feed: Arc<Feed>,
}

impl LiveView {
    /// Starts the WebSocket server on `options.addr` and the drawing thread, fed by
    /// `counters.feed`. Needs a running tokio runtime.
    pub(crate) async fn start(
        session: &zenoh::Session,
        ctx: Arc<Context>,
        counters: Arc<ViewerCounters>,
        options: &LiveViewOptions,
    ) -> Result<Self, LiveViewError> {
        let context = ::foxglove::Context::new();
        let channels = Arc::new(Channels::new(context.clone()));
        let levels = ctx.state.load().view.num_levels();
        let robot = RobotView::new(Names::single(), options.path_capacity);
        declare_channels(&robot, &channels, levels)?;
        if ctx.slam.is_some() {
            robot.declare_global(&channels)?;
        }
        let client = Client::new(session, &ctx.keys.prefix, Duration::from_secs(10))
            .await
            .map_err(|e| LiveViewError::Client(e.to_string()))?;
        let listener = Listener {
            channels: channels.clone(),
            viewers: counters.connected.clone(),
        };
        let handle = WebSocketServer::new()
            .name(format!("egomap {}", ctx.config.robot))
            .bind(options.addr.ip().to_string(), options.addr.port())
            .context(&context)
            .message_backlog_size(options.message_backlog)
            .listener(Arc::new(listener))
            .services(services::services(Arc::new(client), ""))
            .start()
            .await?;
        tracing::info!(
            "foxglove live view on ws://{}:{}",
            options.addr.ip(),
            handle.port()
        );
        let feed = counters.feed.clone();
        let drawing = Drawing {
            ctx,
            channels,
            counters,
            robot,
        };
        let thread = std::thread::Builder::new()
            .name("egomap-foxglove".into())
            .spawn(move || drawing.run())?;
        Ok(Self {
            handle,
            thread,
            feed,
        })
    }

    /// Stops the server and the drawing thread.
    pub(crate) async fn stop(self) {
        self.feed.close();
        let _ = self.handle.stop().wait().await;
        if self.thread.join().is_err() {
            tracing::error!("the live view's thread panicked");
        }
    }
}

fn declare_channels(
    robot: &RobotView,
    channels: &Channels,
    levels: usize,
) -> Result<(), ::foxglove::FoxgloveError> {
    robot.declare_levels(channels, levels)?;
    robot.declare_scan(channels)?;
    robot.declare_pose_and_status(channels)
}

/// The drawing thread's state.
struct Drawing {
    ctx: Arc<Context>,
    channels: Arc<Channels>,
    counters: Arc<ViewerCounters>,
    robot: RobotView,
}

impl Drawing {
    fn run(mut self) {
        let period = Duration::from_secs_f64(self.ctx.config.status_period_secs);
        loop {
            match self.counters.feed.wait(period) {
                Waited::Frame(frame) => self.draw(&frame),
                Waited::Global(global) => self.draw_global(&global),
                Waited::Idle => {}
                Waited::Closed => break,
            }
            self.robot.draw_status(&self.channels, &self.ctx.status());
        }
    }

    fn draw(&mut self, frame: &Frame) {
        let state = &frame.state;
        let stamp = frame.stamp_secs;
        let (robot, channels) = (&mut self.robot, &*self.channels);
        for (level, size) in state.cell_sizes.iter().enumerate() {
            let cells = state.view.occupied_on_level(level);
            robot.draw_level(channels, level, &cells, *size, stamp);
        }
        let pose = state.world_from_sensor;
        let integrated = state.id.scans_integrated;
        robot.draw_pose(channels, stamp, integrated, &pose, &frame.covariance);
        robot.draw_scan(channels, &frame.points, stamp);
        self.counters.frames_sent.fetch_add(1, Ordering::Relaxed);
    }

    fn draw_global(&self, global: &GlobalFrame) {
        let (robot, channels) = (&self.robot, &*self.channels);
        if let Some(map) = &global.map {
            robot.draw_global_map(channels, map, global.stamp_secs);
        }
        if let Some(trajectory) = &global.trajectory {
            robot.draw_global_trajectory(channels, trajectory, global.stamp_secs);
        }
        self.counters.frames_sent.fetch_add(1, Ordering::Relaxed);
    }
}
