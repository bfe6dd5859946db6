//! `server::run`: declares the key space on a Zenoh session, starts the mapping thread, publishes
//! the status until `shutdown` resolves, then undeclares everything and joins the thread.

use std::collections::VecDeque;
use std::future::Future;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::Sender;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use prost::Message;
use zenoh::Session;
use zenoh::qos::CongestionControl;
use zenoh::query::Query;

use super::config::ServerConfig;
use super::handlers::{self, Encoded, Request};
use super::ingest::{Inbound, MapJob, Outputs, mapping_loop};
use super::keys::{Endpoint, Keys};
use super::mapper::Mapper;
use super::params::{ErrorKind, RequestError};
use super::queue::LatestQueue;
use super::reply::{self, encoding_of};
use super::state::{LatestState, Published, StateId};
use super::stats::{Counters, TimingWindow};
use crate::config::ConfigError;
use crate::scan::OdomSample;
use crate::wire::proto;

/// State shared by the network callbacks, the mapping thread and the status loop.
pub(crate) struct Shared {
    pub(crate) config: ServerConfig,
    pub(crate) keys: Keys,
    pub(crate) counters: Counters,
    pub(crate) scan_time: TimingWindow,
    pub(crate) registration_time: TimingWindow,
    pub(crate) queue: LatestQueue<Inbound>,
    pub(crate) state: LatestState,
    odom: Mutex<VecDeque<OdomSample>>,
    map_bytes: AtomicU64,
    started: Instant,
    recorder_dropped: Option<Arc<AtomicU64>>,
}

/// What the process around the server shares with it.
#[derive(Clone, Debug, Default)]
pub struct ServerHooks {
    /// The drop counter of a recorder of this server's key space (`status.recorder_dropped`).
    pub recorder_dropped: Option<Arc<AtomicU64>>,
}

impl Shared {
    /// The odometry samples received since the last call, oldest first.
    pub(crate) fn take_odom(&self) -> Vec<OdomSample> {
        let mut odom = self.odom.lock().unwrap_or_else(|p| p.into_inner());
        odom.drain(..).collect()
    }

    fn push_odom(&self, sample: OdomSample) {
        let mut odom = self.odom.lock().unwrap_or_else(|p| p.into_inner());
        if odom.len() == self.config.odom_capacity {
            odom.pop_front();
        }
        odom.push_back(sample);
    }

    pub(crate) fn set_map_bytes(&self, bytes: usize) {
        self.map_bytes.store(bytes as u64, Ordering::Relaxed);
    }

    /// The status message now.
    pub(crate) fn status(&self) -> proto::Status {
        let c = &self.counters;
        proto::Status {
            robot: self.config.robot.clone(),
            state: Some(self.state.load().id.into()),
            scans_received: Counters::read(&c.scans_received),
            scans_processed: Counters::read(&c.scans_processed),
            scans_dropped: self.queue.dropped(),
            messages_malformed: Counters::read(&c.messages_malformed),
            scans_failed: Counters::read(&c.scans_failed),
            queue_depth: self.queue.len() as u32,
            queue_capacity: self.queue.capacity() as u32,
            scan_time: Some(timing(&self.scan_time)),
            registration_time: Some(timing(&self.registration_time)),
            queries_answered: Counters::read(&c.queries_answered),
            queries_failed: Counters::read(&c.queries_failed),
            map_bytes: self.map_bytes.load(Ordering::Relaxed),
            rss_bytes: rss_bytes().unwrap_or(0),
            uptime_secs: self.started.elapsed().as_secs_f64(),
            odom_received: Counters::read(&c.odom_received),
            recorder_dropped: (self.recorder_dropped.as_ref())
                .map_or(0, |d| d.load(Ordering::Relaxed)),
        }
    }
}

fn timing(window: &TimingWindow) -> proto::TimingStats {
    let s = window.summary();
    proto::TimingStats {
        last_ms: s.last_ms,
        median_ms: s.median_ms,
        p95_ms: s.p95_ms,
        max_ms: s.max_ms,
        samples: s.samples as u32,
    }
}

/// Resident set size from `/proc/self/statm` (Linux), `None` elsewhere.
fn rss_bytes() -> Option<u64> {
    let statm = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4096)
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
    #[error("cannot declare {what}: {message}")]
    Zenoh {
        /// What was being declared.
        what: String,
        /// Zenoh's message.
        message: String,
    },
    /// The mapping thread could not be started.
    #[error("cannot start the mapping thread: {0}")]
    Thread(#[from] std::io::Error),
    /// The mapping thread panicked (a bug).
    #[error("the mapping thread panicked")]
    MapperPanicked,
}

