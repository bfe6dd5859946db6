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
    /// Cells emptied.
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
            let levels = mapper.view().num_levels();
            if let Some(level) = query.level.filter(|&l| l >= levels) {
                return Err(RequestError::invalid(format!(
                    "level {level} does not exist: the map has levels 0..{levels}"
                )));
            }
            let cleared = mapper.clear_box(query.aabb.min, query.aabb.max, query.level);
            Ok(ControlDone {
                reset: false,
                cells_cleared: cleared,
                message: format!("cleared {cleared} cells"),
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
    let msg = proto::OdometrySample::decode(payload).map_err(|e| format!("malformed protobuf: {e}"))?;
    OdomSample::try_from(&msg).map_err(|e| e.to_string())
}
