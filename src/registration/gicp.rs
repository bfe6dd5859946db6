//! Plane-to-plane Generalized-ICP (Segal, Hähnel & Thrun 2009) with per-point covariances from
//! the scan's topology ([`super::topology`]), on the house's left update.
//!
//! A source point `p` (sensor frame, covariance `C_s`) and its target `μ` (covariance `C_t`,
//! world frame) give the residual `r = T p − μ` and the cost `rᵀ Ω r` with
//! `Ω = w (C_t + R C_s Rᵀ)⁻¹`, frozen at each linearisation (as GICP does); the Jacobian of `r`
//! over the left twist is `[I, −[T p]×]` ([`se3::point_jacobian`]).
//!
//! **Scan to map**, the target is the map surfel point-to-plane associates (the surfel of the
//! point's cell, else the neighbour with the closest plane): the point of its plane nearest to
//! `T p` (GICP's nearest target point, on the surfel's plane), with the plane prior on the
//! surfel's normal as `C_t`, and the scan point's plane prior scaled to the patch it stands
//! for (see [`GicpMapObjective::new`]). Surfels rather than the map's raw points: they are the map's own, incrementally
//! maintained plane estimates over every scan that saw the cell (a raw map point would need a
//! nearest-neighbour structure rebuilt over the changing ring buffers every scan, and its
//! covariance a neighbourhood search the map's points have no topology for); the association and
//! its per-point cache are the point-to-plane method's. A Geman–McClure weight on the
//! Mahalanobis error, `k` = `kernel_cell_fraction` of the level's cell edge along an agreeing
//! normal, damps the outliers.
//!
//! **Pair-wise** (`egomap align`), the target is the nearest target point (a [`KdTree`]) within
//! `max_correspondence_m`, with its own topological (or k-NN) covariance, as small_gicp does.

use std::ops::AddAssign;

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

use super::kdtree::KdTree;
use super::point_to_plane::{CachedPlane, nearest_plane};
use super::{LinearSystem, Objective, SurfelMap, association_level};
use crate::math::{Pose, se3};

/// One frozen GICP correspondence.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GicpFactor {
    /// Source point, sensor frame.
    pub point: Vector3<f64>,
    /// Target point, world frame.
    pub target: Vector3<f64>,
    /// Weighted information `w (C_t + R C_s Rᵀ)⁻¹`, world frame.
    pub information: Matrix3<f64>,
}

impl GicpFactor {
    /// `r = T p − μ`.
    pub fn residual(&self, pose: &Pose) -> Vector3<f64> {
        (pose * nalgebra::Point3::from(self.point)).coords - self.target
    }

    /// `rᵀ Ω r`.
    pub fn error(&self, pose: &Pose) -> f64 {
        let r = self.residual(pose);
        r.dot(&(self.information * r))
    }

    /// Normal equations with `J = [I, −[T p]×]` (left update).
    pub fn linearize(&self, pose: &Pose) -> LinearSystem {
        let q = (pose * nalgebra::Point3::from(self.point)).coords;
        let r = q - self.target;
        let j = se3::point_jacobian(&q);
        let jt_omega = j.transpose() * self.information;
        LinearSystem {
            h: jt_omega * j,
            b: jt_omega * r,
            error: r.dot(&(self.information * r)),
            inliers: 1,
        }
    }
}

/// `(C_t + R C_s Rᵀ)⁻¹` of two plane priors (GICP's combined information), from the target's normal `n_target` and the
/// source's normal already rotated into the target frame, `m = R n_s`:
/// `(2 I − (1 − ε)(n nᵀ + m mᵀ))⁻¹` (no matrix products).
pub fn combined_plane_information(
    n_target: &Vector3<f64>,
    m_source: &Vector3<f64>,
    epsilon: f64,
) -> Option<Matrix3<f64>> {
    scaled_plane_information(n_target, m_source, epsilon, 1.0)
}

/// [`combined_plane_information`] with the source's plane prior scaled by `source_scale_m2`
/// (`C_s = s (I − (1 − ε) n_s n_sᵀ)`): `((1 + s) I − (1 − ε)(n nᵀ + s m mᵀ))⁻¹`.
pub fn scaled_plane_information(
    n_target: &Vector3<f64>,
    m_source: &Vector3<f64>,
    epsilon: f64,
    source_scale_m2: f64,
) -> Option<Matrix3<f64>> {
    let a = 1.0 - epsilon;
    let s = Matrix3::from_diagonal_element(1.0 + source_scale_m2)
        - a * (n_target * n_target.transpose() + source_scale_m2 * m_source * m_source.transpose());
    s.try_inverse()
}

