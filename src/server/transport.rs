//! The Zenoh side of the server, and the one file that touches `zenoh::Query`: declares the
//! subscribers, queryables, publishers and the liveliness token; turns a query into a
//! [`Request`] and a [`Reply`] handle; answers view queries, `status` and `schema` on the
//! network thread (lowest latency, never waits for the mapper) and hands snapshot and control
//! requests to the mapping thread through the inbox's job lane.

use std::sync::Arc;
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
use crate::scan::OdomSample;
use crate::wire::{self, proto};

/// A scan as it arrived: raw bytes (decoded on the mapping thread, off the network threads).
pub(crate) struct Inbound {
    pub(crate) payload: Vec<u8>,
    pub(crate) received: Instant,
}

/// A request for the mapping thread (snapshot, control) and where its answer goes.
pub(crate) struct Job {
    pub(crate) endpoint: Endpoint,
    pub(crate) request: Request,
    pub(crate) reply: Reply,
}

/// The inbox of the mapping thread.
pub(crate) type ServerInbox = Inbox<Inbound, Job, OdomSample>;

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
        odom_subscriber(session, ctx).await?,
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
            if let Err(refused) = ctx.inbox.push_job(job) {
                Counters::bump(&ctx.telemetry.counters.jobs_refused);
                refused.reply.send(Err(RequestError::new(
                    ErrorKind::Busy,
                    format!(
                        "{} refused: {} snapshot and control requests are already waiting \
                         (server.job_capacity); retry later",
                        endpoint.suffix(),
                        ctx.inbox.capacities().jobs
                    ),
                )));
            }
        }
        Endpoint::Schema => reply.send(schema::answer(&request)),
        Endpoint::Status => reply.send(status::answer(&request, || ctx.status())),
        _ => {
            let state = ctx.state.load();
            let limits = &ctx.config.limits;
            reply.send(query::answer(endpoint, &state, limits, &request));
        }
    }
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
                payload: sample.payload().to_bytes().into_owned(),
                received: Instant::now(),
            };
            if ctx.inbox.push_scan(inbound).is_some() {
                tracing::debug!("scan queue full: dropped the oldest scan");
            }
        })
        .await
        .map_err(declare_error(format!("subscriber {key}")))
}

async fn odom_subscriber(
    session: &Session,
    ctx: &Arc<Context>,
) -> Result<Subscriber<()>, DeclareError> {
    let key = ctx.keys.odom();
    let ctx = ctx.clone();
    session
        .declare_subscriber(key.clone())
        .callback(move |sample| {
            let counters = &ctx.telemetry.counters;
            Counters::bump(&counters.odom_received);
            match wire::decode_odom(&sample.payload().to_bytes()) {
                Ok(odom) => {
                    if ctx.inbox.push_odom(odom) {
                        Counters::bump(&counters.odom_dropped);
                    }
                }
                Err(e) => {
                    Counters::bump(&counters.messages_malformed);
                    tracing::warn!("odometry sample rejected: {e}");
                }
            }
        })
        .await
        .map_err(declare_error(format!("subscriber {key}")))
}
