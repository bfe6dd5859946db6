//! Verification of a registration: do the scan's points, at the final pose, lie on the map's
//! surfels?
//!
//! A wrong minimum still "converges" (the optimiser stops where the error no longer falls), and
//! the mixture's own numbers (matched surfels, weighted residual) are the ones it optimised, so
//! they look fine there too. The check here is independent of both stages: each verified point
//! `q = T p` is compared with the plane of the map surfel of its own cell (else the neighbour
//! whose plane is closest, means within one cell, as point-to-plane associates) at the finest
//! level whose neighbourhood holds it. Its distance is normalised by that surfel's own spread
//! along its normal plus the association noise `σ` of the level,
//! `z = |nᵀ(q − μ)| / sqrt(nᵀΣn + σ²)`; a point with `z ≤ INLIER_Z` is an inlier.

use nalgebra::Vector3;

use super::{SurfelMap, association_level, for_each_neighbour};
use crate::math::Pose;
use crate::surfel::Surfel;

/// A point is an inlier when its normalised plane distance is at most this (two standard
/// deviations of the surfel's spread and the association noise).
pub const INLIER_Z: f64 = 2.0;

/// At most this many points are verified (an even stride over the input): the fraction is
/// known to about 1 % from a few thousand points and costs a fraction of one registration.
pub const MAX_VERIFY_POINTS: usize = 4000;

/// What verification found at one pose.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Verification {
    /// Points verified.
    pub points: usize,
    /// Points with a map surfel within one cell in their neighbourhood.
    pub overlapping: usize,
    /// Overlapping points within [`INLIER_Z`] of that surfel's plane.
    pub inliers: usize,
    /// Points without a surfel whose ray from the sensor passes an occupied map cell well
    /// before them: the scan sees through the map's walls. [`verify`] leaves it 0 (a surfel map
    /// has no free space); the local mapper counts it (`pipeline.max_seen_through_fraction`).
    pub seen_through: usize,
}

impl Verification {
    /// Overlapping points over all points verified (0 for none).
    pub fn overlap_fraction(&self) -> f64 {
        fraction(self.overlapping, self.points)
    }

    /// Inliers over all points verified (0 for none): the score a wrong minimum fails.
    pub fn inlier_fraction(&self) -> f64 {
        fraction(self.inliers, self.points)
    }

    /// Seen-through points over all points verified (0 for none).
    pub fn seen_through_fraction(&self) -> f64 {
        fraction(self.seen_through, self.points)
    }
}

fn fraction(part: usize, whole: usize) -> f64 {
    if whole == 0 {
        0.0
    } else {
        part as f64 / whole as f64
    }
}

/// Verifies `points_in_sensor` at `world_from_sensor` against `map`; `sigma_cell_fraction` is
/// the association noise as a fraction of the level's cell edge (registration's own).
pub fn verify<M: SurfelMap + ?Sized>(
    map: &M,
    points_in_sensor: &[Vector3<f64>],
    world_from_sensor: &Pose,
    sigma_cell_fraction: f64,
) -> Verification {
    verify_with(
        map,
        points_in_sensor,
        world_from_sensor,
        sigma_cell_fraction,
        |_| {},
    )
}

/// [`verify`], handing each sampled point (world frame) that no visible surfel explains to
/// `unexplained`: what a further check of the same pose looks at without searching the
/// surfels again.
pub fn verify_with<M: SurfelMap + ?Sized>(
    map: &M,
    points_in_sensor: &[Vector3<f64>],
    world_from_sensor: &Pose,
    sigma_cell_fraction: f64,
    mut unexplained: impl FnMut(Vector3<f64>),
) -> Verification {
    let stride = points_in_sensor.len().div_ceil(MAX_VERIFY_POINTS).max(1);
    let viewpoint = world_from_sensor.translation.vector;
    let mut v = Verification::default();
    for p in points_in_sensor.iter().step_by(stride) {
        v.points += 1;
        let q = (world_from_sensor * nalgebra::Point3::from(*p)).coords;
        let Some(z) = normalised_distance(map, &q, &viewpoint, sigma_cell_fraction) else {
            unexplained(q);
            continue;
        };
        v.overlapping += 1;
        if z <= INLIER_Z {
            v.inliers += 1;
        }
    }
    v
}

/// The normalised plane distance of `q` (world frame, seen from `viewpoint`) to its map surfel,
/// `None` when no surfel visible from there ([`Surfel::visible_from`]) lies within one cell of
/// it.
pub fn normalised_distance<M: SurfelMap + ?Sized>(
    map: &M,
    q: &Vector3<f64>,
    viewpoint: &Vector3<f64>,
    sigma_cell_fraction: f64,
) -> Option<f64> {
    let (level, key) = association_level(map, 0, q)?;
    let size = map.cell_size(level);
    let sigma_sq = (sigma_cell_fraction * size).powi(2);
    let z_of = |s: &Surfel| {
        let d = q - s.mean;
        (d.norm_squared() < size * size && s.visible_from(viewpoint)).then(|| {
            let spread = s.normal.dot(&(s.covariance * s.normal)).max(0.0);
            s.normal.dot(&d).abs() / (spread + sigma_sq).sqrt()
        })
    };
    if let Some(z) = map.surfel(level, key).and_then(z_of) {
        return Some(z);
    }
    let mut best: Option<f64> = None;
    for_each_neighbour(map, level, key, |s| {
        if let Some(z) = z_of(s)
            && best.is_none_or(|b| z < b)
        {
            best = Some(z);
        }
    });
    best
}
