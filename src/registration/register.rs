//! One registration: a scan (points in the sensor frame) against a [`SurfelMap`] from a guess.

use nalgebra::{Matrix6, Vector3};
use serde::Serialize;

use super::gicp::{CovariantPoints, GicpCloudObjective, GicpMapObjective};
use super::kdtree::KdTree;
use super::surfel_grid::voxel_representatives;
use super::topology::{LineBeam, Neighbourhoods, point_covariances};
use super::{
    GmmObjective, Information, LmSettings, Method, Objective, PointToPlaneObjective,
    RegistrationConfig, Remap, ScanSurfel, SurfelGrid, SurfelMap, information_of, linearize_all,
    optimize,
};
use crate::map::MapConfig;
use crate::math::Pose;

/// Why registration stopped. Every outcome is a value; only some are usable poses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Termination {
    /// The step fell below the thresholds.
    Converged,
    /// The iteration budget ran out (the pose is still the best found).
    MaxIterations,
    /// The geometry leaves a direction unconstrained; see the covariance.
    Degenerate,
    /// The map holds nothing to register against.
    EmptyMap,
    /// The scan has too few surfels (or points) to register.
    TooFewPoints,
    /// Too few scan candidates found a counterpart in the map (far from the map, or diverged).
    NoOverlap,
}

impl Termination {
    /// `true` for outcomes whose pose may be used and inserted (converged, out of iterations,
    /// degenerate: the unconstrained direction stays at the prediction).
    pub fn is_usable(self) -> bool {
        matches!(
            self,
            Self::Converged | Self::MaxIterations | Self::Degenerate
        )
    }

    /// Lower-case name, as in JSON.
    pub fn name(self) -> &'static str {
        match self {
            Self::Converged => "converged",
            Self::MaxIterations => "max-iterations",
            Self::Degenerate => "degenerate",
            Self::EmptyMap => "empty-map",
            Self::TooFewPoints => "too-few-points",
            Self::NoOverlap => "no-overlap",
        }
    }
}

/// The outcome of one registration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RegistrationResult {
    /// The estimate (the guess when registration could not run).
    pub world_from_sensor: Pose,
    /// Pose covariance over the left twist `(ρ, φ)`: the inverse Hessian at the estimate.
    pub covariance: Matrix6<f64>,
    /// Linearisations used.
    pub iterations: usize,
    /// Why it stopped.
    pub termination: Termination,
    /// Candidates with a counterpart in the map.
    pub inliers: usize,
    /// Candidates offered to registration: scan surfels (mixture) or points (point-to-plane).
    pub candidates: usize,
    /// Weighted squared error per associated pair at the last linearisation.
    pub residual: f64,
    /// Smallest / largest eigenvalue of the lever-scaled information (observability).
    pub condition: f64,
    /// Where per-point covariances came from (topological GICP: the scan's topology, or the
    /// k-NN fallback when it had none).
    pub neighbourhoods: Neighbourhoods,
}

/// The scan side of the map geometry: cell edges and the range each level is used up to.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanGeometry {
    /// Cell edge per level (m), finest first.
    pub cell_sizes: Vec<f64>,
    /// A scan point at range `r` forms surfels on every level with `r < radii[level]`.
    pub radii: Vec<f64>,
}

impl ScanGeometry {
    /// The map's levels; a level takes points up to three cells inside its half extent, so the
    /// 3×3×3 neighbourhood stays inside while the map centre lags the sensor by its shift step.
    pub fn of_map(config: &MapConfig) -> Self {
        let half_cells = config.cells_per_axis as f64 / 2.0;
        let cell_sizes: Vec<f64> = (0..config.levels)
            .map(|l| config.finest_cell_m * f64::from(1u32 << l))
            .collect();
        let radii = cell_sizes
            .iter()
            .map(|s| (half_cells - 3.0).max(1.0) * s)
            .collect();
        Self { cell_sizes, radii }
    }

