//! `query/path` with a `PathRequest` payload: the first collision of a robot of a radius along
//! waypoints. A path longer than `server.limits.max_path_length_m` or with a waypoint farther
//! than `server.limits.max_waypoint_m` from the origin is refused, never answered "free".

use nalgebra::Vector3;

use super::error::RequestError;
use super::fields::{Unknown, number, points, unknown_from_proto};
use super::request::{Encoded, Request};
use crate::map::PathCheck;
use crate::server::config::QueryLimits;
use crate::server::state::Published;
use crate::wire::{self, proto};

/// The first collision of a robot of `radius_m` along the waypoints.
#[derive(Clone, Debug, PartialEq)]
pub struct PathQuery {
    /// Waypoints (world frame), at least one.
    pub waypoints: Vec<Vector3<f64>>,
    /// Robot radius (m).
    pub radius_m: f64,
    /// How unknown cells count.
    pub unknown: Unknown,
}

/// Parses the payload (waypoints do not fit a selector).
pub fn parse(request: &Request, limits: &QueryLimits) -> Result<PathQuery, RequestError> {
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
    let msg: proto::PathRequest = request.decode()?;
    let waypoints = points(
        &msg.waypoints_xyz,
        "waypoints_xyz",
        limits.max_path_waypoints,
    )?;
    if waypoints.is_empty() {
        return Err(RequestError::invalid("a path needs at least one waypoint"));
    }
    check_extent(&waypoints, limits)?;
    if !(msg.radius_m.is_finite()
        && msg.radius_m >= 0.0
        && msg.radius_m <= limits.max_nearest_radius_m)
    {
        return Err(RequestError::invalid(format!(
            "`radius_m` = {} must be in [0, {}] m",
            number(msg.radius_m),
            limits.max_nearest_radius_m
        )));
    }
    Ok(PathQuery {
        waypoints,
        radius_m: msg.radius_m,
        unknown: unknown_from_proto(msg.unknown)?,
    })
}

/// Refuses a waypoint beyond `max_waypoint_m` (any coordinate) and a path longer than
/// `max_path_length_m`, naming the limit.
fn check_extent(waypoints: &[Vector3<f64>], limits: &QueryLimits) -> Result<(), RequestError> {
    let far = waypoints
        .iter()
        .position(|w| w.amax() > limits.max_waypoint_m);
    if let Some(i) = far {
        return Err(RequestError::too_large(format!(
            "waypoint {i} is {} m from the origin, beyond server.limits.max_waypoint_m = {} m",
            number(waypoints[i].amax()),
            limits.max_waypoint_m
        )));
    }
    let length: f64 = waypoints.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
    if length > limits.max_path_length_m {
        return Err(RequestError::too_large(format!(
            "the path is {} m long, over server.limits.max_path_length_m = {} m",
            number(length),
            limits.max_path_length_m
        )));
    }
    Ok(())
}

/// Answers from `s`: the first point of the path within the radius of an obstacle, and that
/// obstacle (the nearest one to the point).
pub fn answer(s: &Published, q: &PathQuery) -> Result<Encoded, RequestError> {
    let mut reply = proto::PathReply {
        state: Some(s.id.into()),
        unknown: wire::unknown_to_proto(q.unknown),
        free: true,
        ..Default::default()
    };
    if let PathCheck::Collision {
        segment,
        point,
        distance,
    } = s.view.check_path_with(&q.waypoints, q.radius_m, q.unknown)
    {
        reply.free = false;
        reply.segment = segment as u32;
        reply.distance_along_m = distance;
        reply.path_point = Some((&point).into());
        // The contact is at the radius (bisection tolerance aside): search a little beyond.
        let obstacle = s.view.nearest_obstacle(&point, q.radius_m * 1.01 + 1e-6);
        reply.obstacle = obstacle.map(|o| proto::Vec3::from(&o.point));
    }
    Ok(Encoded::of(&reply))
}
