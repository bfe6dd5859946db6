//! The Zenoh side of the server, and the one file that touches `zenoh::Query`: declares the
//! subscribers, queryables, publishers and the liveliness token; turns a query into a
//! [`Request`] and a [`Reply`] handle; answers view queries, `status` and `schema` on the
//! network thread (lowest latency, never waits for the mapper) and hands snapshot and control
//! requests to the mapping thread through the inbox's job lane.

use std::sync::atomic::AtomicU64;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use prost::{Message, Name};
use zenoh::Session;
use zenoh::Wait;
use zenoh::bytes::Encoding;
use zenoh::key_expr::KeyExpr;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::query::{Query, Queryable};

use super::config::ServerConfig;
use super::inbox::Inbox;
use super::keys::{Endpoint, Keys};
use super::query::error::{ErrorKind, RequestError};
use super::query::request::{Encoded, Request};
use super::query::{self, schema, status};
use super::state::LatestState;
use super::telemetry::{Counters, QueueLevels, Telemetry};
use crate::assembler::{Assembler, AssemblyError, LaserInput};
use crate::scan::{ImuSample, OdomSample, Scan};
use crate::wire::{self, proto};

/// A scan as it arrived: raw bytes (decoded on the mapping thread, off the network threads),
/// or a scan assembled from lines.
pub(crate) struct Inbound {
    pub(crate) payload: Payload,
    pub(crate) received: Instant,
}

/// What a queued scan is.
pub(crate) enum Payload {
    /// An `egomap.v1.Scan` as received on `scan`.
    Encoded(Vec<u8>),
    /// A scan the assembler closed from lines on `line` and readings on `rotator`.
    Assembled(Box<Scan>),
}

/// A request for the mapping thread (snapshot, control) and where its answer goes.
pub(crate) struct Job {
    pub(crate) endpoint: Endpoint,
    pub(crate) request: Request,
    pub(crate) reply: Reply,
}

/// The inbox of the mapping thread.
pub(crate) type ServerInbox = Inbox<Inbound, Job, OdomSample, ImuSample>;

/// What the network callbacks, the mapping thread and the status loop share.
pub(crate) struct Context {
    pub(crate) config: ServerConfig,
    pub(crate) keys: Keys,
    pub(crate) inbox: ServerInbox,
    pub(crate) telemetry: Arc<Telemetry>,
    pub(crate) state: LatestState,
    /// Whether `control/*` is served (see [`super::run::ServerOptions`]).
    pub(crate) control_allowed: bool,
    /// `base_from_sensor` of `[frames]`: poses also go out as `world_from_base`.
    pub(crate) base_from_sensor: crate::math::Pose,
    /// The live view's feed and counters, when `serve --foxglove` runs one.
    pub(crate) viewer: Option<Arc<super::feed::ViewerCounters>>,
    /// Lines and readings in, scans out (fed by the `line` and `rotator` callbacks).
    pub(crate) assembler: Mutex<Assembler>,
    /// The lane to the SLAM thread, when the allocentric layer runs.
    pub(crate) slam: Option<super::slam_link::SlamLink<Job>>,
}

impl Context {
    /// The status message now.
    pub(crate) fn status(&self) -> proto::Status {
        let queue = QueueLevels {
            scans_waiting: self.inbox.scans_waiting(),
            scan_capacity: self.inbox.capacities().scans,
            scans_dropped: self.inbox.scans_dropped(),
        };
        let state = || self.state.load().id.into();
        let mut status = self.telemetry.status(&self.config.robot, state, queue);
        if let Some(viewer) = &self.viewer {
            use std::sync::atomic::Ordering::Relaxed;
            status.viewers_connected = viewer.connected.load(Relaxed) as u32;
            status.viewer_frames_sent = viewer.frames_sent.load(Relaxed);
            status.viewer_frames_dropped = viewer.feed.dropped();
        }
        if let Some(slam) = &self.slam {
            slam.fill_status(&mut status);
        }
        status
    }
}

