//! Analytic primitives with exact ray intersection: planes, boxes, cylinders, spheres.
//!
//! Every shape is a solid. A ray that starts inside a solid hits its inner surface (a sensor
//! inside a box sees the box's walls), so `contains` and `hit_distance` agree.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// Smallest accepted hit distance (m): hits closer than this are ignored (self-intersection).
const MIN_HIT: f64 = 1e-9;

/// The larger of two numbers (plain comparison: cheaper than `f64::max`'s NaN handling).
#[inline]
pub(crate) fn max(a: f64, b: f64) -> f64 {
    if a > b { a } else { b }
}

/// The smaller of two numbers (plain comparison).
#[inline]
pub(crate) fn min(a: f64, b: f64) -> f64 {
    if a < b { a } else { b }
}

/// A ray with its direction's reciprocal precomputed (for slab tests).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Ray {
    pub origin: Vector3<f64>,
    pub dir: Vector3<f64>,
    pub inv_dir: Vector3<f64>,
}

impl Ray {
    pub(crate) fn new(origin: Vector3<f64>, dir: Vector3<f64>) -> Self {
        Self {
            origin,
            dir,
            inv_dir: dir.map(|d| 1.0 / d),
        }
    }
}

/// An infinite plane `normal · p = offset`; the solid is the half-space `normal · p < offset`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plane {
    /// Unit normal, pointing out of the solid.
    pub normal: Vector3<f64>,
    /// Signed distance of the plane from the origin along `normal` (m).
    pub offset: f64,
}

/// A box with arbitrary orientation (axis-aligned when `rotation` is the identity).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrientedBox {
    /// Centre in the world (m).
    pub center: Vector3<f64>,
    /// Half the edge lengths along the box's own axes (m).
    pub half_extents: Vector3<f64>,
    /// `world_from_box` rotation.
    pub rotation: UnitQuaternion<f64>,
    /// `box_from_world` rotation matrix (cached from `rotation`).
    box_from_world: Matrix3<f64>,
    /// `rotation` is the identity (the slab test then needs no rotation).
    axis_aligned: bool,
}

/// A capped cylinder from `base` along the unit `axis` for `length` metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cylinder {
    /// Centre of the bottom cap (m).
    pub base: Vector3<f64>,
    /// Unit axis direction.
    pub axis: Vector3<f64>,
    /// Length along the axis (m).
    pub length: f64,
    /// Radius (m).
    pub radius: f64,
}

/// A solid sphere.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sphere {
    /// Centre (m).
    pub center: Vector3<f64>,
    /// Radius (m).
    pub radius: f64,
}

/// One analytic primitive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// An unbounded half-space (ground, a ceiling).
    Plane(Plane),
    /// A box, axis-aligned or oriented.
    Box(OrientedBox),
    /// A capped cylinder (pillar, trunk, pole).
    Cylinder(Cylinder),
    /// A sphere (tree crown, ball).
    Sphere(Sphere),
}

impl Plane {
    /// The plane through `point` with outward `normal` (normalised here).
    pub fn new(normal: Vector3<f64>, point: Vector3<f64>) -> Self {
        let normal = normal.normalize();
        Self {
            normal,
            offset: normal.dot(&point),
        }
    }

    fn hit_distance(&self, ray: &Ray) -> Option<f64> {
        let denom = self.normal.dot(&ray.dir);
        if denom == 0.0 {
            return None;
        }
        let t = (self.offset - self.normal.dot(&ray.origin)) / denom;
        (t > MIN_HIT).then_some(t)
    }
}

impl OrientedBox {
    /// A box with centre, half extents and orientation.
    pub fn new(
        center: Vector3<f64>,
        half_extents: Vector3<f64>,
        rotation: UnitQuaternion<f64>,
    ) -> Self {
        Self {
            center,
            half_extents,
            rotation,
            box_from_world: rotation.inverse().to_rotation_matrix().into_inner(),
            axis_aligned: rotation == UnitQuaternion::identity(),
        }
    }

    /// The axis-aligned box between the corners `min` and `max`.
    pub fn axis_aligned(min: Vector3<f64>, max: Vector3<f64>) -> Self {
        Self::new(
            (min + max) / 2.0,
            (max - min) / 2.0,
            UnitQuaternion::identity(),
        )
    }

    /// A box of the given `size` whose bottom face is centred at `bottom`, turned by `yaw`
    /// (rad) about the vertical.
    pub fn standing(bottom: Vector3<f64>, size: Vector3<f64>, yaw: f64) -> Self {
        let center = bottom + Vector3::new(0.0, 0.0, size.z / 2.0);
        Self::new(
            center,
            size / 2.0,
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        )
    }

