//! The Zenoh map server: scan ingest, poses, obstacle queries, snapshots, control.
//!
//! Key space below the prefix (default `egomap/<robot>`, see [`Keys`]): subscribers `scan`,
//! `odom`; publishers `pose`, `map/delta`, `status`; liveliness token `alive`; queryables
//! `map/snapshot`, `query/{nearest,occupancy,box,ray,path}`, `control/{reset,clear}`, `status`.
//! Payloads are `egomap.v1` protobuf with the type in the encoding's schema; errors are
//! `egomap.v1.Error` replies that say what is wrong.
//!
//! Concurrency: scans go through a bounded keep-newest [`LatestQueue`] to one named mapping
//! thread, which after each scan publishes an immutable map state ([`LatestState`]); queries load
//! that state with one atomic pointer copy and never wait for a registration in progress.
//!
//! Everything but the Zenoh plumbing (`run`, `client`) is transport-free and builds without the
//! `zenoh` feature, so the request handling is unit-tested there.

mod config;
pub mod handlers;
mod keys;
mod mapper;
mod odometry_mapper;
mod params;
mod pipeline_mapper;
mod queue;
pub mod ros2;
mod state;
mod stats;

#[cfg(feature = "zenoh")]
pub mod client;
#[cfg(feature = "zenoh")]
mod ingest;
#[cfg(feature = "zenoh")]
mod reply;
#[cfg(feature = "zenoh")]
mod run;

pub use config::{QueryLimits, ServerConfig};
pub use keys::{Endpoint, Keys};
pub use mapper::Mapper;
pub use odometry_mapper::OdometryMapper;
pub use params::{ErrorKind, Params, RequestError};
pub use pipeline_mapper::{PipelineMapper, pose_to_proto};
pub use queue::{LatestQueue, Popped};
pub use state::{LatestState, Published, StateId};
pub use stats::{Counters, TimingSummary, TimingWindow, percentile};

#[cfg(feature = "zenoh")]
pub use reply::encoding_of;
#[cfg(feature = "zenoh")]
pub use run::{ServerError, ServerHooks, ServerReport, run, run_with};
