//! `server::run`: assembles the inbox, the telemetry, the state and the transport on a Zenoh
//! session, starts the mapping thread, publishes the status until `shutdown` resolves, then
//! undeclares everything and joins the thread.

use std::future::Future;
use std::sync::Arc;
use std::sync::atomic::AtomicU64;
use std::time::Duration;

use prost::Message;
use zenoh::Session;

use super::config::ServerConfig;
use super::exposure::Exposure;
use super::inbox::{Capacities, Inbox};
use super::keys::Keys;
use super::mapper::Mapper;
use super::mapping::mapping_loop;
use super::slam::{SlamOutputs, slam_loop};
use super::slam_link::{SlamLink, SlamSetup};
use super::state::{LatestState, Published, StateId};
use super::telemetry::Telemetry;
use super::transport::{self, Context, DeclareError, Outputs};
use crate::assembler::{Assembler, AssemblerConfig};
use crate::config::ConfigError;
use crate::wire::proto;

/// What the process around the server tells it.
#[derive(Clone, Debug, Default)]
pub struct ServerOptions {
    /// The drop counter of a recorder of this server's key space (`status.recorder_dropped`).
    pub recorder_dropped: Option<Arc<AtomicU64>>,
    /// Who can reach the session ([`Exposure::of_zenoh_config`]); decides whether `control/*`
    /// is served without `[server] allow_control = true`. Default: in-process or loopback.
    pub exposure: Exposure,
    /// The ROS 2 bridge's counters (`status.ros2_*`), when `[ros2]` runs.
    pub ros2: Option<Arc<super::telemetry::Ros2Counters>>,
    /// `base_from_sensor` of `[frames]` (identity by default): the `pose` messages also carry
    /// `world_from_base`.
    pub base_from_sensor: crate::math::Pose,
    /// A Foxglove live view of the map (`egomap serve --foxglove`); none by default.
    pub foxglove: Option<super::foxglove::LiveViewOptions>,
    /// How lines and rotator readings on `line` and `rotator` become scans.
    pub assembler: AssemblerConfig,
    /// The allocentric layer on its own thread (`serve --slam`, `[slam] enabled`); none by
    /// default.
    pub slam: Option<SlamSetup>,
}

/// What the server did, returned when it stops.
#[derive(Clone, Debug, PartialEq)]
pub struct ServerReport {
    /// The last status (counters since start).
    pub status: proto::Status,
}