fn zenoh_error(what: impl Into<String>) -> impl FnOnce(zenoh::Error) -> ServerError {
    let what = what.into();
    move |e| ServerError::Zenoh {
        what,
        message: e.to_string(),
    }
}

/// Serves `mapper`'s map on `session` under `config`'s key space until `shutdown` resolves.
///
/// Must run on a multi-threaded tokio runtime (Zenoh's requirement).
pub async fn run<M: Mapper>(
    session: Session,
    config: ServerConfig,
    mapper: M,
    shutdown: impl Future<Output = ()>,
) -> Result<ServerReport, ServerError> {
    run_with(session, config, mapper, shutdown, ServerHooks::default()).await
}

/// [`run`] with what the surrounding process shares (a recorder's drop counter).
pub async fn run_with<M: Mapper>(
    session: Session,
    config: ServerConfig,
    mapper: M,
    shutdown: impl Future<Output = ()>,
    hooks: ServerHooks,
) -> Result<ServerReport, ServerError> {
    config.validate()?;
    let keys = Keys::new(config.key_prefix());
    let map = mapper.map();
    let first = Published {
        id: StateId::default(),
        view: map.view(),
        world_from_sensor: mapper.world_from_sensor(),
        cell_sizes: (0..map.num_levels()).map(|l| map.cell_size(l)).collect(),
    };
    let map_bytes = map.memory_bytes() as u64;
    let shared = Arc::new(Shared {
        queue: LatestQueue::new(config.queue_capacity),
        scan_time: TimingWindow::new(100),
        registration_time: TimingWindow::new(100),
        counters: Counters::default(),
        state: LatestState::new(first),
        odom: Mutex::new(VecDeque::with_capacity(config.odom_capacity)),
        map_bytes: AtomicU64::new(map_bytes),
        started: Instant::now(),
        recorder_dropped: hooks.recorder_dropped,
        keys,
        config,
    });
    let outputs = Outputs {
        pose: publisher::<proto::PoseEstimate>(&session, shared.keys.pose()).await?,
        delta: publisher::<proto::MapDelta>(&session, shared.keys.delta()).await?,
    };
    let status_publisher = publisher::<proto::Status>(&session, shared.keys.status()).await?;
    let (control_tx, control_rx) = std::sync::mpsc::channel();
    let mapping = {
        let shared = shared.clone();
        std::thread::Builder::new()
            .name(format!("egomap-mapper-{}", shared.config.robot))
            .spawn(move || mapping_loop(mapper, shared, control_rx, outputs))?
    };
    let declared = declare_all(&session, &shared, control_tx).await;
    let result = match declared {
        Ok(declarations) => {
            status_loop(&shared, &status_publisher, shutdown).await;
            drop(declarations);
            Ok(())
        }
        Err(e) => Err(e),
    };
    shared.queue.close();
    let joined = mapping.join();
    result?;
    joined.map_err(|_| ServerError::MapperPanicked)?;
    Ok(ServerReport {
        status: shared.status(),
    })
}

async fn publisher<M: prost::Name>(
    session: &Session,
    key: String,
) -> Result<zenoh::pubsub::Publisher<'static>, ServerError> {
    session
        .declare_publisher(key.clone())
        .encoding(encoding_of::<M>())
        .congestion_control(CongestionControl::Block)
        .await
        .map_err(zenoh_error(format!("publisher {key}")))
}

/// Everything declared on the session; dropping it undeclares.
struct Declarations {
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    _queryables: Vec<zenoh::query::Queryable<()>>,
    _alive: zenoh::liveliness::LivelinessToken,
}

async fn declare_all(
    session: &Session,
    shared: &Arc<Shared>,
    control_tx: Sender<MapJob>,
) -> Result<Declarations, ServerError> {
    let subscribers = vec![
        scan_subscriber(session, shared).await?,
        odom_subscriber(session, shared).await?,
    ];
    let mut queryables = Vec::new();
    for endpoint in Endpoint::ALL {
        let key = shared.keys.endpoint(endpoint);
        let shared = shared.clone();
        let control_tx = control_tx.clone();
        let reply_key = key.clone();
        let callback =
            move |query: Query| dispatch(endpoint, &reply_key, query, &shared, &control_tx);
        let queryable = session
            .declare_queryable(key.clone())
            .callback(callback)
            .await
            .map_err(zenoh_error(format!("queryable {key}")))?;
        queryables.push(queryable);
    }
    let alive = session
        .liveliness()
        .declare_token(shared.keys.alive())
        .await
        .map_err(zenoh_error("liveliness token"))?;
    Ok(Declarations {
        _subscribers: subscribers,
        _queryables: queryables,
        _alive: alive,
    })
}

