//! `query/ray?ox=;oy=;oz=;dx=;dy=;dz=[;max_range=;unknown=]` or a `RayBatchRequest`: the first
//! obstacle along each ray.

use nalgebra::Vector3;

use super::error::RequestError;
use super::fields::{Unknown, direction, points, radius, unknown_from_param, unknown_from_proto};
use super::request::{Encoded, Parsed, Request};
use crate::server::config::QueryLimits;
use crate::server::state::Published;
use crate::wire::{self, proto};

/// The first obstacle along each ray.
#[derive(Clone, Debug, PartialEq)]
pub struct RayQuery {
    /// Origins and unit directions (world frame).
    pub rays: Vec<(Vector3<f64>, Vector3<f64>)>,
    /// Maximum range (m).
    pub max_range_m: f64,
    /// How unknown cells count.
    pub unknown: Unknown,
}

const PARAMS: [&str; 8] = ["ox", "oy", "oz", "dx", "dy", "dz", "max_range", "unknown"];

/// Parses either form.
pub fn parse(request: &Request, limits: &QueryLimits) -> Result<Parsed<RayQuery>, RequestError> {
    let max = limits.max_ray_range_m;
    let Some(p) = request.params_only(&PARAMS)? else {
        return parse_batch(request, limits);
    };
    let origin: Vector3<f64> = p.point(["ox", "oy", "oz"])?.into();
    let dir = direction(p.point(["dx", "dy", "dz"])?.into(), "dx, dy, dz")?;
    Ok(Parsed::single(RayQuery {
        rays: vec![(origin, dir)],
        max_range_m: radius(p.opt_f64("max_range")?, "max_range", max)?,
        unknown: unknown_from_param(&p)?,
    }))
}

fn parse_batch(request: &Request, limits: &QueryLimits) -> Result<Parsed<RayQuery>, RequestError> {
    let msg: proto::RayBatchRequest = request.decode()?;
    let max_points = limits.max_batch_points;
    let origins = points(&msg.origins_xyz, "origins_xyz", max_points)?;
    let dirs = points(&msg.directions_xyz, "directions_xyz", max_points)?;
    if origins.len() != dirs.len() {
        return Err(RequestError::invalid(format!(
            "{} origins but {} directions",
            origins.len(),
            dirs.len()
        )));
    }
    let rays = origins
        .into_iter()
        .zip(dirs)
        .enumerate()
        .map(|(i, (o, d))| Ok((o, direction(d, &format!("directions_xyz[{i}]"))?)))
        .collect::<Result<_, RequestError>>()?;
    Ok(Parsed::batch(RayQuery {
        rays,
        max_range_m: radius(Some(msg.max_range_m), "max_range_m", limits.max_ray_range_m)?,
        unknown: unknown_from_proto(msg.unknown)?,
    }))
}

/// Answers from `s`.
pub fn answer(s: &Published, q: &Parsed<RayQuery>) -> Result<Encoded, RequestError> {
    let hits = (s.view).raycast_batch_with(&q.query.rays, q.query.max_range_m, q.query.unknown);
    let mut results = hits.into_iter().map(proto::RayResult::from);
    let unknown = wire::unknown_to_proto(q.query.unknown);
    Ok(if q.batch {
        Encoded::of(&proto::RayBatchReply {
            state: Some(s.id.into()),
            unknown,
            results: results.collect(),
        })
    } else {
        Encoded::of(&proto::RayReply {
            state: Some(s.id.into()),
            unknown,
            result: results.next(),
        })
    })
}
