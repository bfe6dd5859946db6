//! The Zenoh map server over real Zenoh sessions on unix sockets in a temp dir (multicast
//! scouting off everywhere), with a timeout on every await.

mod bad_input;
mod distribution;
mod foxglove;
mod hardening;
mod imu;
mod lines;
mod monitor;
mod pipeline;
mod process;
mod python;
mod queries;
mod slam;
mod slam_view;

use std::future::IntoFuture;
use std::path::Path;
use std::time::Duration;

use egomap::server::client::{Client, ClientError, ScanPublisher, loopback_config};
use egomap::server::{Mapper, ServerConfig, ServerOptions, ServerReport};
use tokio::sync::oneshot;

/// Every await in these tests is bounded by this: a bound against a hang, not a timing target
/// (a SLAM test on two loaded cores took 20 s for one await, and failed at the old 20 s).
pub const TIMEOUT: Duration = Duration::from_secs(60);

/// `fut`, or a panic naming `what` after [`TIMEOUT`].
pub async fn within<T>(what: &str, fut: impl IntoFuture<Output = T>) -> T {
    match tokio::time::timeout(TIMEOUT, fut).await {
        Ok(value) => value,
        Err(_) => panic!("timed out after {TIMEOUT:?}: {what}"),
    }
}

/// A unix-socket endpoint in `dir`.
pub fn socket(dir: &Path, name: &str) -> String {
    format!(
        "unixsock-stream/{}",
        dir.join(format!("{name}.sock")).display()
    )
}

/// A Zenoh config: `mode`, listening on `listen`, connecting to `connect`, multicast off.
pub fn zenoh_config(mode: &str, listen: &[&str], connect: &[&str]) -> zenoh::Config {
    loopback_config(mode, listen, connect).expect("valid zenoh config")
}

/// Opens a session.
pub async fn open(config: zenoh::Config) -> zenoh::Session {
    within("open a zenoh session", zenoh::open(config))
        .await
        .expect("zenoh session")
}

/// A server running in this process.
pub struct Running {
    stop: Option<oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<Result<ServerReport, egomap::server::ServerError>>,
}

impl Running {
    /// Starts `mapper` under `config` on `session`.
    pub fn start<M: Mapper>(session: zenoh::Session, config: ServerConfig, mapper: M) -> Self {
        Self::start_with(session, config, mapper, ServerOptions::default())
    }

    /// [`Running::start`] with options.
    pub fn start_with<M: Mapper>(
        session: zenoh::Session,
        config: ServerConfig,
        mapper: M,
        options: ServerOptions,
    ) -> Self {
        let (stop, stopped) = oneshot::channel::<()>();
        let shutdown = async move {
            let _ = stopped.await;
        };
        let task = tokio::spawn(egomap::server::run(
            session, config, mapper, shutdown, options,
        ));
        Self {
            stop: Some(stop),
            task,
        }
    }

    /// Stops the server and returns its report.
    pub async fn stop(mut self) -> ServerReport {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        within("server stops", &mut self.task)
            .await
            .expect("server task")
            .expect("server result")
    }
}

/// The simulated indoor MAV flight of `seed` with the rotating 2D scanner.
pub fn indoor_flight(seed: u64) -> egomap::sim::Simulation {
    use egomap::sim::{OdometryModel, ScannerKind, ScannerModel, Simulation, Trajectory, World};
    Simulation::new(
        World::indoor(),
        ScannerModel::new(ScannerKind::Rotating2d),
        Trajectory::mav_flight("indoor", seed).expect("indoor flight"),
        OdometryModel::default(),
        seed,
    )
}

/// Asserts that the pose a server published for scan `what` is the library's `expected`, bit
/// for bit but for the wall-clock timings (compared as bytes: a NaN residual equals itself).
pub fn assert_served_pose(
    served: egomap::wire::proto::PoseEstimate,
    expected: &egomap::pipeline::PoseEstimate,
    what: &str,
) {
    use prost::Message;
    let strip = |mut pose: egomap::wire::proto::PoseEstimate| {
        pose.timings = None;
        pose
    };
    let (served, expected) = (
        strip(served),
        strip(egomap::server::pose_to_proto(expected)),
    );
    assert_eq!(
        served.encode_to_vec(),
        expected.encode_to_vec(),
        "{what}: {served:?} vs {expected:?}"
    );
}

/// The pose subscriber of a test client.
pub type Poses =
    zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

