//! `query/nearest?x=;y=;z=[;radius=]` or a `NearestBatchRequest`: the nearest obstacle to each
//! point within a radius.

use nalgebra::Vector3;

use super::error::RequestError;
use super::fields::{points, radius};
use super::request::{Encoded, Parsed, Request};
use crate::server::config::QueryLimits;
use crate::server::state::Published;
use crate::wire::proto;

/// The nearest obstacle to each point within `radius_m`.
#[derive(Clone, Debug, PartialEq)]
pub struct NearestQuery {
    /// Query points (world frame).
    pub points: Vec<Vector3<f64>>,
    /// Search radius (m).
    pub radius_m: f64,
}

/// Parses either form.
pub fn parse(
    request: &Request,
    limits: &QueryLimits,
) -> Result<Parsed<NearestQuery>, RequestError> {
    let max = limits.max_nearest_radius_m;
    match request.params_only(&["x", "y", "z", "radius"])? {
        Some(p) => Ok(Parsed::single(NearestQuery {
            points: vec![p.point(["x", "y", "z"])?.into()],
            radius_m: radius(p.opt_f64("radius")?, "radius", max)?,
        })),
        None => {
            let msg: proto::NearestBatchRequest = request.decode()?;
            Ok(Parsed::batch(NearestQuery {
                points: points(&msg.points_xyz, "points_xyz", limits.max_batch_points)?,
                radius_m: radius(msg.max_distance_m, "max_distance_m", max)?,
            }))
        }
    }
}

/// Answers from `s`.
pub fn answer(s: &Published, q: &Parsed<NearestQuery>) -> Result<Encoded, RequestError> {
    let found = s
        .view
        .nearest_obstacle_batch(&q.query.points, q.query.radius_m);
    let mut results = found.into_iter().map(proto::NearestResult::from);
    Ok(if q.batch {
        Encoded::of(&proto::NearestBatchReply {
            state: Some(s.id.into()),
            results: results.collect(),
        })
    } else {
        Encoded::of(&proto::NearestReply {
            state: Some(s.id.into()),
            result: results.next(),
        })
    })
}