/// Where the answer to one query goes; sending it counts it.
pub(crate) struct Reply {
    query: Query,
    key: String,
    telemetry: Arc<Telemetry>,
}

impl Reply {
    /// Replies `answer` (or its error, as an `egomap.v1.Error`) and counts it.
    pub(crate) fn send(&self, answer: Result<Encoded, RequestError>) {
        let counters = &self.telemetry.counters;
        Counters::bump(&counters.queries_answered);
        let sent = match answer {
            Ok(encoded) => (self.query)
                .reply(&self.key, encoded.bytes)
                .encoding(Encoding::APPLICATION_PROTOBUF.with_schema(encoded.type_name))
                .wait(),
            Err(error) => {
                Counters::bump(&counters.queries_failed);
                (self.query)
                    .reply_err(error.to_proto().encode_to_vec())
                    .encoding(encoding_of::<proto::Error>())
                    .wait()
            }
        };
        if let Err(e) = sent {
            tracing::warn!("cannot reply on {}: {e}", self.key);
        }
    }
}

/// `application/protobuf;egomap.v1.<Type>`.
pub fn encoding_of<M: Name>() -> Encoding {
    Encoding::APPLICATION_PROTOBUF.with_schema(M::full_name())
}

/// Why a Zenoh declaration failed.
#[derive(Debug, thiserror::Error)]
#[error("cannot declare {what}: {source}")]
pub struct DeclareError {
    /// What was being declared.
    pub what: String,
    /// Zenoh's error.
    #[source]
    pub source: zenoh::Error,
}

fn declare_error(what: impl Into<String>) -> impl FnOnce(zenoh::Error) -> DeclareError {
    let what = what.into();
    move |source| DeclareError { what, source }
}

/// A publisher of `M` on `key` that blocks under congestion (outputs must not vanish).
pub(crate) async fn publisher<M: Name>(
    session: &Session,
    key: String,
) -> Result<Publisher<'static>, DeclareError> {
    session
        .declare_publisher(key.clone())
        .encoding(encoding_of::<M>())
        .congestion_control(CongestionControl::Block)
        .await
        .map_err(declare_error(format!("publisher {key}")))
}

/// The publishers the mapping thread writes to.
pub(crate) struct Outputs {
    pub(crate) pose: Publisher<'static>,
    pub(crate) delta: Publisher<'static>,
}

impl Outputs {
    /// Declares `pose` and `map/delta`.
    pub(crate) async fn declare(session: &Session, keys: &Keys) -> Result<Self, DeclareError> {
        Ok(Self {
            pose: publisher::<proto::PoseEstimate>(session, keys.pose()).await?,
            delta: publisher::<proto::MapDelta>(session, keys.delta()).await?,
        })
    }

    /// Publishes a pose.
    pub(crate) fn pose(&self, pose: &proto::PoseEstimate) {
        if let Err(e) = self.pose.put(pose.encode_to_vec()).wait() {
            tracing::warn!("cannot publish pose: {e}");
        }
    }

    /// Whether anyone listens to the deltas.
    pub(crate) fn delta_listened(&self) -> bool {
        let status = self.delta.matching_status().wait();
        status.is_ok_and(|s| s.matching())
    }

    /// Publishes a delta.
    pub(crate) fn delta(&self, delta: &proto::MapDelta) {
        if let Err(e) = self.delta.put(delta.encode_to_vec()).wait() {
            tracing::warn!("cannot publish delta: {e}");
        }
    }
}

/// Everything declared on the session for the inputs and the queries; dropping it undeclares.
pub(crate) struct Declarations {
    _subscribers: Vec<Subscriber<()>>,
    _queryables: Vec<Queryable<()>>,
    _alive: zenoh::liveliness::LivelinessToken,
}

