//! The calibration chain `base ← rotator(angle) ← laser` and the beam directions of a line
//! geometry, cached: a beam of range `r` and direction `d` (rotator frame, before the turn) is
//! `base_from_rotator · Rx(angle) · (r·d + t_laser)`, computed per beam as an origin and a
//! direction in the base frame, so that every echo costs one multiply-add.
//!
//! Per beam the chain runs in `f32` SIMD (glam), the precision the scan stores its points in
//! (3 µm at 30 m); the directions are computed in `f64` once per line geometry.

use glam::{Mat3A, Vec3A};
use nalgebra::{Matrix3, Vector3};

use super::line::LaserLine;
use crate::math::Pose;

/// The fixed parts of the chain and the directions of the last line geometry seen.
#[derive(Clone, Debug)]
pub(super) struct Chain {
    base_rotation: Mat3A,
    laser_rotation: Matrix3<f64>,
    geometry: (usize, u32, u32),
    /// Per beam of the last geometry, its direction in the base frame as `a + cos·b + sin·c`
    /// of the rotator's angle: [`Turned`] terms.
    directions: Vec<Turned>,
    /// The laser's origin in the base frame, the same way (plus the base translation).
    origin: Turned,
}

/// A vector of the rotator frame turned by the rotator and taken to the base frame, as
/// `base_from_rotator · Rx(angle) · v = a + cos(angle)·b + sin(angle)·c`: the turn mixes the
/// second and third axes, so the three terms are fixed per `v`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Turned {
    a: Vec3A,
    b: Vec3A,
    c: Vec3A,
}

impl Turned {
    fn new(rotation: &Mat3A, v: Vec3A) -> Self {
        let (x, y, z) = (rotation.x_axis, rotation.y_axis, rotation.z_axis);
        Self {
            a: x * v.x,
            b: y * v.y + z * v.z,
            c: z * v.y - y * v.z,
        }
    }

    #[inline]
    fn at(&self, (cos, sin): (f32, f32)) -> Vec3A {
        self.a + self.b * cos + self.c * sin
    }
}

/// The `f32` SIMD vector of `v`.
fn vec3a(v: &Vector3<f64>) -> Vec3A {
    Vec3A::new(v.x as f32, v.y as f32, v.z as f32)
}

impl Chain {
    pub(super) fn new(base_from_rotator: &Pose, rotator_from_laser: &Pose) -> Self {
        let base = base_from_rotator.rotation.to_rotation_matrix().into_inner();
        let column = |c: usize| vec3a(&base.column(c).into_owned());
        let base_rotation = Mat3A::from_cols(column(0), column(1), column(2));
        let mut origin = Turned::new(
            &base_rotation,
            vec3a(&rotator_from_laser.translation.vector),
        );
        origin.a += vec3a(&base_from_rotator.translation.vector);
        Self {
            base_rotation,
            laser_rotation: rotator_from_laser
                .rotation
                .to_rotation_matrix()
                .into_inner(),
            geometry: (0, 0, 0),
            directions: Vec::new(),
            origin,
        }
    }

    /// The beam directions of the last line given to [`Self::cache_directions`].
    pub(super) fn directions(&self) -> &[Turned] {
        &self.directions
    }

    /// Computes the beam directions of `line` (unit vectors), unless its geometry is the last
    /// line's.
    pub(super) fn cache_directions(&mut self, line: &LaserLine) {
        let key = (
            line.beams(),
            line.angle_min_rad.to_bits(),
            line.angle_increment_rad.to_bits(),
        );
        if key != self.geometry {
            let (min, step) = (
                f64::from(line.angle_min_rad),
                f64::from(line.angle_increment_rad),
            );
            self.directions = (0..key.0)
                .map(|j| {
                    let (s, c) = (min + j as f64 * step).sin_cos();
                    let d = vec3a(&(self.laser_rotation * Vector3::new(c, s, 0.0)));
                    Turned::new(&self.base_rotation, d)
                })
                .collect();
            self.geometry = key;
        }
    }

    /// The beam of `direction` with the rotator turned to (`cos`, `sin`), in the base frame:
    /// its unit direction `w` and its origin `o`, so that the return of range `r` is
    /// `o + r·w` (one multiply-add per echo).
    #[inline]
    pub(super) fn beam(&self, direction: &Turned, turn: (f32, f32)) -> (Vec3A, Vec3A) {
        (direction.at(turn), self.origin.at(turn))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    #[test]
    fn a_beam_is_the_chain_applied_to_its_range() {
        let base = Pose::from_parts(
            Vector3::new(0.1, -0.2, 0.3).into(),
            UnitQuaternion::from_euler_angles(0.0, std::f64::consts::FRAC_PI_4, 0.2),
        );
        let laser = Pose::from_parts(
            Vector3::new(0.02, 0.01, -0.03).into(),
            UnitQuaternion::from_euler_angles(0.01, 0.0, 0.02),
        );
        let chain = Chain::new(&base, &laser);
        let (angle, beam, range) = (0.7_f64, -1.1_f64, 4.5_f64);
        let d = laser.rotation * Vector3::new(beam.cos(), beam.sin(), 0.0);
        let turned: nalgebra::Point3<f64> = (UnitQuaternion::from_euler_angles(angle, 0.0, 0.0)
            * (d * range + laser.translation.vector))
            .into();
        let expected = base * turned;
        let turned = Turned::new(&chain.base_rotation, vec3a(&d));
        let (w, o) = chain.beam(&turned, (angle.cos() as f32, angle.sin() as f32));
        let p = o + w * range as f32;
        let p: nalgebra::Point3<f64> = nalgebra::Point3::new(p.x, p.y, p.z).cast();
        assert!((p - expected).norm() < 1e-5, "{p} vs {expected}");
        assert!((w.length() - 1.0).abs() < 1e-6);
    }
}