/// A server of the registration pipeline of `config` for `robot` on a unix socket `name` in
/// `dir`, a client session connected to it with its client, and a subscriber of its poses.
pub async fn served_pipeline(
    dir: &Path,
    name: &str,
    robot: &str,
    config: &egomap::Config,
) -> (Running, zenoh::Session, Client, Poses) {
    let endpoint = socket(dir, name);
    let session = open(zenoh_config("peer", &[endpoint.as_str()], &[])).await;
    let mapper = egomap::server::PipelineMapper::new(config).expect("valid config");
    let server = Running::start(session, server_config(robot), mapper);
    let prefix = format!("egomap/{robot}");
    let (session, client) = client(&endpoint, &prefix).await;
    let poses = within(
        "subscribe poses",
        session.declare_subscriber(format!("{prefix}/pose")),
    )
    .await
    .unwrap();
    (server, session, client, poses)
}

/// Runs `egomap serve` of `config` on `session` in a task until the sender is used (or
/// dropped); the task gives its report.
pub fn spawn_serve(
    session: zenoh::Session,
    config: egomap::Config,
) -> (
    oneshot::Sender<()>,
    tokio::task::JoinHandle<
        Result<egomap::app::serve::ServeReport, egomap::app::serve::ServeError>,
    >,
) {
    spawn_serve_with(session, config, egomap::app::serve::ServeOptions::default())
}

/// [`spawn_serve`] with `options`.
pub fn spawn_serve_with(
    session: zenoh::Session,
    config: egomap::Config,
    options: egomap::app::serve::ServeOptions,
) -> (
    oneshot::Sender<()>,
    tokio::task::JoinHandle<
        Result<egomap::app::serve::ServeReport, egomap::app::serve::ServeError>,
    >,
) {
    let (stop, stopped) = oneshot::channel::<()>();
    let served = tokio::spawn(async move {
        let shutdown = async move {
            let _ = stopped.await;
        };
        egomap::app::serve::serve(&session, &config, &options, shutdown).await
    });
    (stop, served)
}

/// A server config for `robot` with a fast status.
pub fn server_config(robot: &str) -> ServerConfig {
    ServerConfig {
        robot: robot.into(),
        status_period_secs: 0.2,
        queue_capacity: 64,
        ..ServerConfig::default()
    }
}

/// A client session connected to `endpoint` and a client of `prefix`, once the server answers.
pub async fn client(endpoint: &str, prefix: &str) -> (zenoh::Session, Client) {
    let session = open(zenoh_config("peer", &[], &[endpoint])).await;
    let client = within("declare queriers", Client::new(&session, prefix, TIMEOUT))
        .await
        .expect("client");
    within("server appears", client.wait_for_server(TIMEOUT))
        .await
        .expect("server found");
    (session, client)
}

/// The server's mapper in these tests: the map at the odometry's poses (deterministic, so a
/// reference instance in the test process holds the very same map).
pub fn test_mapper() -> egomap::server::PipelineMapper {
    egomap::server::PipelineMapper::odometry_only(egomap::pipeline::MapperConfig::default())
        .expect("default map config")
}

/// The scan publisher of `<prefix>` (blocking under congestion), once the server subscribes.
pub async fn scan_publisher(session: &zenoh::Session, prefix: &str) -> ScanPublisher {
    let keys = egomap::server::Keys::new(prefix);
    within(
        "server subscribes to scans",
        ScanPublisher::declare(session, &keys, TIMEOUT),
    )
    .await
    .expect("scan publisher")
}

/// Polls `status` until `done` holds.
pub async fn wait_for_status(
    client: &Client,
    done: impl Fn(&egomap::wire::proto::Status) -> bool,
) -> egomap::wire::proto::Status {
    within("status condition", async {
        loop {
            let status = client.status().await.expect("status");
            if done(&status) {
                return status;
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    })
    .await
}

/// A synthetic scan of a room seen from the origin: a wall at x = 4 m, a wall at y = -3 m and a
/// floor at z = -1 m, points every 0.1 m, stamped `seq · 0.1` s.
pub fn room_scan(seq: u64) -> egomap::Scan {
    let mut points = Vec::new();
    for i in 0..60 {
        for j in 0..30 {
            let (a, b) = (-3.0 + 0.1 * i as f32, -1.0 + 0.1 * j as f32);
            points.push(nalgebra::Vector3::new(4.0, a, b));
            points.push(nalgebra::Vector3::new(a, -3.0, b));
        }
        for j in 0..40 {
            points.push(nalgebra::Vector3::new(
                0.1 * j as f32,
                -3.0 + 0.1 * i as f32,
                -1.0,
            ));
        }
    }
    egomap::Scan::from_positions(seq, seq as f64 * 0.1, points)
}
