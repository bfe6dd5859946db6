//! Requests in domain terms, parsed from selector parameters (one point) or a protobuf payload
//! (the batch forms and the structured requests), validated against the limits.

use nalgebra::Vector3;
use prost::{Message, Name};

use super::Request;
use crate::server::config::QueryLimits;
use crate::server::params::{Params, RequestError};
use crate::wire::proto;

/// How unknown cells count in a ray or path query (the map's policy type).
pub use crate::map::Unknown;

/// An axis-aligned box in the world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Lower corner (m).
    pub min: Vector3<f64>,
    /// Upper corner (m).
    pub max: Vector3<f64>,
}

/// The nearest obstacle to each point within `radius_m`.
#[derive(Clone, Debug, PartialEq)]
pub struct NearestQuery {
    /// Query points (world frame).
    pub points: Vec<Vector3<f64>>,
    /// Search radius (m).
    pub radius_m: f64,
}

/// The occupancy at each point.
#[derive(Clone, Debug, PartialEq)]
pub struct OccupancyQuery {
    /// Query points (world frame).
    pub points: Vec<Vector3<f64>>,
    /// Level to look at; `None`: the finest that contains the point.
    pub level: Option<usize>,
}

/// Occupied cells in a box.
#[derive(Clone, Debug, PartialEq)]
pub struct BoxQuery {
    /// The box.
    pub aabb: Aabb,
    /// Level to look at; `None`: the finest.
    pub level: Option<usize>,
}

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

/// A snapshot of a level or all, optionally restricted to a box.
#[derive(Clone, Debug, PartialEq)]
pub struct SnapshotQuery {
    /// A single level; `None`: all.
    pub level: Option<usize>,
    /// Only the part inside this box.
    pub aabb: Option<Aabb>,
    /// Bit set of `SnapshotContent` (never 0: 0 on the wire means everything).
    pub content: u32,
}

/// Everything, as the `SnapshotContent` bit set.
pub const ALL_CONTENT: u32 = 7;

/// The payload decoded as `M`, checking a schema given in the encoding.
pub(crate) fn decode<M: Message + Name + Default>(request: &Request) -> Result<M, RequestError> {
    let expected = M::full_name();
    if let Some(schema) = request.schema.as_deref()
        && schema != expected
    {
        return Err(RequestError::malformed(format!(
            "payload schema is `{schema}`, this request takes `{expected}`"
        )));
    }
    let payload = request.payload.as_deref().unwrap_or_default();
    M::decode(payload)
        .map_err(|e| RequestError::malformed(format!("payload is not a valid {expected}: {e}")))
}

/// Points from a packed `x0 y0 z0 x1 ...` array, at most `max` of them.
pub(crate) fn points(
    xyz: &[f64],
    field: &str,
    max: usize,
) -> Result<Vec<Vector3<f64>>, RequestError> {
    if !xyz.len().is_multiple_of(3) {
        return Err(RequestError::invalid(format!(
            "`{field}` has {} values, not a multiple of 3",
            xyz.len()
        )));
    }
    let count = xyz.len() / 3;
    if count > max {
        return Err(RequestError::too_large(format!(
            "`{field}` has {count} points, the limit is {max} (server.limits)"
        )));
    }
    if let Some(index) = xyz.iter().position(|v| !v.is_finite()) {
        return Err(RequestError::invalid(format!(
            "`{field}`[{index}] is not finite"
        )));
    }
    Ok(xyz
        .chunks_exact(3)
        .map(|c| Vector3::new(c[0], c[1], c[2]))
        .collect())
}

/// A finite vector from a message field.
pub(crate) fn vec3(v: Option<&proto::Vec3>, field: &str) -> Result<Vector3<f64>, RequestError> {
    let v = v.ok_or_else(|| RequestError::invalid(format!("missing `{field}`")))?;
    let out = Vector3::new(v.x, v.y, v.z);
    if !out.iter().all(|c| c.is_finite()) {
        return Err(RequestError::invalid(format!("`{field}` is not finite")));
    }
    Ok(out)
}

/// A box no longer than the limit on any edge, `min <= max`.
pub(crate) fn aabb(
    min: Vector3<f64>,
    max: Vector3<f64>,
    limits: &QueryLimits,
) -> Result<Aabb, RequestError> {
    if (0..3).any(|i| min[i] > max[i]) {
        return Err(RequestError::invalid(format!(
            "box min {:?} exceeds max {:?} on some axis",
            min.as_slice(),
            max.as_slice()
        )));
    }
    let longest = (max - min).max();
    if longest > limits.max_box_edge_m {
        return Err(RequestError::too_large(format!(
            "box edge {longest} m exceeds the limit {} m (server.limits.max_box_edge_m)",
            limits.max_box_edge_m
        )));
    }
    Ok(Aabb { min, max })
}

pub(crate) fn proto_box(
    b: Option<&proto::Box3>,
    limits: &QueryLimits,
) -> Result<Aabb, RequestError> {
    let b = b.ok_or_else(|| RequestError::invalid("missing `box`"))?;
    aabb(
        vec3(b.min.as_ref(), "box.min")?,
        vec3(b.max.as_ref(), "box.max")?,
        limits,
    )
}

/// A box from `min_x` ... `max_z` selector parameters, if any of them is given.
pub(crate) fn param_box(
    params: &Params,
    limits: &QueryLimits,
) -> Result<Option<Aabb>, RequestError> {
    const NAMES: [&str; 6] = ["min_x", "min_y", "min_z", "max_x", "max_y", "max_z"];
    if NAMES.iter().all(|n| params.get(n).is_none()) {
        return Ok(None);
    }
    let min = params.point(["min_x", "min_y", "min_z"])?;
    let max = params.point(["max_x", "max_y", "max_z"])?;
    aabb(min.into(), max.into(), limits).map(Some)
}

/// A radius in `(0, max]`; `None`: `max`.
pub(crate) fn radius(value: Option<f64>, name: &str, max: f64) -> Result<f64, RequestError> {
    let r = value.unwrap_or(max);
    if !(r.is_finite() && r > 0.0 && r <= max) {
        return Err(RequestError::invalid(format!(
            "`{name}` = {r} must be in (0, {max}] m"
        )));
    }
    Ok(r)
}

pub(crate) fn unknown_from_proto(value: i32) -> Result<Unknown, RequestError> {
    match proto::UnknownPolicy::try_from(value) {
        Ok(proto::UnknownPolicy::Unspecified | proto::UnknownPolicy::Free) => Ok(Unknown::Free),
        Ok(proto::UnknownPolicy::Occupied) => Ok(Unknown::Occupied),
        Err(_) => Err(RequestError::invalid(format!(
            "unknown policy {value} is not 0, 1 or 2"
        ))),
    }
}

pub(crate) fn unknown_from_param(params: &Params) -> Result<Unknown, RequestError> {
    match params.get("unknown") {
        None | Some("free") => Ok(Unknown::Free),
        Some("occupied") => Ok(Unknown::Occupied),
        Some(other) => Err(RequestError::invalid(format!(
            "parameter `unknown` = `{other}`: use `free` or `occupied`"
        ))),
    }
}

pub(crate) fn level(value: Option<u32>) -> Option<usize> {
    value.map(|l| l as usize)
}

/// A unit direction from a non-zero vector.
pub(crate) fn direction(d: Vector3<f64>, field: &str) -> Result<Vector3<f64>, RequestError> {
    let norm = d.norm();
    if !(norm.is_finite() && norm > 1e-12) {
        return Err(RequestError::invalid(format!(
            "`{field}` must be a non-zero vector"
        )));
    }
    Ok(d / norm)
}
