//! The calibration chain `base ← rotator(angle) ← laser` and the beam directions of a line
//! geometry, cached: a beam of range `r` and direction `d` (rotator frame, before the turn) is
//! `base_from_rotator · Rx(angle) · (r·d + t_laser)`.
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
    base_translation: Vec3A,
    laser_rotation: Matrix3<f64>,
    laser_translation: Vec3A,
    geometry: (usize, u32, u32),
    directions: Vec<Vec3A>,
}

/// The `f32` SIMD vector of `v`.
fn vec3a(v: &Vector3<f64>) -> Vec3A {
    Vec3A::new(v.x as f32, v.y as f32, v.z as f32)
}

impl Chain {
    pub(super) fn new(base_from_rotator: &Pose, rotator_from_laser: &Pose) -> Self {
        let base = base_from_rotator.rotation.to_rotation_matrix().into_inner();
        let column = |c: usize| vec3a(&base.column(c).into_owned());
        Self {
            base_rotation: Mat3A::from_cols(column(0), column(1), column(2)),
            base_translation: vec3a(&base_from_rotator.translation.vector),
            laser_rotation: rotator_from_laser
                .rotation
                .to_rotation_matrix()
                .into_inner(),
            laser_translation: vec3a(&rotator_from_laser.translation.vector),
            geometry: (0, 0, 0),
            directions: Vec::new(),
        }
    }

    /// The beam directions of the last line given to [`Self::cache_directions`].
    pub(super) fn directions(&self) -> &[Vec3A] {
        &self.directions
    }

    /// Computes the beam directions of `line` in the rotator frame before the turn (unit
    /// vectors), unless its geometry is the last line's.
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
                    vec3a(&(self.laser_rotation * Vector3::new(c, s, 0.0)))
                })
                .collect();
            self.geometry = key;
        }
    }

    /// The point of range `range` along `direction`, the rotator turned to (`cos`, `sin`), in
    /// the base frame.
    #[inline]
    pub(super) fn point(&self, direction: Vec3A, range: f32, turn: (f32, f32)) -> Vec3A {
        let q = direction * range + self.laser_translation;
        self.base_rotation * rotate_x(q, turn) + self.base_translation
    }

    /// A direction turned to (`cos`, `sin`), in the base frame.
    #[inline]
    pub(super) fn direction(&self, direction: Vec3A, turn: (f32, f32)) -> Vec3A {
        self.base_rotation * rotate_x(direction, turn)
    }
}

/// `Rx(angle) · v` for (`cos`, `sin`) of the angle.
#[inline]
fn rotate_x(v: Vec3A, (c, s): (f32, f32)) -> Vec3A {
    Vec3A::new(v.x, c * v.y - s * v.z, s * v.y + c * v.z)
}
