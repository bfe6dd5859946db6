//! Request fields in domain terms, validated against the limits: points, boxes, radii,
//! directions, levels, the unknown-space policy.

use nalgebra::Vector3;

use super::error::RequestError;
use super::params::Params;
use crate::server::config::QueryLimits;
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

impl Aabb {
    /// Whether `p` lies inside (edges included).
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        (0..3).all(|i| self.min[i] <= p[i] && p[i] <= self.max[i])
    }
}

impl From<&Aabb> for proto::Box3 {
    fn from(b: &Aabb) -> Self {
        Self {
            min: Some((&b.min).into()),
            max: Some((&b.max).into()),
        }
    }
}

/// The selector parameters of a box and its level.
pub const BOX_PARAMS: [&str; 7] = [
    "min_x", "min_y", "min_z", "max_x", "max_y", "max_z", "level",
];

/// A number for a message: plain below a million, scientific above (never 309 digits).
pub fn number(x: f64) -> String {
    if x.abs() < 1e6 {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// Points from a packed `x0 y0 z0 x1 ...` array, at most `max` of them.
pub fn points(xyz: &[f64], field: &str, max: usize) -> Result<Vec<Vector3<f64>>, RequestError> {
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
pub fn vec3(v: Option<&proto::Vec3>, field: &str) -> Result<Vector3<f64>, RequestError> {
    let v = v.ok_or_else(|| RequestError::invalid(format!("missing `{field}`")))?;
    let out = Vector3::new(v.x, v.y, v.z);
    if !out.iter().all(|c| c.is_finite()) {
        return Err(RequestError::invalid(format!("`{field}` is not finite")));
    }
    Ok(out)
}

/// A box no longer than the limit on any edge, `min <= max`.
pub fn aabb(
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
            "box edge {} m exceeds the limit {} m (server.limits.max_box_edge_m)",
            number(longest),
            limits.max_box_edge_m
        )));
    }
    Ok(Aabb { min, max })
}

/// The box of a message field.
pub fn proto_box(b: Option<&proto::Box3>, limits: &QueryLimits) -> Result<Aabb, RequestError> {
    let b = b.ok_or_else(|| RequestError::invalid("missing `box`"))?;
    aabb(
        vec3(b.min.as_ref(), "box.min")?,
        vec3(b.max.as_ref(), "box.max")?,
        limits,
    )
}

/// A box from `min_x` ... `max_z` selector parameters, if any of them is given.
pub fn param_box(params: &Params, limits: &QueryLimits) -> Result<Option<Aabb>, RequestError> {
    const NAMES: [&str; 6] = ["min_x", "min_y", "min_z", "max_x", "max_y", "max_z"];
    if NAMES.iter().all(|n| params.get(n).is_none()) {
        return Ok(None);
    }
    let min = params.point(["min_x", "min_y", "min_z"])?;
    let max = params.point(["max_x", "max_y", "max_z"])?;
    aabb(min.into(), max.into(), limits).map(Some)
}

/// A radius in `(0, max]`; `None`: `max`.
pub fn radius(value: Option<f64>, name: &str, max: f64) -> Result<f64, RequestError> {
    let r = value.unwrap_or(max);
    if !(r.is_finite() && r > 0.0 && r <= max) {
        return Err(RequestError::invalid(format!(
            "`{name}` = {} must be in (0, {max}] m",
            number(r)
        )));
    }
    Ok(r)
}

/// The unknown-space policy of a message.
pub fn unknown_from_proto(value: i32) -> Result<Unknown, RequestError> {
    crate::wire::unknown_from_proto(value)
        .ok_or_else(|| RequestError::invalid(format!("unknown policy {value} is not 0, 1 or 2")))
}

/// The unknown-space policy of the `unknown` selector parameter.
pub fn unknown_from_param(params: &Params) -> Result<Unknown, RequestError> {
    match params.get("unknown") {
        None | Some("free") => Ok(Unknown::Free),
        Some("occupied") => Ok(Unknown::Occupied),
        Some(other) => Err(RequestError::invalid(format!(
            "parameter `unknown` = `{other}`: use `free` or `occupied`"
        ))),
    }
}

/// A level index from the wire.
pub fn level(value: Option<u32>) -> Option<usize> {
    value.map(|l| l as usize)
}

/// Refuses a level the map does not have (`levels` of them: indices `0..=levels - 1`).
pub fn check_level(level: Option<usize>, levels: usize) -> Result<(), RequestError> {
    match level {
        Some(l) if l >= levels => Err(RequestError::invalid(format!(
            "level {l} does not exist: the map has levels 0 to {}",
            levels.saturating_sub(1)
        ))),
        _ => Ok(()),
    }
}

/// A unit direction from a non-zero finite vector. When the norm overflows (components near
/// 1e155 and above), the vector is first scaled by its largest component.
pub fn direction(d: Vector3<f64>, field: &str) -> Result<Vector3<f64>, RequestError> {
    let invalid = || RequestError::invalid(format!("`{field}` must be a non-zero finite vector"));
    if !d.iter().all(|c| c.is_finite()) {
        return Err(invalid());
    }
    let norm = d.norm();
    if norm.is_finite() {
        return if norm > 1e-12 {
            Ok(d / norm)
        } else {
            Err(invalid())
        };
    }
    let scaled = d / d.amax();
    Ok(scaled / scaled.norm())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn huge_ray_direction_is_normalised_without_overflow() {
        let d = direction(Vector3::new(1e155, 1e155, 0.05e155), "d").unwrap();
        let expected = Vector3::new(1.0, 1.0, 0.05).normalize();
        assert!((d - expected).norm() < 1e-12, "{d:?}");
        assert!(direction(Vector3::zeros(), "d").is_err());
        assert!(direction(Vector3::new(1e-13, 0.0, 0.0), "d").is_err());
    }

    #[test]
    fn huge_radius_prints_sanely() {
        let e = radius(Some(1e308), "radius", 10.0).unwrap_err();
        assert!(e.message.contains("1e308"), "{e}");
        assert!(e.message.len() < 80, "{e}");
    }
}
