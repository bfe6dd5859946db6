//! A client of one robot's server: typed requests over Zenoh queriers, the one scan publisher
//! (blocking under congestion, once the server subscribes) and the one loopback session config.
//! Used by `egomap query`, `replay --publish`, the demo, the soak, the tests and the benchmarks;
//! a template for other clients (see `examples/python_client.py`).

use std::collections::HashMap;
use std::time::{Duration, Instant};

use prost::{Message, Name};
use zenoh::Session;
use zenoh::Wait;
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::query::{Querier, QueryTarget};

use super::keys::{Endpoint, Keys};
use super::query::request::Request;
use super::transport::encoding_of;
use crate::assembler::LaserInput;
use crate::scan::{ImuSample, OdomSample, Scan};
use crate::wire::{self, proto};

/// Why a request got no answer.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// The server answered with an error.
    #[error("server error ({code:?}): {message}")]
    Server {
        /// The kind of error.
        code: proto::ErrorCode,
        /// What the server says is wrong.
        message: String,
    },
    /// No reply before the timeout (no server, or it is stuck).
    #[error("no reply from {key} within {timeout_ms} ms")]
    NoReply {
        /// The key asked.
        key: String,
        /// The timeout.
        timeout_ms: u128,
    },
    /// A server did not appear before the timeout.
    #[error("no server answers on {prefix}/** after {timeout_ms} ms")]
    NotFound {
        /// The key prefix.
        prefix: String,
        /// How long it waited.
        timeout_ms: u128,
    },
    /// The reply is not the expected protobuf message.
    #[error("cannot decode the reply as {expected}: {message}")]
    Decode {
        /// The expected type.
        expected: String,
        /// The decoder's message.
        message: String,
    },
    /// No server subscribed to the scans before the timeout.
    #[error("no server subscribes to {key} after {timeout_ms} ms (is `egomap serve` running?)")]
    NoSubscriber {
        /// The scan key.
        key: String,
        /// How long it waited.
        timeout_ms: u128,
    },
    /// Zenoh failed.
    #[error("zenoh: {0}")]
    Zenoh(String),
}

/// A Zenoh config for a session on this machine in `mode` (`peer`, `client`, `router`):
/// listening on `listen`, connecting to `connect`, multicast scouting off (tests bind to unix
/// sockets or port 0 so that runs never collide).
pub fn loopback_config<S: AsRef<str>>(
    mode: &str,
    listen: &[S],
    connect: &[S],
) -> Result<zenoh::Config, ClientError> {
    let strings = |v: &[S]| v.iter().map(|s| s.as_ref().to_owned()).collect::<Vec<_>>();
    let json = serde_json::json!({
        "mode": mode,
        "listen": {"endpoints": strings(listen)},
        "connect": {"endpoints": strings(connect)},
        "scouting": {"multicast": {"enabled": false}},
    });
    zenoh::Config::from_json5(&json.to_string()).map_err(zenoh)
}

/// A multi-threaded tokio runtime: Zenoh panics on the current-thread flavour. Every process of
/// egomap's (binary, demo, soak, benches) builds its runtime here.
pub fn runtime() -> std::io::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
}

/// A publisher on `key` that blocks under congestion (a driver's data is never dropped on the
/// way; only the server's bounded queues drop, and count).
async fn blocking_publisher(
    session: &Session,
    key: String,
    encoding: zenoh::bytes::Encoding,
) -> Result<Publisher<'static>, ClientError> {
    session
        .declare_publisher(key)
        .encoding(encoding)
        .congestion_control(CongestionControl::Block)
        .await
        .map_err(zenoh)
}