    /// The same levels with the coarsest unbounded (for a target cloud that is not a map).
    pub fn unbounded(mut self) -> Self {
        if let Some(last) = self.radii.last_mut() {
            *last = f64::INFINITY;
        }
        self
    }

    /// The multi-resolution surfels of `points` (sensor frame).
    pub fn surfels(&self, points: &[Vector3<f64>], min_points: u32) -> SurfelGrid {
        let grid = SurfelGrid::new(self.cell_sizes.clone(), self.radii.clone());
        Self::fill(grid, points, min_points)
    }

    /// Only the surfels flagged [`ScanSurfel::finest`] of `points` (see
    /// [`SurfelGrid::finest_only`]).
    pub fn finest_surfels(&self, points: &[Vector3<f64>], min_points: u32) -> SurfelGrid {
        let grid = SurfelGrid::new(self.cell_sizes.clone(), self.radii.clone()).finest_only();
        Self::fill(grid, points, min_points)
    }

    fn fill(mut grid: SurfelGrid, points: &[Vector3<f64>], min_points: u32) -> SurfelGrid {
        points.iter().for_each(|p| grid.insert(p));
        grid.finish(min_points);
        grid
    }
}

/// A scan prepared for registration attempts ([`Registration::prepare`]).
#[derive(Clone, Debug)]
pub struct PreparedScan<'p> {
    points: &'p [Vector3<f64>],
    lines: Option<&'p [LineBeam]>,
    gicp: Option<(CovariantPoints, Neighbourhoods)>,
}

/// A configured registration method on one scan geometry.
#[derive(Clone, Debug)]
pub struct Registration {
    config: RegistrationConfig,
    geometry: ScanGeometry,
}

impl Registration {
    /// Registration with `config` on `geometry`.
    pub fn new(config: RegistrationConfig, geometry: ScanGeometry) -> Self {
        Self { config, geometry }
    }

    /// The settings.
    pub fn config(&self) -> &RegistrationConfig {
        &self.config
    }

    /// The scan geometry.
    pub fn geometry(&self) -> &ScanGeometry {
        &self.geometry
    }

    /// Registers `points_in_sensor` against `map` starting from `guess` (`world_from_sensor`).
    pub fn register<M: SurfelMap + ?Sized>(
        &self,
        map: &M,
        points_in_sensor: &[Vector3<f64>],
        guess: &Pose,
    ) -> RegistrationResult {
        self.register_staged(map, points_in_sensor, guess).1
    }

    /// [`Registration::register`], with the mixture stage's pose when point-to-plane refined it
    /// (the two stages' agreement is one sign of a right minimum).
    pub fn register_staged<M: SurfelMap + ?Sized>(
        &self,
        map: &M,
        points_in_sensor: &[Vector3<f64>],
        guess: &Pose,
    ) -> (Option<Pose>, RegistrationResult) {
        self.register_scan_staged(map, points_in_sensor, None, guess)
    }

    /// [`Registration::register_staged`] with the points' topology (`lines`, one per point):
    /// topological GICP builds its covariances from it (without it, or when every point is at
    /// ring 0, beam 0: k nearest neighbours); the other methods ignore it.
    pub fn register_scan_staged<M: SurfelMap + ?Sized>(
        &self,
        map: &M,
        points_in_sensor: &[Vector3<f64>],
        lines: Option<&[LineBeam]>,
        guess: &Pose,
    ) -> (Option<Pose>, RegistrationResult) {
        let result = match self.config.method {
            Method::SurfelGmm => {
                let (geometry, min_points) = (&self.geometry, self.config.min_surfel_points);
                let grid = if self.config.coarse_to_fine {
                    geometry.surfels(points_in_sensor, min_points)
                } else {
                    geometry.finest_surfels(points_in_sensor, min_points)
                };
                let coarse = self.register_surfels(map, &grid.scan_surfels(), guess);
                if !self.config.refine_with_points || !coarse.termination.is_usable() {
                    return (None, coarse);
                }
                let mut fine = self.register_points(
                    map,
                    &self.point_subset(points_in_sensor),
                    &coarse.world_from_sensor,
                );
                fine.iterations += coarse.iterations;
                return (Some(coarse.world_from_sensor), fine);
            }
            Method::PointToPlane => {
                self.register_points(map, &self.point_subset(points_in_sensor), guess)
            }
            Method::TopologicalGicp => {
                let prepared = self.prepare(points_in_sensor, lines);
                return self.register_prepared(map, &prepared, guess);
            }
        };
        (None, result)
    }

