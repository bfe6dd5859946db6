//! `control/reset` and `control/clear?min_x=;..;max_z=` (or a `ClearRequest`): run on the
//! mapping thread, the only writer of the map.

use super::box_query::BoxQuery;
use super::error::RequestError;
use super::fields::{BOX_PARAMS, level, param_box, proto_box};
use super::request::Request;
use crate::server::config::QueryLimits;
use crate::server::keys::Endpoint;
use crate::server::mapper::Mapper;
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

/// The box of a `control/clear` request.
pub fn parse_clear(request: &Request, limits: &QueryLimits) -> Result<BoxQuery, RequestError> {
    match request.params_only(&BOX_PARAMS)? {
        Some(p) => Ok(BoxQuery {
            aabb: param_box(&p, limits)?
                .ok_or_else(|| RequestError::invalid("missing box parameters min_x ... max_z"))?,
            level: level(p.opt_u32("level")?),
        }),
        None => {
            let msg: proto::ClearRequest = request.decode()?;
            Ok(BoxQuery {
                aabb: proto_box(msg.r#box.as_ref(), limits)?,
                level: level(msg.level),
            })
        }
    }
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
            request.params_only(&[])?;
            if request.has_payload() {
                request.decode::<proto::ResetRequest>()?;
            }
            mapper.reset();
            Ok(ControlDone {
                reset: true,
                cells_cleared: 0,
                message: "map emptied; the trajectory restarts at the next scan".into(),
            })
        }
        Endpoint::Clear => {
            let query = parse_clear(request, limits)?;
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
            super::error::ErrorKind::Internal,
            format!("{} is not a control command", endpoint.suffix()),
        )),
    }
}