/// The sum of [`GicpFactor::linearize`] over `factors`, with the rotation formed once.
pub fn linearize_all(factors: &[GicpFactor], pose: &Pose) -> LinearSystem {
    let rot = pose.rotation.to_rotation_matrix().into_inner();
    let t = pose.translation.vector;
    let mut h = Matrix6::zeros();
    let mut b = Vector6::zeros();
    let mut error = 0.0;
    for f in factors {
        let q = rot * f.point + t;
        let r = q - f.target;
        let omega = &f.information;
        let omega_r = omega * r;
        // J = [I, −[q]×]: Jᵀ Ω J = [Ω, −Ω[q]×; [q]×Ω, −[q]×Ω[q]×], Jᵀ Ω r = [Ω r; q × Ω r].
        let qx = se3::skew(&q);
        let omega_qx = omega * qx;
        let tr = -omega_qx;
        let rr = -(qx * omega_qx);
        h.fixed_view_mut::<3, 3>(0, 0).add_assign(omega);
        h.fixed_view_mut::<3, 3>(0, 3).add_assign(&tr);
        h.fixed_view_mut::<3, 3>(3, 3).add_assign(&rr);
        b.fixed_rows_mut::<3>(0).add_assign(&omega_r);
        b.fixed_rows_mut::<3>(3).add_assign(&q.cross(&omega_r));
        error += r.dot(&omega_r);
    }
    let upper = h.fixed_view::<3, 3>(0, 3).into_owned();
    h.fixed_view_mut::<3, 3>(3, 0).copy_from(&upper.transpose());
    LinearSystem {
        h,
        b,
        error,
        inliers: factors.len(),
    }
}

/// The sum of [`GicpFactor::error`] over `factors` (the rotation formed once).
pub fn error_all(factors: &[GicpFactor], pose: &Pose) -> f64 {
    let rot = pose.rotation.to_rotation_matrix().into_inner();
    let t = pose.translation.vector;
    factors
        .iter()
        .map(|f| {
            let r = rot * f.point + t - f.target;
            r.dot(&(f.information * r))
        })
        .sum()
}

/// Points with the normals of their plane-prior covariances (`I − (1 − ε) n nᵀ`, see
/// [`super::topology::plane_covariance`]), their own frame; points without one are left out.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CovariantPoints {
    /// Points.
    pub points: Vec<Vector3<f64>>,
    /// Their unit normals.
    pub normals: Vec<Vector3<f64>>,
}

impl CovariantPoints {
    /// The points of `points` that have a normal in `normals` (same length).
    pub fn new(
        points: impl IntoIterator<Item = Vector3<f64>>,
        normals: &[Option<Vector3<f64>>],
    ) -> Self {
        let mut out = Self::default();
        for (p, n) in points.into_iter().zip(normals) {
            if let Some(n) = n {
                out.points.push(p);
                out.normals.push(*n);
            }
        }
        out
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// `true` without points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

/// GICP of covariant scan points against the surfels of a map.
pub struct GicpMapObjective<'a, M: SurfelMap + ?Sized> {
    map: &'a M,
    source: &'a CovariantPoints,
    kernel_cell_fraction: f64,
    epsilon: f64,
    source_scale_m2: f64,
    factors: Vec<GicpFactor>,
    cache: Vec<Option<CachedPlane>>,
}

impl<'a, M: SurfelMap + ?Sized> GicpMapObjective<'a, M> {
    /// The objective of `source` against `map`'s surfels with the plane prior `epsilon`; the
    /// robust kernel is `kernel_cell_fraction` of the association level's cell edge.
    ///
    /// `source_scale_m2` scales the scan points' plane priors: the in-plane variance of a point
    /// (m²), i.e. the squared edge of the patch it stands for (the registration subset's voxel).
    /// The target is already the nearest point of the surfel's plane, so the in-plane part of
    /// `C_s` only says how far the point's plane, tilted by the angle θ between the two normals,
    /// may lie off the surfel's plane: `s sin²θ` along the surfel normal. Segal's unit scale
    /// (1 m²) made a 5° disagreement cost a point 4.8× its weight, and with 9° between the
    /// lines the mesh normals disagree most at the edges that hold a corridor's or a doorway's
    /// direction: the mixed flight slid 10 cm along its path in one scan (README, "Measured
    /// figures").
    pub fn new(
        map: &'a M,
        source: &'a CovariantPoints,
        kernel_cell_fraction: f64,
        epsilon: f64,
        source_scale_m2: f64,
    ) -> Self {
        Self {
            map,
            source,
            kernel_cell_fraction,
            epsilon,
            source_scale_m2,
            factors: Vec::new(),
            cache: vec![None; source.len()],
        }
    }