/// Declares the inputs, every queryable, a catch-all for unknown keys, then the liveliness
/// token (last: a client that sees it finds every queryable).
pub(crate) async fn declare(
    session: &Session,
    ctx: &Arc<Context>,
) -> Result<Declarations, DeclareError> {
    let subscribers = vec![
        scan_subscriber(session, ctx).await?,
        prior_subscriber(session, ctx, ctx.keys.odom(), ODOM_LANE).await?,
        prior_subscriber(session, ctx, ctx.keys.imu(), IMU_LANE).await?,
        laser_subscriber(session, ctx, ctx.keys.line()).await?,
        laser_subscriber(session, ctx, ctx.keys.rotator()).await?,
    ];
    let mut queryables = Vec::new();
    for endpoint in Endpoint::ALL {
        let key = ctx.keys.endpoint(endpoint);
        let ctx = ctx.clone();
        let reply_key = key.clone();
        let callback = move |query: Query| dispatch(endpoint, &reply_key, query, &ctx);
        let queryable = session
            .declare_queryable(key.clone())
            .callback(callback)
            .await
            .map_err(declare_error(format!("queryable {key}")))?;
        queryables.push(queryable);
    }
    queryables.push(unknown_keys(session, ctx).await?);
    let alive = session
        .liveliness()
        .declare_token(ctx.keys.alive())
        .await
        .map_err(declare_error("liveliness token"))?;
    Ok(Declarations {
        _subscribers: subscribers,
        _queryables: queryables,
        _alive: alive,
    })
}