    /// Slab test: the entry and exit parameters of the ray, if it meets the box.
    fn slabs(&self, ray: &Ray) -> Option<(f64, f64)> {
        let (o, inv) = if self.axis_aligned {
            (ray.origin - self.center, ray.inv_dir)
        } else {
            let d = self.box_from_world * ray.dir;
            (
                self.box_from_world * (ray.origin - self.center),
                d.map(|d| 1.0 / d),
            )
        };
        let h = &self.half_extents;
        let slab = |o: f64, inv: f64, h: f64| {
            let (t0, t1) = ((-h - o) * inv, (h - o) * inv);
            if t0 < t1 { (t0, t1) } else { (t1, t0) }
        };
        let (x0, x1) = slab(o.x, inv.x, h.x);
        let (y0, y1) = slab(o.y, inv.y, h.y);
        let (z0, z1) = slab(o.z, inv.z, h.z);
        let t_near = max(max(x0, y0), z0);
        let t_far = min(min(x1, y1), z1);
        // NaN (ray parallel to and on a face) compares false and is treated as a miss.
        (t_near <= t_far).then_some((t_near, t_far))
    }

    fn normal_at(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let rel = p - self.center;
        let local = if self.axis_aligned {
            rel
        } else {
            self.box_from_world * rel
        };
        let mut best = 0;
        let mut best_gap = f64::INFINITY;
        for k in 0..3 {
            let gap = self.half_extents[k] - local[k].abs();
            if gap < best_gap {
                best_gap = gap;
                best = k;
            }
        }
        let mut n = Vector3::zeros();
        n[best] = local[best].signum();
        if self.axis_aligned {
            n
        } else {
            self.rotation * n
        }
    }

    fn corners(&self) -> impl Iterator<Item = Vector3<f64>> + '_ {
        (0..8).map(move |i| {
            let sign = |bit: u32| if i & (1 << bit) == 0 { -1.0 } else { 1.0 };
            let local = Vector3::new(
                sign(0) * self.half_extents.x,
                sign(1) * self.half_extents.y,
                sign(2) * self.half_extents.z,
            );
            self.center + self.rotation * local
        })
    }
}

impl Cylinder {
    /// The cylinder from `start` to `end` (any direction: a horizontal cable, a slanted
    /// branch); `None` when the two ends coincide or the radius is not positive and finite.
    pub fn between(start: Vector3<f64>, end: Vector3<f64>, radius: f64) -> Option<Self> {
        let span = end - start;
        let length = span.norm();
        let axis = span.try_normalize(1e-12)?;
        (radius > 0.0 && radius.is_finite() && length.is_finite()).then_some(Self {
            base: start,
            axis,
            length,
            radius,
        })
    }

    /// A vertical cylinder standing on `base`.
    pub fn vertical(base: Vector3<f64>, radius: f64, height: f64) -> Self {
        Self {
            base,
            axis: Vector3::z(),
            length: height,
            radius,
        }
    }

    /// Entry and exit parameters of the ray through the infinite tube and the cap slab.
    fn span(&self, origin: &Vector3<f64>, dir: &Vector3<f64>) -> Option<(f64, f64)> {
        let rel = origin - self.base;
        let (oa, da) = (rel.dot(&self.axis), dir.dot(&self.axis));
        let (o_perp, d_perp) = (rel - self.axis * oa, dir - self.axis * da);
        let a = d_perp.norm_squared();
        let b = o_perp.dot(&d_perp);
        let c = o_perp.norm_squared() - self.radius * self.radius;
        let (mut t_near, mut t_far) = if a < 1e-18 {
            if c > 0.0 {
                return None;
            }
            (f64::NEG_INFINITY, f64::INFINITY)
        } else {
            let disc = b * b - a * c;
            if disc < 0.0 {
                return None;
            }
            let root = disc.sqrt();
            ((-b - root) / a, (-b + root) / a)
        };
        if da == 0.0 {
            if oa < 0.0 || oa > self.length {
                return None;
            }
        } else {
            let (t0, t1) = (-oa / da, (self.length - oa) / da);
            t_near = t_near.max(t0.min(t1));
            t_far = t_far.min(t0.max(t1));
        }
        (t_near <= t_far).then_some((t_near, t_far))
    }

    fn normal_at(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let rel = p - self.base;
        let along = rel.dot(&self.axis);
        let radial = rel - self.axis * along;
        let side_gap = self.radius - radial.norm();
        let cap_gap = along.min(self.length - along);
        if cap_gap < side_gap {
            if along < self.length / 2.0 {
                -self.axis
            } else {
                self.axis
            }
        } else {
            radial.normalize()
        }
    }
}

