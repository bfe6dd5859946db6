//! The Zenoh map server: scan ingest, poses, obstacle queries, snapshots, control.
//!
//! Key space below the prefix (default `egomap/<robot>`, see [`Keys`]): subscribers `scan`,
//! `odom`, `line` and `rotator` (a rotating 2D laser, assembled into scans); publishers `pose`, `map/delta`, `status`; liveliness token `alive`; queryables
//! `map/snapshot`, `query/{nearest,occupancy,box,ray,path}`, `control/{reset,clear}`, `status`,
//! `schema`, `global/map`; with the allocentric layer ([`slam`]) the publishers
//! `global/trajectory` and `global/keyframes` too; any other key below the prefix gets an `UNKNOWN_REQUEST` error. Payloads are
//! `egomap.v1` protobuf with the type in the encoding's schema; errors are `egomap.v1.Error`
//! replies that say what is wrong.
//!
//! The parts, by ownership:
//! - inputs ([`inbox`]): one inbox with two bounded lanes, scans keep-newest and jobs
//!   (snapshots, control) refused when full, both counted, and one blocking wait;
//! - the mapping thread (`mapping`), the only owner of the map, driving a [`Mapper`];
//! - state ([`state`]): the immutable map view it publishes after each scan; queries load it
//!   with one atomic pointer copy and never wait for a registration in progress;
//! - telemetry ([`telemetry`]): counters, timings, memory, the `status` message;
//! - transport (`transport`): the one file that touches `zenoh::Query`;
//! - request handling ([`query`]): one file per endpoint, its parsing and its answer,
//!   transport-free so that it is tested without Zenoh.
//!
//! The other side of the key space: [`client`] (one server's queries), [`replica`] (a copy of a
//! server's occupied cells from a snapshot and its deltas) and `monitor` (`egomap view`: many
//! servers in one Foxglove view).

mod config;
mod delta;
pub mod exposure;
#[cfg(feature = "zenoh")]
pub mod feed;
pub mod inbox;
mod keys;
mod mapper;
mod pipeline_mapper;
pub mod priority;
pub mod query;
pub mod replica;
pub mod ros2;
pub mod state;
pub mod telemetry;

#[cfg(feature = "zenoh")]
pub mod client;
#[cfg(feature = "zenoh")]
pub mod foxglove;
#[cfg(feature = "zenoh")]
mod mapping;
#[cfg(feature = "zenoh")]
pub mod monitor;
#[cfg(feature = "zenoh")]
mod run;
#[cfg(feature = "zenoh")]
mod slam;
#[cfg(feature = "zenoh")]
pub mod slam_link;
#[cfg(feature = "zenoh")]
mod slam_view;
#[cfg(feature = "zenoh")]
mod transport;

pub use config::{QueryLimits, ServerConfig};
pub use delta::{OccupiedIndex, delta, occupied_index};
pub use exposure::Exposure;
pub use keys::{Endpoint, Keys};
pub use mapper::Mapper;
pub use pipeline_mapper::PipelineMapper;
pub use query::error::{ErrorKind, RequestError};
pub use query::params::Params;
pub use state::{LatestState, Published, StateId};
pub use telemetry::{Counters, TimingWindow};

/// The wire form of a pose estimate (moved to [`crate::wire::pose_to_proto`]).
pub use crate::wire::pose_to_proto;

#[cfg(feature = "zenoh")]
pub use run::{ServerError, ServerOptions, ServerReport, run};
#[cfg(feature = "zenoh")]
pub use slam_link::SlamSetup;
#[cfg(feature = "zenoh")]
pub use transport::{DeclareError, encoding_of};

/// The request handling under its former paths (`handlers::answer`, `handlers::requests::…`).
pub mod handlers {
    pub use super::delta::{OccupiedIndex, delta, occupied_index};
    pub use super::query::answer;
    pub use super::query::control::{ControlDone, control};
    pub use super::query::request::{Encoded, Parsed, Request};
    pub use super::query::snapshot::answer as answer_snapshot;
    pub use crate::wire::decode_odom;

    /// The parsers under their former paths.
    pub mod requests {
        pub use crate::server::query::nearest::parse as nearest;
        pub use crate::server::query::occupancy::parse as occupancy;
        pub use crate::server::query::snapshot::parse as snapshot;
    }
}
