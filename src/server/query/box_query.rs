//! `query/box?min_x=;..;max_z=[;level=]` or a `BoxRequest`: the occupied cells in a box.

use super::error::RequestError;
use super::fields::{Aabb, BOX_PARAMS, check_level, level, param_box, proto_box};
use super::request::{Encoded, Parsed, Request};
use crate::server::config::QueryLimits;
use crate::server::state::Published;
use crate::wire::proto;

/// Occupied cells in a box.
#[derive(Clone, Debug, PartialEq)]
pub struct BoxQuery {
    /// The box.
    pub aabb: Aabb,
    /// Level to look at; `None`: every level.
    pub level: Option<usize>,
}

/// Parses either form (both answer with a `BoxReply`).
pub fn parse(request: &Request, limits: &QueryLimits) -> Result<Parsed<BoxQuery>, RequestError> {
    match request.params_only(&BOX_PARAMS)? {
        Some(p) => {
            let aabb = param_box(&p, limits)?
                .ok_or_else(|| RequestError::invalid("missing box parameters min_x ... max_z"))?;
            Ok(Parsed::single(BoxQuery {
                aabb,
                level: level(p.opt_u32("level")?),
            }))
        }
        None => {
            let msg: proto::BoxRequest = request.decode()?;
            Ok(Parsed::single(BoxQuery {
                aabb: proto_box(msg.r#box.as_ref(), limits)?,
                level: level(msg.level),
            }))
        }
    }
}

/// Answers from `s`: occupied cells intersecting the box, sorted by level then key.
pub fn answer(s: &Published, limits: &QueryLimits, q: &BoxQuery) -> Result<Encoded, RequestError> {
    check_level(q.level, s.view.num_levels())?;
    let max = limits.max_box_results;
    let all = s.view.obstacles_in_box(&q.aabb.min, &q.aabb.max, max + 1);
    let truncated = all.len() > max;
    let cells: Vec<_> = all
        .into_iter()
        .filter(|o| q.level.is_none_or(|l| o.level == l))
        .take(max)
        .collect();
    Ok(Encoded::of(&proto::BoxReply {
        state: Some(s.id.into()),
        any_occupied: !cells.is_empty(),
        levels: cells.iter().map(|o| o.level as u32).collect(),
        occupied: cells.iter().map(proto::OccupiedCell::from).collect(),
        truncated,
    }))
}