impl Sphere {
    fn span(&self, origin: &Vector3<f64>, dir: &Vector3<f64>) -> Option<(f64, f64)> {
        let rel = origin - self.center;
        let a = dir.norm_squared();
        let b = rel.dot(dir);
        let c = rel.norm_squared() - self.radius * self.radius;
        let disc = b * b - a * c;
        if disc < 0.0 {
            return None;
        }
        let root = disc.sqrt();
        Some(((-b - root) / a, (-b + root) / a))
    }
}

/// The first `t > 0` of an entry/exit span: the entry, or the exit when the origin is inside.
fn first_positive(span: Option<(f64, f64)>) -> Option<f64> {
    let (t_near, t_far) = span?;
    if t_near > MIN_HIT {
        Some(t_near)
    } else if t_far > MIN_HIT {
        Some(t_far)
    } else {
        None
    }
}

impl Shape {
    /// Ray parameter of the first surface hit (`origin + t·dir`, `t > 0`), if any.
    /// With a unit `dir`, `t` is the distance in metres.
    pub fn hit_distance(&self, origin: &Vector3<f64>, dir: &Vector3<f64>) -> Option<f64> {
        self.hit(&Ray::new(*origin, *dir))
    }

    /// [`Shape::hit_distance`] for a prepared ray.
    pub(crate) fn hit(&self, ray: &Ray) -> Option<f64> {
        match self {
            Shape::Plane(p) => p.hit_distance(ray),
            Shape::Box(b) => first_positive(b.slabs(ray)),
            Shape::Cylinder(c) => first_positive(c.span(&ray.origin, &ray.dir)),
            Shape::Sphere(s) => first_positive(s.span(&ray.origin, &ray.dir)),
        }
    }

    /// Outward unit surface normal at a point `p` on (or near) the surface.
    pub fn normal_at(&self, p: &Vector3<f64>) -> Vector3<f64> {
        match self {
            Shape::Plane(plane) => plane.normal,
            Shape::Box(b) => b.normal_at(p),
            Shape::Cylinder(c) => c.normal_at(p),
            Shape::Sphere(s) => (p - s.center).normalize(),
        }
    }

