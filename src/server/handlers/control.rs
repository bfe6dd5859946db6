//! `control/reset` and `control/clear`: run on the mapping thread, the only writer of the map.

use prost::Message;

use super::Request;
use super::requests;
use crate::scan::OdomSample;
use crate::server::config::QueryLimits;
use crate::server::keys::Endpoint;
use crate::server::mapper::Mapper;
use crate::server::params::{ErrorKind, Params, RequestError};
use crate::wire::proto;

/// What a control command did.
#[derive(Clone, Debug, PartialEq)]
pub struct ControlDone {
    /// Whether the map and trajectory were reset.
    pub reset: bool,
    /// Occupied cells emptied.
    pub cells_cleared: usize,
    /// What was done, for a person.
    pub message: String,
}

/// Executes a control request on `mapper`.
pub fn control<M: Mapper + ?Sized>(
    mapper: &mut M,
    endpoint: Endpoint,
    limits: &QueryLimits,
    request: &Request,
) -> Result<ControlDone, RequestError> {
    match endpoint {
        Endpoint::Reset => {
            Params::parse(&request.params).expect_only(&[])?;
            if request.has_payload() {
                super::parse::decode::<proto::ResetRequest>(request)?;
            }
            mapper.reset();
            Ok(ControlDone {
                reset: true,
                cells_cleared: 0,
                message: "map emptied; the trajectory restarts at the next scan".into(),
            })
        }
        Endpoint::Clear => {
            let query = requests::clear(request, limits)?;
            if query.level.is_some() {
                return Err(RequestError::invalid(
                    "control/clear empties the box on every level; `level` is not supported",
                ));
            }
            let (min, max) = (query.aabb.min, query.aabb.max);
            let occupied = mapper
                .map()
                .view()
                .obstacles_in_box(&min, &max, usize::MAX)
                .len();
            mapper.clear_box(&min, &max);
            Ok(ControlDone {
                reset: false,
                cells_cleared: occupied,
                message: format!("emptied the box on every level ({occupied} occupied cells)"),
            })
        }
        _ => Err(RequestError::new(
            ErrorKind::Internal,
            format!("{} is not a control command", endpoint.suffix()),
        )),
    }
}

/// Decodes an `egomap.v1.OdometrySample`.
pub fn decode_odom(payload: &[u8]) -> Result<OdomSample, String> {
    let msg =
        proto::OdometrySample::decode(payload).map_err(|e| format!("malformed protobuf: {e}"))?;
    OdomSample::try_from(&msg).map_err(|e| e.to_string())
}
