//! Request handling without transport, one file per endpoint (its parsing and its answer):
//! selector parameters or a protobuf payload in, an encoded reply or a [`RequestError`] out.
//! The transport only moves bytes; the tests call these functions directly too.

pub mod box_query;
pub mod control;
pub mod error;
pub mod fields;
pub mod global_map;
pub mod nearest;
pub mod occupancy;
pub mod params;
pub mod path;
pub mod ray;
pub mod request;
pub mod schema;
pub mod snapshot;
pub mod status;

use crate::server::config::QueryLimits;
use crate::server::keys::Endpoint;
use crate::server::state::Published;
use error::{ErrorKind, RequestError};
use request::{Encoded, Request};

/// Answers a map query (nearest, occupancy, box, ray, path) from one immutable map state.
pub fn answer(
    endpoint: Endpoint,
    state: &Published,
    limits: &QueryLimits,
    request: &Request,
) -> Result<Encoded, RequestError> {
    match endpoint {
        Endpoint::Nearest => nearest::answer(state, &nearest::parse(request, limits)?),
        Endpoint::Occupancy => occupancy::answer(state, &occupancy::parse(request, limits)?),
        Endpoint::Box => {
            box_query::answer(state, limits, &box_query::parse(request, limits)?.query)
        }
        Endpoint::Ray => ray::answer(state, &ray::parse(request, limits)?),
        Endpoint::Path => path::answer(state, &path::parse(request, limits)?),
        Endpoint::Snapshot
        | Endpoint::Reset
        | Endpoint::Clear
        | Endpoint::Status
        | Endpoint::Schema
        | Endpoint::GlobalMap => Err(RequestError::new(
            ErrorKind::Internal,
            format!("{} is not answered from a map view", endpoint.suffix()),
        )),
    }
}
