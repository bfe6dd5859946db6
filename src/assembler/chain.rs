//! The calibration chain `base ← rotator(angle) ← laser` and the beam directions of a line
//! geometry, cached: a beam of range `r` and direction `d` (rotator frame, before the turn) is
//! `base_from_rotator · Rx(angle) · (r·d + t_laser)`.

use nalgebra::{Matrix3, Vector3};

use super::line::LaserLine;
use crate::math::Pose;

/// The fixed parts of the chain and the directions of the last line geometry seen.
#[derive(Clone, Debug)]
pub(super) struct Chain {
    base_rotation: Matrix3<f64>,
    base_translation: Vector3<f64>,
    laser_rotation: Matrix3<f64>,
    laser_translation: Vector3<f64>,
    geometry: (usize, u32, u32),
    directions: Vec<Vector3<f64>>,
}

impl Chain {
    pub(super) fn new(base_from_rotator: &Pose, rotator_from_laser: &Pose) -> Self {
        Self {
            base_rotation: base_from_rotator.rotation.to_rotation_matrix().into_inner(),
            base_translation: base_from_rotator.translation.vector,
            laser_rotation: rotator_from_laser
                .rotation
                .to_rotation_matrix()
                .into_inner(),
            laser_translation: rotator_from_laser.translation.vector,
            geometry: (0, 0, 0),
            directions: Vec::new(),
        }
    }

    /// The beam directions of `line` in the rotator frame before the turn (unit vectors).
    pub(super) fn directions(&mut self, line: &LaserLine) -> &[Vector3<f64>] {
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
                    self.laser_rotation * Vector3::new(c, s, 0.0)
                })
                .collect();
            self.geometry = key;
        }
        &self.directions
    }

    /// The point of range `range` along `direction`, the rotator turned to (`cos`, `sin`), in
    /// the base frame.
    #[inline]
    pub(super) fn point(
        &self,
        direction: &Vector3<f64>,
        range: f64,
        turn: (f64, f64),
    ) -> Vector3<f64> {
        let q = direction * range + self.laser_translation;
        self.base(&q, turn)
    }

    /// A direction turned to (`cos`, `sin`), in the base frame.
    #[inline]
    pub(super) fn direction(&self, direction: &Vector3<f64>, turn: (f64, f64)) -> Vector3<f64> {
        self.base_rotation * rotate_x(direction, turn)
    }

    #[inline]
    fn base(&self, q: &Vector3<f64>, turn: (f64, f64)) -> Vector3<f64> {
        self.base_rotation * rotate_x(q, turn) + self.base_translation
    }
}

/// `Rx(angle) · v` for (`cos`, `sin`) of the angle.
#[inline]
fn rotate_x(v: &Vector3<f64>, (c, s): (f64, f64)) -> Vector3<f64> {
    Vector3::new(v.x, c * v.y - s * v.z, s * v.y + c * v.z)
}