    /// Points associated at the last linearisation.
    pub fn matched(&self) -> usize {
        self.factors.len()
    }

    fn associate(&mut self, i: usize, rot: &Matrix3<f64>, t: &Vector3<f64>) -> Option<GicpFactor> {
        let p = self.source.points[i];
        let q = rot * p + t;
        let (level, key) = association_level(self.map, 0, &q)?;
        let plane = match self.cache[i] {
            Some(c) if c.level == level && c.key == key => c.plane,
            _ => {
                let plane = nearest_plane(self.map, level, key, &q, t);
                self.cache[i] = Some(CachedPlane { level, key, plane });
                plane
            }
        };
        let (mean, normal) = plane?;
        // The nearest point of the surfel's plane is the correspondence (GICP's nearest target
        // point on a continuous surface); the surfel mean itself would pull in the plane.
        let target = q - normal * normal.dot(&(q - mean));
        let omega = scaled_plane_information(
            &normal,
            &(rot * self.source.normals[i]),
            self.epsilon,
            self.source_scale_m2,
        )?;
        let r = q - target;
        let e = r.dot(&(omega * r));
        let k = self.kernel_cell_fraction * self.map.cell_size(level);
        // The Mahalanobis error of an offset k along agreeing normals: k² / ((1 + s) ε).
        let kappa = k * k / ((1.0 + self.source_scale_m2) * self.epsilon);
        let w = (kappa / (kappa + e)).powi(2);
        Some(GicpFactor {
            point: p,
            target,
            information: w * omega,
        })
    }
}

impl<M: SurfelMap + ?Sized> Objective for GicpMapObjective<'_, M> {
    fn linearize(&mut self, pose: &Pose) -> LinearSystem {
        let rot = pose.rotation.to_rotation_matrix().into_inner();
        let t = pose.translation.vector;
        self.factors.clear();
        for i in 0..self.source.len() {
            if let Some(f) = self.associate(i, &rot, &t) {
                self.factors.push(f);
            }
        }
        linearize_all(&self.factors, pose)
    }

    fn error(&self, pose: &Pose) -> f64 {
        error_all(&self.factors, pose)
    }
}

/// GICP of covariant source points against covariant target points (pair-wise).
pub struct GicpCloudObjective<'a> {
    target: &'a CovariantPoints,
    tree: &'a KdTree<'a>,
    source: &'a CovariantPoints,
    max_dist_sq: f64,
    epsilon: f64,
    factors: Vec<GicpFactor>,
}

impl<'a> GicpCloudObjective<'a> {
    /// `source` against `target` (whose points `tree` indexes), correspondences within
    /// `max_correspondence_m`, plane priors `epsilon`.
    pub fn new(
        source: &'a CovariantPoints,
        target: &'a CovariantPoints,
        tree: &'a KdTree<'a>,
        max_correspondence_m: f64,
        epsilon: f64,
    ) -> Self {
        Self {
            target,
            tree,
            source,
            max_dist_sq: max_correspondence_m * max_correspondence_m,
            epsilon,
            factors: Vec::new(),
        }
    }

    /// Points associated at the last linearisation.
    pub fn matched(&self) -> usize {
        self.factors.len()
    }
}

