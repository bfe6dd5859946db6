//! Request handling without transport: parse a request (selector parameters or a protobuf
//! payload), answer it from one immutable map state, encode the reply. The Zenoh layer only moves
//! bytes; the tests call these functions directly too.

mod answers;
mod control;
pub mod parse;
pub mod requests;
mod snapshot;

use prost::{Message, Name};

pub use answers::{answer_box, answer_nearest, answer_occupancy, answer_path, answer_ray};
pub use control::{ControlDone, control, decode_odom};
pub use snapshot::{OccupiedIndex, answer_snapshot, delta, occupied_index};

use super::config::QueryLimits;
use super::keys::Endpoint;
use super::params::{ErrorKind, RequestError};
use super::state::Published;
use crate::wire::proto;

/// A request as it arrived: selector parameters and an optional payload.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Request {
    /// The selector parameters, e.g. `x=1;y=2;z=0.5`.
    pub params: String,
    /// The payload, if any.
    pub payload: Option<Vec<u8>>,
    /// The schema named in the payload's encoding, if any (e.g. `egomap.v1.PathRequest`).
    pub schema: Option<String>,
}

impl Request {
    /// A request of selector parameters only.
    pub fn params(params: impl Into<String>) -> Self {
        Self {
            params: params.into(),
            ..Self::default()
        }
    }

    /// A request with `message` as its payload (and its schema).
    pub fn message<M: Message + Name>(message: &M) -> Self {
        Self {
            params: String::new(),
            payload: Some(message.encode_to_vec()),
            schema: Some(M::full_name()),
        }
    }

    /// `true` when a payload was given (an empty one counts: it is an all-defaults message).
    pub fn has_payload(&self) -> bool {
        self.payload.is_some()
    }
}

/// An encoded reply and the full name of its protobuf type.
#[derive(Clone, Debug, PartialEq)]
pub struct Encoded {
    /// The protobuf bytes.
    pub bytes: Vec<u8>,
    /// E.g. `egomap.v1.NearestReply`.
    pub type_name: String,
}

impl Encoded {
    /// Encodes `message`.
    pub fn of<M: Message + Name>(message: &M) -> Self {
        Self {
            bytes: message.encode_to_vec(),
            type_name: M::full_name(),
        }
    }
}

/// Answers a map query (not control, not status) from `state`.
pub fn answer(
    endpoint: Endpoint,
    state: &Published,
    limits: &QueryLimits,
    request: &Request,
) -> Result<Encoded, RequestError> {
    match endpoint {
        Endpoint::Nearest => answer_nearest(state, &requests::nearest(request, limits)?),
        Endpoint::Occupancy => answer_occupancy(state, &requests::occupancy(request, limits)?),
        Endpoint::Box => answer_box(state, limits, &requests::boxed(request, limits)?.query),
        Endpoint::Ray => answer_ray(state, &requests::ray(request, limits)?),
        Endpoint::Path => answer_path(state, &requests::path(request, limits)?.query),
        Endpoint::Snapshot
        | Endpoint::Reset
        | Endpoint::Clear
        | Endpoint::Status
        | Endpoint::Schema => Err(RequestError::new(
            ErrorKind::Internal,
            format!("{} is not answered from a map view", endpoint.suffix()),
        )),
    }
}

/// The wire form of a request error.
pub fn error_message(error: &RequestError) -> proto::Error {
    let code = match error.kind {
        ErrorKind::Malformed => proto::ErrorCode::Malformed,
        ErrorKind::InvalidArgument => proto::ErrorCode::InvalidArgument,
        ErrorKind::TooLarge => proto::ErrorCode::TooLarge,
        ErrorKind::NotReady => proto::ErrorCode::NotReady,
        ErrorKind::Internal => proto::ErrorCode::Internal,
    };
    proto::Error {
        code: code as i32,
        message: error.message.clone(),
    }
}