/// The parameters, payload and payload schema of a query.
fn request_of(query: &Query) -> Request {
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

fn dispatch(endpoint: Endpoint, key: &str, query: Query, ctx: &Arc<Context>) {
    let request = request_of(&query);
    let reply = Reply {
        query,
        key: key.to_owned(),
        telemetry: ctx.telemetry.clone(),
    };
    match endpoint {
        Endpoint::Reset | Endpoint::Clear if !ctx.control_allowed => {
            reply.send(Err(RequestError::new(
                ErrorKind::PermissionDenied,
                "control/* is refused: this server listens beyond loopback without TLS and \
                 access control; set [server] allow_control = true to serve it",
            )));
        }
        Endpoint::Reset | Endpoint::Clear | Endpoint::Snapshot => {
            let job = Job {
                endpoint,
                request,
                reply,
            };
            let refused = ctx.inbox.push_job(job);
            refuse(
                ctx,
                refused,
                ctx.inbox.capacities().jobs,
                "snapshot and control",
            );
        }
        Endpoint::GlobalMap => match &ctx.slam {
            Some(slam) => {
                let job = Job {
                    endpoint,
                    request,
                    reply,
                };
                let refused = slam.inbox.push_job(job);
                refuse(ctx, refused, slam.inbox.capacities().jobs, "global/map");
            }
            None => {
                let off = query::global_map::GraphState {
                    slam: None,
                    epoch: 0,
                };
                let limits = &ctx.config.limits;
                let answer = query::global_map::parse(&request, limits)
                    .and_then(|q| query::global_map::answer(off, limits, &q));
                reply.send(answer);
            }
        },
        Endpoint::Schema => reply.send(schema::answer(&request)),
        Endpoint::Status => reply.send(status::answer(&request, || ctx.status())),
        _ => {
            let state = ctx.state.load();
            let limits = &ctx.config.limits;
            reply.send(query::answer(endpoint, &state, limits, &request));
        }
    }
}

/// Answers a job that a full (or closed) lane of `capacity` handed back with `BUSY`, counted.
fn refuse(ctx: &Context, refused: Result<(), Job>, capacity: usize, what: &str) {
    let Err(job) = refused else { return };
    Counters::bump(&ctx.telemetry.counters.jobs_refused);
    job.reply.send(Err(RequestError::new(
        ErrorKind::Busy,
        format!(
            "{} refused: {capacity} {what} requests are already waiting \
             (server.job_capacity); retry later",
            job.endpoint.suffix(),
        ),
    )));
}

/// A queryable on `<prefix>/**` that answers keys naming no endpoint with an error (a query on
/// a known key is left to its own queryable).
async fn unknown_keys(
    session: &Session,
    ctx: &Arc<Context>,
) -> Result<Queryable<()>, DeclareError> {
    let key = ctx.keys.key("**");
    let known: Vec<KeyExpr<'static>> = Endpoint::ALL
        .iter()
        .filter_map(|e| KeyExpr::try_from(ctx.keys.endpoint(*e)).ok())
        .collect();
    let telemetry = ctx.telemetry.clone();
    let prefix = ctx.keys.prefix.clone();
    session
        .declare_queryable(key.clone())
        .callback(move |query: Query| {
            if known.iter().any(|k| k.intersects(query.key_expr())) {
                return;
            }
            let key = query.key_expr().to_string();
            let suffixes: Vec<_> = Endpoint::ALL.iter().map(|e| e.suffix()).collect();
            let message = format!(
                "`{key}` names no endpoint; below {prefix}/ the server answers {}",
                suffixes.join(", ")
            );
            let reply = Reply {
                query,
                key,
                telemetry: telemetry.clone(),
            };
            reply.send(Err(RequestError::new(ErrorKind::UnknownRequest, message)));
        })
        .await
        .map_err(declare_error(format!("queryable {key}")))
}

async fn scan_subscriber(
    session: &Session,
    ctx: &Arc<Context>,
) -> Result<Subscriber<()>, DeclareError> {
    let key = ctx.keys.scan();
    let ctx = ctx.clone();
    let max_bytes = wire::max_scan_bytes(&ctx.config.scan_limits());
    session
        .declare_subscriber(key.clone())
        .callback(move |sample| {
            let counters = &ctx.telemetry.counters;
            Counters::bump(&counters.scans_received);
            // Refused before it is copied or decoded: its size alone says it is over the limit.
            let bytes = sample.payload().len();
            if bytes > max_bytes {
                Counters::bump(&counters.messages_malformed);
                tracing::warn!(
                    "scan rejected: {bytes} bytes, over the {max_bytes} bytes that \
                     server.max_points_per_scan allows"
                );
                return;
            }
            let inbound = Inbound {
                payload: Payload::Encoded(sample.payload().to_bytes().into_owned()),
                received: Instant::now(),
            };
            if ctx.inbox.push_scan(inbound).is_some() {
                tracing::debug!("scan queue full: dropped the oldest scan");
            }
        })
        .await
        .map_err(declare_error(format!("subscriber {key}")))
}

/// How a prior's samples (odometry, IMU) travel from their key to the inbox.
struct PriorLane<T> {
    /// What the log calls one sample.
    what: &'static str,
    decode: fn(&[u8]) -> Result<T, wire::WireError>,
    /// Buffers one; `true` when the oldest had to be dropped.
    push: fn(&ServerInbox, T) -> bool,
    received: fn(&Counters) -> &AtomicU64,
    dropped: fn(&Counters) -> &AtomicU64,
    /// Refusals besides `messages_malformed`, for priors that count their own.
    rejected: Option<fn(&Counters) -> &AtomicU64>,
}

const ODOM_LANE: PriorLane<OdomSample> = PriorLane {
    what: "odometry sample",
    decode: wire::decode_odom,
    push: ServerInbox::push_odom,
    received: |c| &c.odom_received,
    dropped: |c| &c.odom_dropped,
    rejected: None,
};

const IMU_LANE: PriorLane<ImuSample> = PriorLane {
    what: "IMU sample",
    decode: wire::decode_imu,
    push: ServerInbox::push_imu,
    received: |c| &c.imu_received,
    dropped: |c| &c.imu_dropped,
    rejected: Some(|c| &c.imu_rejected),
};

/// A subscriber on `key` that decodes each sample and buffers it for the next scan, counting
/// what arrives, what is refused and what the full buffer drops.
async fn prior_subscriber<T: Send + 'static>(
    session: &Session,
    ctx: &Arc<Context>,
    key: String,
    lane: PriorLane<T>,
) -> Result<Subscriber<()>, DeclareError> {
    let ctx = ctx.clone();
    session
        .declare_subscriber(key.clone())
        .callback(move |sample| {
            let counters = &ctx.telemetry.counters;
            Counters::bump((lane.received)(counters));
            match (lane.decode)(&sample.payload().to_bytes()) {
                Ok(value) => {
                    if (lane.push)(&ctx.inbox, value) {
                        Counters::bump((lane.dropped)(counters));
                    }
                }
                Err(e) => {
                    Counters::bump(&counters.messages_malformed);
                    if let Some(rejected) = lane.rejected {
                        Counters::bump(rejected(counters));
                    }
                    tracing::warn!("{} rejected: {e}", lane.what);
                }
            }
        })
        .await
        .map_err(declare_error(format!("subscriber {key}")))
}