impl Objective for GicpCloudObjective<'_> {
    fn linearize(&mut self, pose: &Pose) -> LinearSystem {
        let rot = pose.rotation.to_rotation_matrix().into_inner();
        let t = pose.translation.vector;
        self.factors.clear();
        for (p, n) in self.source.points.iter().zip(&self.source.normals) {
            let q = rot * p + t;
            let Some((j, _)) = self.tree.nearest(&q, self.max_dist_sq) else {
                continue;
            };
            let m = rot * n;
            if let Some(omega) =
                combined_plane_information(&self.target.normals[j], &m, self.epsilon)
            {
                self.factors.push(GicpFactor {
                    point: *p,
                    target: self.target.points[j],
                    information: omega,
                });
            }
        }
        linearize_all(&self.factors, pose)
    }

    fn error(&self, pose: &Pose) -> f64 {
        error_all(&self.factors, pose)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Twist;
    use crate::registration::topology::plane_covariance;

    /// `(C_t + R C_s Rᵀ)⁻¹` for the source covariance `c_source` in the sensor frame.
    fn combined_information(
        c_target: &Matrix3<f64>,
        c_source: &Matrix3<f64>,
        rotation: &Matrix3<f64>,
    ) -> Option<Matrix3<f64>> {
        (c_target + rotation * c_source * rotation.transpose()).try_inverse()
    }

    fn factor(x: f64) -> GicpFactor {
        let n_t = Vector3::new(x.cos(), 0.5, x.sin()).normalize();
        let n_s = Vector3::new(0.2, x.cos(), 1.0).normalize();
        let rot = se3::exp(&Twist::new(0.0, 0.0, 0.0, 0.2, -0.1, 0.3))
            .rotation
            .to_rotation_matrix()
            .into_inner();
        let omega = combined_information(
            &plane_covariance(&n_t, 1e-3),
            &plane_covariance(&n_s, 1e-3),
            &rot,
        )
        .unwrap();
        GicpFactor {
            point: Vector3::new(x.sin() * 3.0, x.cos() * 2.0, 0.1 * x),
            target: Vector3::new(0.2 * x, -0.1, x.cos()),
            information: (0.5 + 0.01 * x) * omega,
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let f = factor(0.7);
        let pose = se3::exp(&Twist::new(0.1, 0.4, -0.3, -0.3, 0.2, 0.5));
        let q = (pose * nalgebra::Point3::from(f.point)).coords;
        let j = se3::point_jacobian(&q);
        let h = 1e-6;
        for k in 0..6 {
            let mut d = Twist::zeros();
            d[k] = h;
            let numeric = (f.residual(&se3::left_update(&d, &pose))
                - f.residual(&se3::left_update(&(-d), &pose)))
                / (2.0 * h);
            assert!((numeric - j.column(k)).norm() < 1e-7, "column {k}");
            // The gradient of the error is 2 b.
            let numeric_error = (f.error(&se3::left_update(&d, &pose))
                - f.error(&se3::left_update(&(-d), &pose)))
                / (2.0 * h);
            let sys = f.linearize(&pose);
            let tol = 1e-5 * (1.0 + sys.b[k].abs());
            assert!((numeric_error - 2.0 * sys.b[k]).abs() < tol, "gradient {k}");
        }
    }

    #[test]
    fn plane_information_equals_the_general_form() {
        let rot = se3::exp(&Twist::new(0.0, 0.0, 0.0, 0.4, -0.2, 0.9))
            .rotation
            .to_rotation_matrix()
            .into_inner();
        let n_t = Vector3::new(0.3, -0.5, 0.8).normalize();
        let n_s = Vector3::new(-0.6, 0.1, 0.7).normalize();
        let general = combined_information(
            &plane_covariance(&n_t, 1e-3),
            &plane_covariance(&n_s, 1e-3),
            &rot,
        )
        .unwrap();
        let normal_form = combined_plane_information(&n_t, &(rot * n_s), 1e-3).unwrap();
        assert!((general - normal_form).norm() < 1e-9 * general.norm());
        for scale in [1e-4, 0.01, 1.0, 3.0] {
            let general = combined_information(
                &plane_covariance(&n_t, 1e-3),
                &(scale * plane_covariance(&n_s, 1e-3)),
                &rot,
            )
            .unwrap();
            let normal_form = scaled_plane_information(&n_t, &(rot * n_s), 1e-3, scale).unwrap();
            assert!(
                (general - normal_form).norm() < 1e-9 * general.norm(),
                "scale {scale}"
            );
        }
    }

    #[test]
    fn batch_equals_the_sum_of_the_factors() {
        let pose = se3::exp(&Twist::new(0.1, 0.4, -0.3, -0.3, 0.2, 0.5));
        let factors: Vec<GicpFactor> = (0..50).map(|i| factor(f64::from(i))).collect();
        let each = factors
            .iter()
            .fold(LinearSystem::default(), |acc, f| acc + f.linearize(&pose));
        let batch = linearize_all(&factors, &pose);
        assert!((batch.h - each.h).norm() < 1e-9 * each.h.norm());
        assert!((batch.b - each.b).norm() < 1e-9 * (1.0 + each.b.norm()));
        assert!((batch.error - each.error).abs() < 1e-9 * (1.0 + each.error));
        let summed: f64 = factors.iter().map(|f| f.error(&pose)).sum();
        assert!((error_all(&factors, &pose) - summed).abs() < 1e-9 * (1.0 + summed));
    }
}
