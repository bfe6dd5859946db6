//! One parser per endpoint: selector parameters for a single point, a protobuf payload for the
//! batch and structured forms. Whether a request is a batch is part of the result.

use nalgebra::Vector3;

use super::Request;
use super::parse::*;
use crate::server::config::QueryLimits;
use crate::server::params::{Params, RequestError};
use crate::wire::proto;

/// A parsed request and whether it came in the batch (payload) form.
#[derive(Clone, Debug, PartialEq)]
pub struct Parsed<Q> {
    /// The query.
    pub query: Q,
    /// `true` for the payload form: the reply is the batch reply.
    pub batch: bool,
}

fn single<Q>(query: Q) -> Parsed<Q> {
    Parsed {
        query,
        batch: false,
    }
}

fn batch<Q>(query: Q) -> Parsed<Q> {
    Parsed { query, batch: true }
}

/// Takes either selector parameters or a payload, never both (one source of truth).
fn params_only<'a>(
    request: &'a Request,
    known: &[&str],
) -> Result<Option<Params<'a>>, RequestError> {
    let params = Params::parse(&request.params);
    if request.has_payload() {
        if !params.is_empty() {
            return Err(RequestError::invalid(
                "give either selector parameters or a payload, not both",
            ));
        }
        return Ok(None);
    }
    params.expect_only(known)?;
    Ok(Some(params))
}

/// `query/nearest?x=;y=;z=[;radius=]` or a `NearestBatchRequest`.
pub fn nearest(
    request: &Request,
    limits: &QueryLimits,
) -> Result<Parsed<NearestQuery>, RequestError> {
    let max = limits.max_nearest_radius_m;
    match params_only(request, &["x", "y", "z", "radius"])? {
        Some(p) => Ok(single(NearestQuery {
            points: vec![p.point(["x", "y", "z"])?.into()],
            radius_m: radius(p.opt_f64("radius")?, "radius", max)?,
        })),
        None => {
            let msg: proto::NearestBatchRequest = decode(request)?;
            Ok(batch(NearestQuery {
                points: points(&msg.points_xyz, "points_xyz", limits.max_batch_points)?,
                radius_m: radius(msg.max_distance_m, "max_distance_m", max)?,
            }))
        }
    }
}

/// `query/occupancy?x=;y=;z=[;level=]` or an `OccupancyBatchRequest`.
pub fn occupancy(
    request: &Request,
    limits: &QueryLimits,
) -> Result<Parsed<OccupancyQuery>, RequestError> {
    match params_only(request, &["x", "y", "z", "level"])? {
        Some(p) => Ok(single(OccupancyQuery {
            points: vec![p.point(["x", "y", "z"])?.into()],
            level: level(p.opt_u32("level")?),
        })),
        None => {
            let msg: proto::OccupancyBatchRequest = decode(request)?;
            Ok(batch(OccupancyQuery {
                points: points(&msg.points_xyz, "points_xyz", limits.max_batch_points)?,
                level: level(msg.level),
            }))
        }
    }
}

const BOX_PARAMS: [&str; 7] = [
    "min_x", "min_y", "min_z", "max_x", "max_y", "max_z", "level",
];