    /// `points_in_sensor` (with their topology) prepared once for several attempts: topological
    /// GICP's covariant subset is computed here, not again per attempt; the other methods keep
    /// the points.
    pub fn prepare<'p>(
        &self,
        points_in_sensor: &'p [Vector3<f64>],
        lines: Option<&'p [LineBeam]>,
    ) -> PreparedScan<'p> {
        PreparedScan {
            points: points_in_sensor,
            lines,
            gicp: (self.config.method == Method::TopologicalGicp)
                .then(|| self.covariant_subset(points_in_sensor, lines)),
        }
    }

    /// [`Registration::register_scan_staged`] of a prepared scan.
    pub fn register_prepared<M: SurfelMap + ?Sized>(
        &self,
        map: &M,
        scan: &PreparedScan<'_>,
        guess: &Pose,
    ) -> (Option<Pose>, RegistrationResult) {
        match (&scan.gicp, self.config.method) {
            (Some((source, neighbourhoods)), Method::TopologicalGicp) => {
                let result = RegistrationResult {
                    neighbourhoods: *neighbourhoods,
                    ..self.register_gicp(map, source, guess)
                };
                (None, result)
            }
            (_, Method::TopologicalGicp) => {
                let prepared = self.prepare(scan.points, scan.lines);
                self.register_prepared(map, &prepared, guess)
            }
            _ => self.register_scan_staged(map, scan.points, scan.lines, guess),
        }
    }

    /// The subset point-to-plane would see, with topological (or k-NN) covariances; points
    /// without a surface are left out.
    pub fn covariant_subset(
        &self,
        points: &[Vector3<f64>],
        lines: Option<&[LineBeam]>,
    ) -> (CovariantPoints, Neighbourhoods) {
        let selected = self.point_subset_indices(points);
        let found = point_covariances(points, lines, &selected, &self.config.gicp);
        let source = CovariantPoints::new(selected.iter().map(|&i| points[i]), &found.normals);
        (source, found.source)
    }

    /// GICP of covariant points (sensor frame) against the map's surfels.
    pub fn register_gicp<M: SurfelMap + ?Sized>(
        &self,
        map: &M,
        source: &CovariantPoints,
        guess: &Pose,
    ) -> RegistrationResult {
        if let Some(early) = self.precheck(map, source.len(), guess) {
            return early;
        }
        let c = &self.config;
        // A point of the subset stands for its voxel (all points: GICP's unit scale, 1 m²).
        let source_scale_m2 = c.point_voxel_m.map_or(1.0, |v| v * v);
        let mut objective = GicpMapObjective::new(
            map,
            source,
            c.sigma_cell_fraction,
            c.gicp.epsilon,
            source_scale_m2,
        );
        let lever = rms_norm(source.points.iter().copied());
        self.solve(
            &mut objective,
            guess,
            lever,
            source.len(),
            GicpMapObjective::matched,
        )
    }

    /// Pair-wise GICP of covariant `source` points against covariant `target` points (their
    /// own frames), from `guess` (`target_from_source`).
    pub fn register_gicp_pair(
        &self,
        source: &CovariantPoints,
        target: &CovariantPoints,
        guess: &Pose,
    ) -> RegistrationResult {
        let c = &self.config;
        if target.is_empty() {
            return self.failure(guess, Termination::EmptyMap, source.len());
        }
        if source.len() < c.min_scan_candidates {
            return self.failure(guess, Termination::TooFewPoints, source.len());
        }
        let tree = KdTree::new(&target.points);
        let mut objective = GicpCloudObjective::new(
            source,
            target,
            &tree,
            c.gicp.max_correspondence_m,
            c.gicp.epsilon,
        );
        let lever = rms_norm(source.points.iter().copied());
        self.solve(
            &mut objective,
            guess,
            lever,
            source.len(),
            GicpCloudObjective::matched,
        )
    }

    /// The points point-to-plane sees: one per `point_voxel_m` voxel (or all), thinned to an
    /// even stride when more than `max_refine_points` remain.
    fn point_subset<'p>(&self, points: &'p [Vector3<f64>]) -> std::borrow::Cow<'p, [Vector3<f64>]> {
        if self.config.point_voxel_m.is_none() && points.len() <= self.config.max_refine_points {
            return std::borrow::Cow::Borrowed(points);
        }
        let indices = self.point_subset_indices(points);
        std::borrow::Cow::Owned(indices.iter().map(|&i| points[i]).collect())
    }

    /// The indices of [`Registration::point_subset`]'s points, in input order.
    pub fn point_subset_indices(&self, points: &[Vector3<f64>]) -> Vec<usize> {
        let subset = match self.config.point_voxel_m {
            Some(voxel) => voxel_representatives(points, voxel),
            None => (0..points.len()).collect(),
        };
        let budget = self.config.max_refine_points;
        if subset.len() <= budget {
            return subset;
        }
        let stride = subset.len() as f64 / budget as f64;
        (0..budget)
            .map(|k| subset[((k as f64 * stride) as usize).min(subset.len() - 1)])
            .collect()
    }

    /// The GMM on precomputed scan surfels (sensor frame), coarse to fine.
    pub fn register_surfels<M: SurfelMap + ?Sized>(
        &self,
        map: &M,
        scan: &[ScanSurfel],
        guess: &Pose,
    ) -> RegistrationResult {
        if let Some(early) = self.precheck(map, scan.len(), guess) {
            return early;
        }
        let c = &self.config;
        let coarsest = map.num_levels().saturating_sub(1);
        let stages: &[usize] = if c.coarse_to_fine && coarsest > 0 {
            &[coarsest, 0]
        } else {
            &[0]
        };
        let (mut pose, mut used) = (*guess, 0);
        let mut result = None;
        for &from_level in stages {
            let subset: Vec<ScanSurfel> = scan
                .iter()
                .filter(|s| {
                    if from_level > 0 {
                        s.level >= from_level
                    } else {
                        s.finest
                    }
                })
                .copied()
                .collect();
            if subset.len() < c.min_scan_candidates && from_level > 0 {
                continue;
            }
            let mut objective =
                GmmObjective::new(map, &subset, c.sigma_cell_fraction, c.outlier_prior);
            let budget = (c.max_iterations - used).max(1);
            let lever = rms_norm(subset.iter().map(|s| s.surfel.mean));
            let out = optimize(&mut objective, &pose, &self.settings(budget, lever));
            (pose, used) = (out.pose, used + out.iterations);
            let info: Matrix6<f64> = linearize_all(objective.pairs(), &pose).h;
            result = Some((
                out,
                objective.matched,
                subset.len(),
                information_of(&info, lever),
            ));
        }
        let Some((out, matched, candidates, info)) = result else {
            return self.failure(guess, Termination::TooFewPoints, scan.len());
        };
        self.finish(
            pose,
            used,
            out.converged,
            out.last.error,
            out.last.inliers,
            matched,
            candidates,
            &info,
        )
    }

    /// Point-to-plane ICP of `points` (sensor frame).
    fn register_points<M: SurfelMap + ?Sized>(
        &self,
        map: &M,
        points: &[Vector3<f64>],
        guess: &Pose,
    ) -> RegistrationResult {
        if let Some(early) = self.precheck(map, points.len(), guess) {
            return early;
        }
        let c = &self.config;
        let mut objective = PointToPlaneObjective::new(map, points, c.sigma_cell_fraction);
        let lever = rms_norm(points.iter().copied());
        self.solve(
            &mut objective,
            guess,
            lever,
            points.len(),
            PointToPlaneObjective::matched,
        )
    }

    /// The optimiser's settings for `max_iterations` on candidates of RMS range `lever_m`.
    fn settings(&self, max_iterations: usize, lever_m: f64) -> LmSettings {
        let c = &self.config;
        LmSettings {
            max_iterations,
            converged_translation_m: c.converged_translation_m,
            converged_rotation_rad: c.converged_rotation_rad,
            remap: c.hold_unconstrained.then_some(Remap {
                ratio: c.degeneracy_ratio,
                lever_m,
            }),
        }
    }

    fn precheck<M: SurfelMap + ?Sized>(
        &self,
        map: &M,
        candidates: usize,
        guess: &Pose,
    ) -> Option<RegistrationResult> {
        if map.is_empty() {
            return Some(self.failure(guess, Termination::EmptyMap, candidates));
        }
        (candidates < self.config.min_scan_candidates)
            .then(|| self.failure(guess, Termination::TooFewPoints, candidates))
    }

    fn failure(
        &self,
        guess: &Pose,
        termination: Termination,
        candidates: usize,
    ) -> RegistrationResult {
        RegistrationResult {
            world_from_sensor: *guess,
            covariance: Matrix6::from_diagonal_element(f64::INFINITY),
            iterations: 0,
            termination,
            inliers: 0,
            candidates,
            residual: f64::NAN,
            condition: 0.0,
            neighbourhoods: Neighbourhoods::NotUsed,
        }
    }
    /// Runs LM on `objective` from `guess` and the result at its end: the final linearisation
    /// gives the error, inliers and information (`lever`: the points' RMS norm), `matched` the
    /// points that found a target, of `points`.
    fn solve<O: Objective>(
        &self,
        objective: &mut O,
        guess: &Pose,
        lever: f64,
        points: usize,
        matched: impl FnOnce(&O) -> usize,
    ) -> RegistrationResult {
        let settings = self.settings(self.config.max_iterations, lever);
        let out = optimize(objective, guess, &settings);
        let sys = objective.linearize(&out.pose);
        let info = information_of(&sys.h, lever);
        self.finish(
            out.pose,
            out.iterations,
            out.converged,
            sys.error,
            sys.inliers,
            matched(objective),
            points,
            &info,
        )
    }

    #[allow(clippy::too_many_arguments)]
    fn finish(
        &self,
        pose: Pose,
        iterations: usize,
        converged: bool,
        error: f64,
        pairs: usize,
        matched: usize,
        candidates: usize,
        info: &Information,
    ) -> RegistrationResult {
        let termination = if (matched as f64) < self.config.min_overlap_fraction * candidates as f64
        {
            Termination::NoOverlap
        } else if info.condition < self.config.degeneracy_ratio {
            Termination::Degenerate
        } else if converged {
            Termination::Converged
        } else {
            Termination::MaxIterations
        };
        RegistrationResult {
            world_from_sensor: pose,
            covariance: info.covariance,
            iterations,
            termination,
            inliers: matched,
            candidates,
            residual: if pairs > 0 {
                error / pairs as f64
            } else {
                f64::NAN
            },
            condition: info.condition,
            neighbourhoods: Neighbourhoods::NotUsed,
        }
    }
}

/// `sqrt(mean |v|²)`.
fn rms_norm(vs: impl Iterator<Item = Vector3<f64>>) -> f64 {
    let (sum, n) = vs.fold((0.0, 0usize), |(s, n), v| (s + v.norm_squared(), n + 1));
    if n == 0 { 0.0 } else { (sum / n as f64).sqrt() }
}