/// Why the server could not start or stopped abnormally.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    /// The server configuration is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A Zenoh declaration failed.
    #[error(transparent)]
    Zenoh(#[from] DeclareError),
    /// The mapping thread could not be started.
    #[error("cannot start the mapping thread: {0}")]
    Thread(#[from] std::io::Error),
    /// The mapping thread panicked (a bug).
    #[error("the mapping thread panicked")]
    MapperPanicked,
    /// The SLAM thread panicked (a bug).
    #[error("the SLAM thread panicked")]
    SlamPanicked,
    /// The Foxglove live view could not start.
    #[error(transparent)]
    LiveView(#[from] super::foxglove::LiveViewError),
}

/// Serves `mapper`'s map on `session` under `config`'s key space until `shutdown` resolves.
///
/// Must run on a multi-threaded tokio runtime (Zenoh's requirement).
pub async fn run<M: Mapper>(
    session: Session,
    config: ServerConfig,
    mapper: M,
    shutdown: impl Future<Output = ()>,
    options: ServerOptions,
) -> Result<ServerReport, ServerError> {
    config.validate()?;
    let assembler = Assembler::new(options.assembler.clone())?;
    let control_allowed = config.allow_control || options.exposure.is_local();
    if !options.exposure.is_local() {
        tracing::warn!(
            "egomap serve: {}; control/* is {}",
            options.exposure,
            if config.allow_control {
                "served ([server] allow_control = true)"
            } else {
                "refused (set [server] allow_control = true to serve it)"
            }
        );
    }
    let live_view = options.foxglove.clone();
    let ctx = Arc::new(context(
        &config,
        &mapper,
        options,
        control_allowed,
        assembler,
    )?);
    let outputs = Outputs::declare(&session, &ctx.keys).await?;
    let slam = match &ctx.slam {
        Some(_) => {
            let outputs = SlamOutputs::declare(&session, &ctx.keys).await?;
            let ctx = ctx.clone();
            let thread = std::thread::Builder::new()
                .name(format!("egomap-slam-{}", ctx.config.robot))
                .spawn(move || slam_loop(ctx, outputs))?;
            Some(thread)
        }
        None => None,
    };
    let status_key = ctx.keys.status();
    let status_publisher = transport::publisher::<proto::Status>(&session, status_key).await?;
    let mapping = {
        let ctx = ctx.clone();
        std::thread::Builder::new()
            .name(format!("egomap-mapper-{}", ctx.config.robot))
            .spawn(move || mapping_loop(mapper, ctx, outputs))?
    };
    let result = match transport::declare(&session, &ctx).await {
        Ok(declarations) => {
            let served = serve_with_view(&session, &ctx, live_view, &status_publisher, shutdown);
            let served = served.await;
            drop(declarations);
            served
        }
        Err(e) => Err(ServerError::from(e)),
    };
    ctx.inbox.close();
    let joined = mapping.join();
    // After the mapping thread: it may still have queued a keyframe.
    if let Some(link) = &ctx.slam {
        link.inbox.close();
    }
    let slam_joined = slam.map(std::thread::JoinHandle::join);
    result?;
    joined.map_err(|_| ServerError::MapperPanicked)?;
    if let Some(joined) = slam_joined {
        joined.map_err(|_| ServerError::SlamPanicked)?;
    }
    Ok(ServerReport {
        status: ctx.status(),
    })
}

fn context<M: Mapper>(
    config: &ServerConfig,
    mapper: &M,
    options: ServerOptions,
    control_allowed: bool,
    assembler: Assembler,
) -> Result<Context, ConfigError> {
    let map = mapper.map();
    let first = Published {
        id: StateId::default(),
        view: map.view(),
        world_from_sensor: mapper.world_from_sensor(),
        cell_sizes: (0..map.num_levels()).map(|l| map.cell_size(l)).collect(),
    };
    let viewer = options.foxglove.as_ref().map(|_| Arc::default());
    let mut telemetry = Telemetry::new(options.recorder_dropped);
    telemetry.ros2 = options.ros2;
    let base_from_sensor = options.base_from_sensor;
    telemetry.set_map_bytes(map.memory_bytes());
    let slam = (options.slam.as_ref())
        .map(|setup| SlamLink::new(setup, config.job_capacity))
        .transpose()?;
    Ok(Context {
        keys: Keys::new(config.key_prefix()),
        inbox: Inbox::new(Capacities {
            scans: config.queue_capacity,
            jobs: config.job_capacity,
            odom: config.odom_capacity,
            imu: config.imu_capacity,
        }),
        telemetry: Arc::new(telemetry),
        state: LatestState::new(first),
        control_allowed,
        viewer,
        config: config.clone(),
        base_from_sensor,
        assembler: std::sync::Mutex::new(assembler),
        slam,
    })
}

/// Publishes the status until `shutdown`, with the live view running when one is asked for.
async fn serve_with_view(
    session: &Session,
    ctx: &Arc<Context>,
    live_view: Option<super::foxglove::LiveViewOptions>,
    status_publisher: &zenoh::pubsub::Publisher<'static>,
    shutdown: impl Future<Output = ()>,
) -> Result<(), ServerError> {
    let view = match (&live_view, &ctx.viewer) {
        (Some(options), Some(counters)) => {
            let counters = counters.clone();
            Some(super::foxglove::LiveView::start(session, ctx.clone(), counters, options).await?)
        }
        _ => None,
    };
    status_loop(ctx, status_publisher, shutdown).await;
    if let Some(view) = view {
        view.stop().await;
    }
    Ok(())
}

async fn status_loop(
    ctx: &Context,
    publisher: &zenoh::pubsub::Publisher<'static>,
    shutdown: impl Future<Output = ()>,
) {
    let period = Duration::from_secs_f64(ctx.config.status_period_secs);
    let mut ticks = tokio::time::interval(period);
    ticks.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            () = &mut shutdown => break,
            _ = ticks.tick() => {
                if let Err(e) = publisher.put(ctx.status().encode_to_vec()).await {
                    tracing::warn!("cannot publish status: {e}");
                }
            }
        }
    }
}