/// A subscriber on `line` or `rotator` (told by the key): decodes, feeds the assembler and
/// queues the scans it closes like received scans.
async fn laser_subscriber(
    session: &Session,
    ctx: &Arc<Context>,
    key: String,
) -> Result<Subscriber<()>, DeclareError> {
    let ctx = ctx.clone();
    let is_line = key == ctx.keys.line();
    session
        .declare_subscriber(key.clone())
        .callback(move |sample| {
            let bytes = sample.payload().to_bytes();
            let decoded = if is_line {
                wire::decode_line(&bytes).map(LaserInput::Line)
            } else {
                wire::decode_rotator(&bytes).map(LaserInput::Angle)
            };
            let counters = &ctx.telemetry.counters;
            let input = match decoded {
                Ok(input) => input,
                Err(e) => {
                    Counters::bump(&counters.messages_malformed);
                    if is_line {
                        Counters::bump(&counters.lines_received);
                        Counters::bump(&counters.lines_dropped);
                    }
                    tracing::warn!(
                        "{} rejected: {e}",
                        if is_line { "line" } else { "rotator reading" }
                    );
                    return;
                }
            };
            assemble(&ctx, input);
        })
        .await
        .map_err(declare_error(format!("subscriber {key}")))
}

/// Feeds one input to the assembler, adds to the server's counters what it counted, and queues
/// the scans it closed.
fn assemble(ctx: &Context, input: LaserInput) {
    let counters = &ctx.telemetry.counters;
    let mut assembler = ctx.assembler.lock().unwrap_or_else(|p| p.into_inner());
    let before = *assembler.stats();
    if let Err(e) = assembler.push(input) {
        if matches!(e, AssemblyError::Input(_)) {
            Counters::bump(&counters.messages_malformed);
        }
        tracing::warn!("{e}");
    }
    // Gaps were logged by the assembler when it found them; here they are counted.
    drop(assembler.take_issues());
    let after = *assembler.stats();
    let scans: Vec<Scan> = std::iter::from_fn(|| assembler.pop_scan()).collect();
    drop(assembler);
    let add = |counter: &AtomicU64, now: u64, then: u64| Counters::add(counter, now - then);
    add(
        &counters.lines_received,
        after.lines_received,
        before.lines_received,
    );
    add(
        &counters.lines_dropped,
        after.lines_dropped,
        before.lines_dropped,
    );
    add(&counters.angle_gaps, after.angle_gaps, before.angle_gaps);
    add(
        &counters.lines_extrapolated,
        after.lines_extrapolated,
        before.lines_extrapolated,
    );
    for scan in scans {
        Counters::bump(&counters.scans_received);
        let inbound = Inbound {
            payload: Payload::Assembled(Box::new(scan)),
            received: Instant::now(),
        };
        if ctx.inbox.push_scan(inbound).is_some() {
            tracing::debug!("scan queue full: dropped the oldest scan");
        }
    }
}