/// `query/box?min_x=;..;max_z=[;level=]` or a `BoxRequest`.
pub fn boxed(request: &Request, limits: &QueryLimits) -> Result<Parsed<BoxQuery>, RequestError> {
    match params_only(request, &BOX_PARAMS)? {
        Some(p) => {
            let aabb = param_box(&p, limits)?
                .ok_or_else(|| RequestError::invalid("missing box parameters min_x ... max_z"))?;
            Ok(single(BoxQuery {
                aabb,
                level: level(p.opt_u32("level")?),
            }))
        }
        None => {
            let msg: proto::BoxRequest = decode(request)?;
            Ok(single(BoxQuery {
                aabb: proto_box(msg.r#box.as_ref(), limits)?,
                level: level(msg.level),
            }))
        }
    }
}

/// `query/ray?ox=;oy=;oz=;dx=;dy=;dz=[;max_range=;unknown=]` or a `RayBatchRequest`.
pub fn ray(request: &Request, limits: &QueryLimits) -> Result<Parsed<RayQuery>, RequestError> {
    let known = ["ox", "oy", "oz", "dx", "dy", "dz", "max_range", "unknown"];
    let max = limits.max_ray_range_m;
    match params_only(request, &known)? {
        Some(p) => {
            let origin: Vector3<f64> = p.point(["ox", "oy", "oz"])?.into();
            let dir = direction(p.point(["dx", "dy", "dz"])?.into(), "dx, dy, dz")?;
            Ok(single(RayQuery {
                rays: vec![(origin, dir)],
                max_range_m: radius(p.opt_f64("max_range")?, "max_range", max)?,
                unknown: unknown_from_param(&p)?,
            }))
        }
        None => {
            let msg: proto::RayBatchRequest = decode(request)?;
            let origins = points(&msg.origins_xyz, "origins_xyz", limits.max_batch_points)?;
            let dirs = points(
                &msg.directions_xyz,
                "directions_xyz",
                limits.max_batch_points,
            )?;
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
            Ok(batch(RayQuery {
                rays,
                max_range_m: radius(Some(msg.max_range_m), "max_range_m", max)?,
                unknown: unknown_from_proto(msg.unknown)?,
            }))
        }
    }
}

/// A `PathRequest` payload (waypoints do not fit a selector).
pub fn path(request: &Request, limits: &QueryLimits) -> Result<Parsed<PathQuery>, RequestError> {
    if !request.has_payload() {
        return Err(RequestError::invalid(
            "query/path takes a egomap.v1.PathRequest payload (waypoints and radius)",
        ));
    }
    // 10 bytes per packed double at most: refuse a huge payload before decoding it.
    let max_bytes = limits.max_path_waypoints * 3 * 8 + 64;
    let size = request.payload.as_ref().map_or(0, Vec::len);
    if size > max_bytes {
        return Err(RequestError::too_large(format!(
            "path payload of {size} bytes holds more than the {} waypoints allowed (server.limits.max_path_waypoints)",
            limits.max_path_waypoints
        )));
    }
    let msg: proto::PathRequest = decode(request)?;
    let waypoints = points(
        &msg.waypoints_xyz,
        "waypoints_xyz",
        limits.max_path_waypoints,
    )?;
    if waypoints.is_empty() {
        return Err(RequestError::invalid("a path needs at least one waypoint"));
    }
    if !(msg.radius_m.is_finite()
        && msg.radius_m >= 0.0
        && msg.radius_m <= limits.max_nearest_radius_m)
    {
        return Err(RequestError::invalid(format!(
            "`radius_m` = {} must be in [0, {}] m",
            msg.radius_m, limits.max_nearest_radius_m
        )));
    }
    Ok(single(PathQuery {
        waypoints,
        radius_m: msg.radius_m,
        unknown: unknown_from_proto(msg.unknown)?,
    }))
}

/// `map/snapshot[?level=;content=;min_x=..]` or a `MapSnapshotRequest`.
pub fn snapshot(
    request: &Request,
    limits: &QueryLimits,
) -> Result<Parsed<SnapshotQuery>, RequestError> {
    let mut known = BOX_PARAMS.to_vec();
    known.push("content");
    let query = match params_only(request, &known)? {
        Some(p) => SnapshotQuery {
            level: level(p.opt_u32("level")?),
            aabb: param_box(&p, limits)?,
            content: content(p.opt_u32("content")?.unwrap_or(0))?,
        },
        None => {
            let msg: proto::MapSnapshotRequest = decode(request)?;
            let aabb = match &msg.r#box {
                Some(b) => Some(proto_box(Some(b), limits)?),
                None => None,
            };
            SnapshotQuery {
                level: level(msg.level),
                aabb,
                content: content(msg.content)?,
            }
        }
    };
    Ok(single(query))
}

fn content(bits: u32) -> Result<u32, RequestError> {
    match bits {
        0 => Ok(ALL_CONTENT),
        b if b & !ALL_CONTENT == 0 => Ok(b),
        b => Err(RequestError::invalid(format!(
            "`content` = {b}: a bit set of 1 (points), 2 (surfels), 4 (occupied cells)"
        ))),
    }
}

/// `control/clear?min_x=;..;max_z=[;level=]` or a `ClearRequest`.
pub fn clear(request: &Request, limits: &QueryLimits) -> Result<BoxQuery, RequestError> {
    match params_only(request, &BOX_PARAMS)? {
        Some(p) => Ok(BoxQuery {
            aabb: param_box(&p, limits)?
                .ok_or_else(|| RequestError::invalid("missing box parameters min_x ... max_z"))?,
            level: level(p.opt_u32("level")?),
        }),
        None => {
            let msg: proto::ClearRequest = decode(request)?;
            Ok(BoxQuery {
                aabb: proto_box(msg.r#box.as_ref(), limits)?,
                level: level(msg.level),
            })
        }
    }
}