    /// `true` when `p` lies inside the solid (or on its surface).
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        match self {
            Shape::Plane(plane) => plane.normal.dot(p) <= plane.offset,
            Shape::Box(b) => {
                let local = b.box_from_world * (p - b.center);
                (0..3).all(|k| local[k].abs() <= b.half_extents[k])
            }
            Shape::Cylinder(c) => {
                let rel = p - c.base;
                let along = rel.dot(&c.axis);
                let radial = rel - c.axis * along;
                (0.0..=c.length).contains(&along) && radial.norm() <= c.radius
            }
            Shape::Sphere(s) => (p - s.center).norm() <= s.radius,
        }
    }

    /// Euclidean distance (m) from `p` to the solid: 0 inside or on it, else the distance to
    /// its nearest surface point.
    pub fn distance_to(&self, p: &Vector3<f64>) -> f64 {
        match self {
            Shape::Plane(plane) => max(plane.normal.dot(p) - plane.offset, 0.0),
            Shape::Box(b) => {
                let local = b.box_from_world * (p - b.center);
                let outside = (local.abs() - b.half_extents).map(|v| max(v, 0.0));
                outside.norm()
            }
            Shape::Cylinder(c) => {
                let rel = p - c.base;
                let along = rel.dot(&c.axis);
                let radial = (rel - c.axis * along).norm();
                let beyond_side = max(radial - c.radius, 0.0);
                let beyond_cap = max(max(-along, along - c.length), 0.0);
                beyond_side.hypot(beyond_cap)
            }
            Shape::Sphere(s) => max((p - s.center).norm() - s.radius, 0.0),
        }
    }

    /// The axis-aligned bounds `(min, max)`, or `None` for an unbounded plane.
    pub fn bounds(&self) -> Option<(Vector3<f64>, Vector3<f64>)> {
        match self {
            Shape::Plane(_) => None,
            Shape::Box(b) => {
                let mut lo = Vector3::repeat(f64::INFINITY);
                let mut hi = Vector3::repeat(f64::NEG_INFINITY);
                for c in b.corners() {
                    lo = lo.inf(&c);
                    hi = hi.sup(&c);
                }
                Some((lo, hi))
            }
            Shape::Cylinder(c) => {
                let top = c.base + c.axis * c.length;
                // Per axis, a disc of radius r perpendicular to `axis` extends r·sqrt(1 − a_k²).
                let reach = c.axis.map(|a| c.radius * (1.0 - a * a).max(0.0).sqrt());
                Some((c.base.inf(&top) - reach, c.base.sup(&top) + reach))
            }
            Shape::Sphere(s) => {
                let r = Vector3::repeat(s.radius);
                Some((s.center - r, s.center + r))
            }
        }
    }

    /// The shape moved by `offset`.
    pub fn translated(&self, offset: &Vector3<f64>) -> Shape {
        let mut moved = *self;
        match &mut moved {
            Shape::Plane(p) => p.offset += p.normal.dot(offset),
            Shape::Box(b) => b.center += offset,
            Shape::Cylinder(c) => c.base += offset,
            Shape::Sphere(s) => s.center += offset,
        }
        moved
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z)
    }

    /// The distance to a solid is 0 inside and equals the distance to the first hit of a ray
    /// from outside straight at the surface.
    #[test]
    fn distance_to_is_zero_inside_and_the_gap_outside() {
        let turned = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.7);
        let shapes = [
            Shape::Plane(Plane::new(v(0.0, 0.0, 1.0), v(0.0, 0.0, 2.0))),
            Shape::Box(OrientedBox::new(v(1.0, 2.0, 3.0), v(0.5, 1.0, 1.5), turned)),
            Shape::Cylinder(Cylinder::vertical(v(0.0, 0.0, 0.0), 0.3, 2.0)),
            Shape::Sphere(Sphere {
                center: v(-1.0, 0.0, 1.0),
                radius: 0.4,
            }),
        ];
        let inside = [
            v(5.0, 5.0, 1.0),
            v(1.0, 2.0, 3.0),
            v(0.1, 0.0, 1.0),
            v(-1.0, 0.1, 1.0),
        ];
        for (shape, p) in shapes.iter().zip(&inside) {
            assert!(shape.contains(p));
            assert_eq!(shape.distance_to(p), 0.0, "{shape:?}");
        }
        // Plane, box face, cylinder side, cylinder cap edge, sphere.
        assert!((shapes[0].distance_to(&v(3.0, -1.0, 2.75)) - 0.75).abs() < 1e-12);
        let face = v(1.0, 2.0, 3.0) + turned * v(0.5 + 0.2, 0.0, 0.0);
        assert!((shapes[1].distance_to(&face) - 0.2).abs() < 1e-12);
        assert!((shapes[2].distance_to(&v(0.0, 1.3, 1.0)) - 1.0).abs() < 1e-12);
        let corner = v(0.3 + 0.3, 0.0, 2.0 + 0.4);
        assert!((shapes[2].distance_to(&corner) - 0.5).abs() < 1e-12);
        assert!((shapes[3].distance_to(&v(-1.0, 0.0, 2.4)) - 1.0).abs() < 1e-12);
        // From outside, the distance is at most the range of any ray that hits.
        for shape in &shapes[1..] {
            for p in [v(4.0, -3.0, 1.0), v(-3.0, 2.0, 4.0)] {
                let towards = shape.bounds().map(|(lo, hi)| (lo + hi) / 2.0 - p);
                let dir = towards.and_then(|d| d.try_normalize(0.0)).expect("bounded");
                let hit = shape.hit_distance(&p, &dir).expect("aimed at the centre");
                assert!(shape.distance_to(&p) <= hit + 1e-12, "{shape:?}");
            }
        }
    }

    /// A cylinder between two points: a horizontal cable is hit by a ray from below, across
    /// its whole length, and refused when degenerate.
    #[test]
    fn a_cylinder_between_two_points_is_a_cable() {
        let cable = Cylinder::between(v(0.0, -5.0, 3.0), v(0.0, 5.0, 3.0), 0.005).expect("valid");
        assert!((cable.length - 10.0).abs() < 1e-12);
        let cable = Shape::Cylinder(cable);
        for y in [-4.9, 0.0, 4.9] {
            let hit = cable.hit_distance(&v(0.0, y, 0.0), &v(0.0, 0.0, 1.0));
            assert!((hit.expect("under the cable") - 2.995).abs() < 1e-9);
        }
        assert!(
            cable
                .hit_distance(&v(0.006, 0.0, 0.0), &v(0.0, 0.0, 1.0))
                .is_none()
        );
        assert!(
            cable
                .hit_distance(&v(0.0, 5.1, 0.0), &v(0.0, 0.0, 1.0))
                .is_none()
        );
        assert!((cable.distance_to(&v(0.0, 0.0, 2.0)) - 0.995).abs() < 1e-12);
        assert!(Cylinder::between(v(1.0, 1.0, 1.0), v(1.0, 1.0, 1.0), 0.1).is_none());
        assert!(Cylinder::between(v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0), 0.0).is_none());
        assert!(Cylinder::between(v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0), f64::NAN).is_none());
    }
}
