//! `egomap serve` as a function the tests call: the map server on a Zenoh session, with the
//! ROS 2 PointCloud2 input of `[ros2]` and the server's own MCAP recording of `[recording]`.

use std::future::Future;
use std::sync::Arc;
use std::sync::atomic::Ordering;

use zenoh::Session;

use super::config::Config;
use crate::config::ConfigError;
use crate::server::ros2::{Ros2Bridge, Ros2Setup};
use crate::server::{self, PipelineMapper, ServerError, ServerOptions, ServerReport};

/// How the server maps.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ServeOptions {
    /// Insert scans at the odometry's poses instead of registering them (external
    /// localisation).
    pub no_registration: bool,
    /// Who can reach the session (from its Zenoh config: [`server::Exposure::of_zenoh_config`]);
    /// decides whether `control/*` is served without `[server] allow_control`.
    pub exposure: server::Exposure,
    /// A Foxglove live view (`egomap serve --foxglove`).
    pub foxglove: Option<server::foxglove::LiveViewOptions>,
    /// Run the allocentric layer on its own thread (`--slam`; `[slam] enabled = true` turns it
    /// on too): `global/trajectory`, `global/keyframes`, `global/map`.
    pub slam: bool,
}

/// What a served session did, returned when it stops.
#[derive(Clone, Debug, PartialEq)]
pub struct ServeReport {
    /// The server's last status.
    pub server: ServerReport,
    /// What the ROS 2 node did, when `[ros2]` is active.
    pub ros2: Option<Ros2Counts>,
    /// The recording, when `[recording] path` is set.
    #[cfg(feature = "mcap")]
    pub recording: Option<super::LiveReport>,
}

/// What the ROS 2 node did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Ros2Counts {
    /// Clouds and odometry samples decoded and forwarded.
    pub forwarded: u64,
    /// Messages refused (type hash, CDR, frame id), all counted in `status.ros2_rejected_*`.
    pub malformed: u64,
    /// Messages published (Odometry, TF, PointCloud2).
    pub published: u64,
}

/// Why serving failed.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The server failed.
    #[error(transparent)]
    Server(#[from] ServerError),
    /// The ROS 2 input could not be declared.
    #[error("ROS 2 input: {0}")]
    Ros2(String),
    /// The recording could not be started or finished.
    #[error("recording: {0}")]
    Recording(String),
}

/// Serves `config`'s map on `session` until `shutdown` resolves: the server, the ROS 2 input
/// when `[ros2] pointcloud_topic` is set, and a recording of the key space when
/// `[recording] path` is set. Must run on a multi-threaded tokio runtime.
pub async fn serve(
    session: &Session,
    config: &Config,
    options: &ServeOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<ServeReport, ServeError> {
    config.validate()?;
    let prefix = config.server.key_prefix();
    let setup = Ros2Setup {
        config: &config.ros2,
        frames: &config.frames,
        prefix: &prefix,
        levels: config.map.levels,
    };
    let bridge = crate::server::ros2::start(session, setup)
        .await
        .map_err(|e| ServeError::Ros2(e.to_string()))?;
    let slam_on = options.slam || config.slam.enabled;
    let recording = Recording::start(session, config, slam_on)?;
    let server_options = ServerOptions {
        recorder_dropped: recording.dropped(),
        exposure: options.exposure.clone(),
        ros2: bridge.as_ref().map(|b| b.counters.clone()),
        base_from_sensor: config.frames.base_from_sensor(),
        foxglove: options.foxglove.clone(),
        assembler: config.assembler.clone(),
        slam: slam_on.then(|| server::SlamSetup {
            slam: config.slam.clone(),
            map: config.map.clone(),
            registration: config.registration.clone(),
        }),
    };
    let mapper = if options.no_registration {
        PipelineMapper::odometry_only(config)
    } else {
        PipelineMapper::new(config)
    };
    let served = match mapper {
        Ok(mapper) => {
            let server = config.server.clone();
            server::run(session.clone(), server, mapper, shutdown, server_options).await
        }
        Err(e) => Err(e.into()),
    };
    let ros2 = bridge.as_ref().map(counts);
    let recorded = recording.stop().await;
    let server = served?;
    #[cfg(not(feature = "mcap"))]
    recorded?;
    Ok(ServeReport {
        server,
        ros2,
        #[cfg(feature = "mcap")]
        recording: recorded?,
    })
}

fn counts(bridge: &Ros2Bridge) -> Ros2Counts {
    let c = &bridge.counters;
    Ros2Counts {
        forwarded: c.forwarded.load(Ordering::Relaxed),
        malformed: c.rejected(),
        published: c.published.load(Ordering::Relaxed),
    }
}

/// The server's own recording, on its own subscribers (never stalls the mapping thread).
#[cfg(feature = "mcap")]
struct Recording(Option<RecordingTask>);

/// The recording task, its stop signal and the recorder's drop counter.
#[cfg(feature = "mcap")]
type RecordingTask = (
    tokio::task::JoinHandle<Result<super::LiveReport, super::RunError>>,
    tokio::sync::oneshot::Sender<()>,
    Arc<std::sync::atomic::AtomicU64>,
);

#[cfg(feature = "mcap")]
impl Recording {
    /// With `slam`, the global map is recorded with each snapshot.
    fn start(session: &Session, config: &Config, slam: bool) -> Result<Self, ServeError> {
        let Some(path) = &config.recording.path else {
            return Ok(Self(None));
        };
        let mut recorder_config = config.recording.recorder();
        recorder_config.metadata = super::recording_config::recording_metadata(config);
        let recorder =
            crate::io::mcap::record::Recorder::create(std::path::Path::new(path), &recorder_config)
                .map_err(|e| ServeError::Recording(e.to_string()))?;
        let dropped = recorder.dropped_counter();
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let (session, prefix) = (session.clone(), config.server.key_prefix());
        let queries = super::RecordQueries {
            snapshot_period_secs: config.recording.snapshot_period_secs,
            global_map_voxel_m: slam.then_some(config.slam.view_voxel_m),
        };
        tracing::info!("recording into {path}");
        let task = tokio::spawn(async move {
            let shutdown = async move {
                let _ = stopped.await;
            };
            super::record_server(&session, &prefix, recorder, queries, shutdown).await
        });
        Ok(Self(Some((task, stop, dropped))))
    }

    fn dropped(&self) -> Option<Arc<std::sync::atomic::AtomicU64>> {
        self.0.as_ref().map(|(_, _, d)| d.clone())
    }

    async fn stop(self) -> Result<Option<super::LiveReport>, ServeError> {
        let Some((task, stop, _)) = self.0 else {
            return Ok(None);
        };
        let _ = stop.send(());
        let report = task
            .await
            .map_err(|e| ServeError::Recording(format!("the recording task failed: {e}")))?
            .map_err(|e| ServeError::Recording(e.to_string()))?;
        Ok(Some(report))
    }
}

/// Without the `mcap` feature a configured recording is refused.
#[cfg(not(feature = "mcap"))]
struct Recording;

#[cfg(not(feature = "mcap"))]
impl Recording {
    fn start(_: &Session, config: &Config, _: bool) -> Result<Self, ServeError> {
        match &config.recording.path {
            Some(_) => Err(ServeError::Recording(
                "[recording] path needs the `mcap` feature".into(),
            )),
            None => Ok(Self),
        }
    }

    fn dropped(&self) -> Option<Arc<std::sync::atomic::AtomicU64>> {
        None
    }

    async fn stop(self) -> Result<(), ServeError> {
        Ok(())
    }
}
