//! `query/occupancy?x=;y=;z=[;level=]` or an `OccupancyBatchRequest`: the occupancy of the cell
//! at each point, on the finest level containing it or on the level asked for.

use nalgebra::Vector3;

use super::error::RequestError;
use super::fields::{check_level, level, points};
use super::request::{Encoded, Parsed, Request};
use crate::map::OccupancyState;
use crate::server::config::QueryLimits;
use crate::server::state::Published;
use crate::wire::{self, proto};

/// The occupancy at each point.
#[derive(Clone, Debug, PartialEq)]
pub struct OccupancyQuery {
    /// Query points (world frame).
    pub points: Vec<Vector3<f64>>,
    /// Level to look at; `None`: the finest that contains the point.
    pub level: Option<usize>,
}

/// Parses either form.
pub fn parse(
    request: &Request,
    limits: &QueryLimits,
) -> Result<Parsed<OccupancyQuery>, RequestError> {
    match request.params_only(&["x", "y", "z", "level"])? {
        Some(p) => Ok(Parsed::single(OccupancyQuery {
            points: vec![p.point(["x", "y", "z"])?.into()],
            level: level(p.opt_u32("level")?),
        })),
        None => {
            let msg: proto::OccupancyBatchRequest = request.decode()?;
            Ok(Parsed::batch(OccupancyQuery {
                points: points(&msg.points_xyz, "points_xyz", limits.max_batch_points)?,
                level: level(msg.level),
            }))
        }
    }
}

fn result(s: &Published, p: &Vector3<f64>, level: Option<usize>) -> proto::OccupancyResult {
    let occupancy = match level {
        Some(l) => s.view.occupancy_on_level(p, l),
        None => s.view.occupancy(p),
    };
    let inside = occupancy.state != OccupancyState::Outside;
    let level = level.or(occupancy.level).unwrap_or(0);
    let index = s.cell_sizes.get(level).map(|size| {
        let k = (p / *size).map(f64::floor);
        proto::CellIndex {
            x: k.x as i64,
            y: k.y as i64,
            z: k.z as i64,
        }
    });
    proto::OccupancyResult {
        state: wire::cell_state(occupancy.state) as i32,
        log_odds: occupancy.log_odds.unwrap_or(0.0),
        level: level as u32,
        index,
        inside_map: inside,
    }
}

/// Answers from `s`.
pub fn answer(s: &Published, q: &Parsed<OccupancyQuery>) -> Result<Encoded, RequestError> {
    check_level(q.query.level, s.view.num_levels())?;
    let mut results = (q.query.points.iter()).map(|p| result(s, p, q.query.level));
    Ok(if q.batch {
        Encoded::of(&proto::OccupancyBatchReply {
            state: Some(s.id.into()),
            results: results.collect(),
        })
    } else {
        Encoded::of(&proto::OccupancyReply {
            state: Some(s.id.into()),
            result: results.next(),
        })
    })
}