/// Waits until a subscriber matches `publisher` (on `key`), or fails at `deadline`.
async fn until_matched(
    publisher: &Publisher<'static>,
    key: String,
    deadline: Instant,
    timeout: Duration,
) -> Result<(), ClientError> {
    while !publisher.matching_status().await.map_err(zenoh)?.matching() {
        if Instant::now() > deadline {
            return Err(ClientError::NoSubscriber {
                key,
                timeout_ms: timeout.as_millis(),
            });
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    Ok(())
}

/// The publishers of a sensor driver: scans, odometry and IMU samples, blocking under
/// congestion (a scan is never dropped on the way, only by the server's keep-newest queue, where
/// it is counted).
pub struct ScanPublisher {
    scan: Publisher<'static>,
    odom: Publisher<'static>,
    imu: Publisher<'static>,
}

impl ScanPublisher {
    /// Declares the publishers under `keys` and waits, up to `timeout`, until the server's
    /// scan subscriber matches.
    pub async fn declare(
        session: &Session,
        keys: &Keys,
        timeout: Duration,
    ) -> Result<Self, ClientError> {
        let scan = blocking_publisher(session, keys.scan(), encoding_of::<proto::Scan>()).await?;
        let odom = blocking_publisher(session, keys.odom(), encoding_of::<proto::OdometrySample>())
            .await?;
        let imu =
            blocking_publisher(session, keys.imu(), encoding_of::<proto::ImuSample>()).await?;
        let deadline = Instant::now() + timeout;
        until_matched(&scan, keys.scan(), deadline, timeout).await?;
        Ok(Self { scan, odom, imu })
    }

    /// Publishes an encoded `egomap.v1.Scan` (or any bytes: the server judges them).
    pub async fn put(&self, payload: Vec<u8>) -> Result<(), ClientError> {
        self.scan.put(payload).await.map_err(zenoh)
    }

    /// Publishes `scan` with its points in `frame_id`.
    pub async fn scan(&self, scan: &Scan, frame_id: &str) -> Result<(), ClientError> {
        let payload = prost::Message::encode_to_vec(&wire::scan_to_proto(scan, frame_id));
        self.put(payload).await
    }

    /// Publishes an encoded `egomap.v1.OdometrySample`.
    pub async fn put_odom(&self, payload: Vec<u8>) -> Result<(), ClientError> {
        self.odom.put(payload).await.map_err(zenoh)
    }

    /// Publishes an odometry sample.
    pub async fn odom(&self, sample: &OdomSample) -> Result<(), ClientError> {
        let payload = proto::OdometrySample::from(sample).encode_to_vec();
        self.put_odom(payload).await
    }

    /// Publishes an encoded `egomap.v1.ImuSample` (or any bytes: the server judges them).
    pub async fn put_imu(&self, payload: Vec<u8>) -> Result<(), ClientError> {
        self.imu.put(payload).await.map_err(zenoh)
    }

    /// Publishes an IMU sample of the IMU frame `frame_id`.
    pub async fn imu(&self, sample: &ImuSample, frame_id: &str) -> Result<(), ClientError> {
        let payload = wire::imu_to_proto(sample, frame_id).encode_to_vec();
        self.put_imu(payload).await
    }

    /// [`ScanPublisher::put`] from a thread outside the runtime (blocks it).
    pub fn put_blocking(&self, payload: Vec<u8>) -> Result<(), ClientError> {
        self.scan.put(payload).wait().map_err(zenoh)
    }

    /// [`ScanPublisher::put_odom`] from a thread outside the runtime (blocks it).
    pub fn put_odom_blocking(&self, payload: Vec<u8>) -> Result<(), ClientError> {
        self.odom.put(payload).wait().map_err(zenoh)
    }
}

/// Publishers of a rotating 2D laser's raw output: `line` and `rotator` (blocking under
/// congestion: a lost line is a hole in a scan).
pub struct LaserPublisher {
    line: Publisher<'static>,
    rotator: Publisher<'static>,
}

impl LaserPublisher {
    /// Declares the publishers under `keys` and waits, up to `timeout`, until the server's
    /// subscribers of both match.
    pub async fn declare(
        session: &Session,
        keys: &Keys,
        timeout: Duration,
    ) -> Result<Self, ClientError> {
        let line =
            blocking_publisher(session, keys.line(), encoding_of::<proto::LaserLine>()).await?;
        let rotator = blocking_publisher(
            session,
            keys.rotator(),
            encoding_of::<proto::RotatorAngle>(),
        )
        .await?;
        let deadline = Instant::now() + timeout;
        until_matched(&line, keys.line(), deadline, timeout).await?;
        until_matched(&rotator, keys.rotator(), deadline, timeout).await?;
        Ok(Self { line, rotator })
    }

    /// Publishes a line (its laser frame named `frame_id`) or a rotator reading.
    pub async fn input(&self, input: &LaserInput, frame_id: &str) -> Result<(), ClientError> {
        match input {
            LaserInput::Line(line) => {
                let payload = wire::line_to_proto(line, frame_id).encode_to_vec();
                self.line.put(payload).await.map_err(zenoh)
            }
            LaserInput::Angle(angle) => {
                let payload = proto::RotatorAngle::from(angle).encode_to_vec();
                self.rotator.put(payload).await.map_err(zenoh)
            }
        }
    }

    /// Publishes raw bytes on `line` (the server judges them).
    pub async fn put_line(&self, payload: Vec<u8>) -> Result<(), ClientError> {
        self.line.put(payload).await.map_err(zenoh)
    }

    /// Publishes raw bytes on `rotator` (the server judges them).
    pub async fn put_rotator(&self, payload: Vec<u8>) -> Result<(), ClientError> {
        self.rotator.put(payload).await.map_err(zenoh)
    }
}

fn zenoh(e: zenoh::Error) -> ClientError {
    ClientError::Zenoh(e.to_string())
}

/// A client of the server under one key prefix.
pub struct Client {
    keys: Keys,
    queriers: HashMap<&'static str, Querier<'static>>,
    timeout: Duration,
}

impl Client {
    /// Declares one querier per queryable of the server under `prefix` on `session`.
    pub async fn new(
        session: &Session,
        prefix: &str,
        timeout: Duration,
    ) -> Result<Self, ClientError> {
        let keys = Keys::new(prefix);
        let mut queriers = HashMap::new();
        for endpoint in Endpoint::ALL {
            // Block, not Drop: a large request (a long path, a batch) or a snapshot reply must
            // not vanish under congestion. Express: a query is sent at once, not held for a
            // batch (the reply inherits the query's QoS).
            let querier = session
                .declare_querier(keys.endpoint(endpoint))
                .target(QueryTarget::BestMatching)
                .congestion_control(CongestionControl::Block)
                .express(true)
                .timeout(timeout)
                .await
                .map_err(zenoh)?;
            queriers.insert(endpoint.suffix(), querier);
        }
        Ok(Self {
            keys,
            queriers,
            timeout,
        })
    }

    /// The server's key space.
    pub fn keys(&self) -> &Keys {
        &self.keys
    }

    /// Waits until every queryable of the server is routed to this client (a `get` issued right
    /// after the server declared them can otherwise find no route yet).
    pub async fn wait_for_server(&self, timeout: Duration) -> Result<(), ClientError> {
        let deadline = Instant::now() + timeout;
        for querier in self.queriers.values() {
            while !querier.matching_status().await.map_err(zenoh)?.matching() {
                if Instant::now() > deadline {
                    return Err(ClientError::NotFound {
                        prefix: self.keys.prefix.clone(),
                        timeout_ms: timeout.as_millis(),
                    });
                }
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
        }
        Ok(())
    }

    /// Sends `request` to `endpoint` and decodes the first reply as `M`.
    pub async fn ask<M: Message + Name + Default>(
        &self,
        endpoint: Endpoint,
        request: &Request,
    ) -> Result<M, ClientError> {
        let bytes = self.ask_raw(endpoint, request).await?;
        M::decode(bytes.as_slice()).map_err(|e| ClientError::Decode {
            expected: M::full_name(),
            message: e.to_string(),
        })
    }

    /// Sends `request` to `endpoint` and returns the first reply's payload.
    pub async fn ask_raw(
        &self,
        endpoint: Endpoint,
        request: &Request,
    ) -> Result<Vec<u8>, ClientError> {
        let querier = &self.queriers[endpoint.suffix()];
        let mut get = querier.get().parameters(request.params.as_str());
        if let Some(payload) = &request.payload {
            get = get.payload(payload.clone());
            if let Some(schema) = &request.schema {
                get = get.encoding(
                    zenoh::bytes::Encoding::APPLICATION_PROTOBUF.with_schema(schema.clone()),
                );
            }
        }
        let replies = get.await.map_err(zenoh)?;
        let no_reply = || ClientError::NoReply {
            key: self.keys.endpoint(endpoint),
            timeout_ms: self.timeout.as_millis(),
        };
        let reply = replies.recv_async().await.map_err(|_| no_reply())?;
        match reply.result() {
            Ok(sample) => Ok(sample.payload().to_bytes().into_owned()),
            Err(error) => Err(server_error(&error.payload().to_bytes())),
        }
    }

    /// `query/nearest` for one point.
    pub async fn nearest(
        &self,
        p: [f64; 3],
        radius_m: Option<f64>,
    ) -> Result<proto::NearestReply, ClientError> {
        let mut params = point_params(["x", "y", "z"], p);
        if let Some(r) = radius_m {
            params.push_str(&format!(";radius={r}"));
        }
        self.ask(Endpoint::Nearest, &Request::params(params)).await
    }

    /// `query/occupancy` for one point.
    pub async fn occupancy(
        &self,
        p: [f64; 3],
        level: Option<u32>,
    ) -> Result<proto::OccupancyReply, ClientError> {
        let mut params = point_params(["x", "y", "z"], p);
        if let Some(l) = level {
            params.push_str(&format!(";level={l}"));
        }
        self.ask(Endpoint::Occupancy, &Request::params(params))
            .await
    }

    /// `query/box`.
    pub async fn boxed(
        &self,
        min: [f64; 3],
        max: [f64; 3],
        level: Option<u32>,
    ) -> Result<proto::BoxReply, ClientError> {
        let mut params = box_params(min, max);
        if let Some(l) = level {
            params.push_str(&format!(";level={l}"));
        }
        self.ask(Endpoint::Box, &Request::params(params)).await
    }

    /// `query/ray`.
    pub async fn ray(
        &self,
        origin: [f64; 3],
        dir: [f64; 3],
        max_range_m: f64,
        unknown_occupied: bool,
    ) -> Result<proto::RayReply, ClientError> {
        let unknown = if unknown_occupied { "occupied" } else { "free" };
        let params = format!(
            "{};{};max_range={max_range_m};unknown={unknown}",
            point_params(["ox", "oy", "oz"], origin),
            point_params(["dx", "dy", "dz"], dir)
        );
        self.ask(Endpoint::Ray, &Request::params(params)).await
    }

    /// `query/path`.
    pub async fn path(
        &self,
        request: &proto::PathRequest,
    ) -> Result<proto::PathReply, ClientError> {
        self.ask(Endpoint::Path, &Request::message(request)).await
    }

    /// `map/snapshot`.
    pub async fn snapshot(
        &self,
        request: &proto::MapSnapshotRequest,
    ) -> Result<proto::MapSnapshot, ClientError> {
        self.ask(Endpoint::Snapshot, &Request::message(request))
            .await
    }

    /// `global/map` (the allocentric layer's fused keyframes).
    pub async fn global_map(
        &self,
        request: &proto::GlobalMapRequest,
    ) -> Result<proto::GlobalMap, ClientError> {
        self.ask(Endpoint::GlobalMap, &Request::message(request))
            .await
    }

    /// `status`.
    pub async fn status(&self) -> Result<proto::Status, ClientError> {
        self.ask(Endpoint::Status, &Request::default()).await
    }

    /// `control/reset`.
    pub async fn reset(&self) -> Result<proto::ControlReply, ClientError> {
        self.ask(Endpoint::Reset, &Request::default()).await
    }

    /// `control/clear` of a box.
    pub async fn clear(
        &self,
        min: [f64; 3],
        max: [f64; 3],
    ) -> Result<proto::ControlReply, ClientError> {
        self.ask(Endpoint::Clear, &Request::params(box_params(min, max)))
            .await
    }
}

/// The error an error reply carries (or a decode error when it is not an `egomap.v1.Error`).
pub fn server_error(payload: &[u8]) -> ClientError {
    match proto::Error::decode(payload) {
        Ok(e) => ClientError::Server {
            code: e.code(),
            message: e.message,
        },
        Err(e) => ClientError::Decode {
            expected: proto::Error::full_name(),
            message: e.to_string(),
        },
    }
}

/// `x=..;y=..;z=..` with the given names.
pub fn point_params(names: [&str; 3], p: [f64; 3]) -> String {
    format!(
        "{}={};{}={};{}={}",
        names[0], p[0], names[1], p[1], names[2], p[2]
    )
}

/// `min_x=..;..;max_z=..`.
pub fn box_params(min: [f64; 3], max: [f64; 3]) -> String {
    format!(
        "{};{}",
        point_params(["min_x", "min_y", "min_z"], min),
        point_params(["max_x", "max_y", "max_z"], max)
    )
}