/// Answers obstacle queries inline from the latest map view (on the network thread: lowest
/// latency, never waits for the mapper); sends control commands and snapshots, which need the
/// whole map, to the mapping thread, the only owner of the map.
fn dispatch(
    endpoint: Endpoint,
    key: &str,
    query: Query,
    shared: &Arc<Shared>,
    control_tx: &Sender<MapJob>,
) {
    match endpoint {
        Endpoint::Reset | Endpoint::Clear | Endpoint::Snapshot => {
            let job = MapJob {
                endpoint,
                key: key.to_owned(),
                query,
            };
            if let Err(refused) = control_tx.send(job) {
                let job = refused.0;
                let error = RequestError::new(ErrorKind::NotReady, "the server is stopping");
                reply::send(&job.query, &job.key, shared, Err(error));
            }
        }
        Endpoint::Schema => {
            let schema = Encoded {
                bytes: crate::wire::FILE_DESCRIPTOR_SET.to_vec(),
                type_name: "google.protobuf.FileDescriptorSet".into(),
            };
            reply::send(&query, key, shared, Ok(schema));
        }
        Endpoint::Status => {
            let answer = Ok(Encoded::of(&shared.status()));
            reply::send(&query, key, shared, answer);
        }
        _ => {
            let answer = handlers::answer(
                endpoint,
                &shared.state.load(),
                &shared.config.limits,
                &request(&query),
            );
            reply::send(&query, key, shared, answer);
        }
    }
}

/// The parameters, payload and payload schema of a query.
pub(crate) fn request(query: &Query) -> Request {
    let schema = query.encoding().and_then(|encoding| {
        let text = encoding.to_string();
        text.strip_prefix("application/protobuf;")
            .map(str::to_owned)
    });
    Request {
        params: query.parameters().as_str().to_owned(),
        payload: query.payload().map(|p| p.to_bytes().into_owned()),
        schema,
    }
}

async fn scan_subscriber(
    session: &Session,
    shared: &Arc<Shared>,
) -> Result<zenoh::pubsub::Subscriber<()>, ServerError> {
    let key = shared.keys.scan();
    let shared = shared.clone();
    session
        .declare_subscriber(key.clone())
        .callback(move |sample| {
            Counters::bump(&shared.counters.scans_received);
            let inbound = Inbound {
                payload: sample.payload().to_bytes().into_owned(),
                received: Instant::now(),
            };
            if let Some(dropped) = shared.queue.push(inbound) {
                drop(dropped);
                tracing::debug!("scan queue full: dropped the oldest scan");
            }
        })
        .await
        .map_err(zenoh_error(format!("subscriber {key}")))
}

async fn odom_subscriber(
    session: &Session,
    shared: &Arc<Shared>,
) -> Result<zenoh::pubsub::Subscriber<()>, ServerError> {
    let key = shared.keys.odom();
    let shared = shared.clone();
    session
        .declare_subscriber(key.clone())
        .callback(move |sample| {
            Counters::bump(&shared.counters.odom_received);
            match handlers::decode_odom(&sample.payload().to_bytes()) {
                Ok(odom) => shared.push_odom(odom),
                Err(e) => {
                    Counters::bump(&shared.counters.messages_malformed);
                    tracing::warn!("odometry sample rejected: {e}");
                }
            }
        })
        .await
        .map_err(zenoh_error(format!("subscriber {key}")))
}

async fn status_loop(
    shared: &Shared,
    publisher: &zenoh::pubsub::Publisher<'static>,
    shutdown: impl Future<Output = ()>,
) {
    let mut ticks =
        tokio::time::interval(Duration::from_secs_f64(shared.config.status_period_secs));
    ticks.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            () = &mut shutdown => break,
            _ = ticks.tick() => {
                if let Err(e) = publisher.put(shared.status().encode_to_vec()).await {
                    tracing::warn!("cannot publish status: {e}");
                }
            }
        }
    }
}
