//! Pairwise alignment (`egomap align`): a source cloud against a target cloud.
//!
//! The target becomes surfels on the map's cell sizes (a [`SurfelGrid`], unbounded at the
//! coarsest level, centred on the target's origin), the source is registered against it with the
//! configured method, exactly as a scan against the map.

use std::time::Instant;

use nalgebra::Vector3;

use crate::map::MapConfig;
use crate::math::Pose;
use crate::registration::{
    GlobalAlignment, LineBeam, Method, Registration, RegistrationConfig, RegistrationResult,
    ScanGeometry, SurfelGrid, Termination, Verification, align_global, verify,
};

/// The outcome of one alignment.
#[derive(Clone, Debug, PartialEq)]
pub struct Alignment {
    /// `T_target_source`: `p_target = T · p_source`.
    pub target_from_source: Pose,
    /// The registration behind it.
    pub result: RegistrationResult,
    /// Seconds to build the target's surfels.
    pub target_secs: f64,
    /// Seconds to register the source (subsampling included).
    pub register_secs: f64,
}

/// The target structure of `target` points (its own frame).
pub fn target_surfels(target: &[Vector3<f64>], map: &MapConfig) -> SurfelGrid {
    ScanGeometry::of_map(map)
        .unbounded()
        .surfels(target, map.surfel_min_points)
}

/// Aligns `source` to `target` from `init` (`T_target_source`).
pub fn align(
    source: &[Vector3<f64>],
    target: &[Vector3<f64>],
    init: &Pose,
    map: &MapConfig,
    registration: &RegistrationConfig,
) -> Alignment {
    align_with_topology(source, None, target, None, init, map, registration)
}

/// [`align`] with each cloud's topology (one [`LineBeam`] per point, or `None`): topological
/// GICP registers the source's points against the target's points, each with covariances from
/// its own cloud's mesh (k nearest neighbours without one); the other methods ignore it and
/// register against the target's surfels.
pub fn align_with_topology(
    source: &[Vector3<f64>],
    source_lines: Option<&[LineBeam]>,
    target: &[Vector3<f64>],
    target_lines: Option<&[LineBeam]>,
    init: &Pose,
    map: &MapConfig,
    registration: &RegistrationConfig,
) -> Alignment {
    if registration.method == Method::TopologicalGicp {
        let registration =
            Registration::new(registration.clone(), ScanGeometry::of_map(map).unbounded());
        let t = Instant::now();
        let (target_points, _) = registration.covariant_subset(target, target_lines);
        let target_secs = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let (source_points, neighbourhoods) = registration.covariant_subset(source, source_lines);
        let result = RegistrationResult {
            neighbourhoods,
            ..registration.register_gicp_pair(&source_points, &target_points, init)
        };
        return Alignment {
            target_from_source: result.world_from_sensor,
            result,
            target_secs,
            register_secs: t.elapsed().as_secs_f64(),
        };
    }
    let t = Instant::now();
    let grid = target_surfels(target, map);
    let target_secs = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let registration =
        Registration::new(registration.clone(), ScanGeometry::of_map(map).unbounded());
    let result = registration.register(&grid, source, init);
    Alignment {
        target_from_source: result.world_from_sensor,
        result,
        target_secs,
        register_secs: t.elapsed().as_secs_f64(),
    }
}

/// Aligns `source` to `target` without a guess ([`align_global`] with `target`'s surfels, its
/// viewpoint the target's origin); `None` when no hypothesis could be formed.
pub fn align_pair_global(
    source: &[Vector3<f64>],
    target: &[Vector3<f64>],
    map: &MapConfig,
    registration: &RegistrationConfig,
) -> Option<GlobalAlignment> {
    let start = Instant::now();
    let grid = target_surfels(target, map);
    let global = registration.global.clone();
    let registration =
        Registration::new(registration.clone(), ScanGeometry::of_map(map).unbounded());
    let found = align_global(
        &registration,
        &grid,
        target,
        &Vector3::zeros(),
        source,
        &global,
    )?;
    Some(GlobalAlignment {
        secs: start.elapsed().as_secs_f64(),
        ..found
    })
}

/// [`align`] from `init`, and when that is not confident (verified below `confident` of the
/// source's points on the target's surfels, or not converged) [`align_pair_global`] too; the
/// better verified of the two. Returns the pose, its verification and whether the global
/// stage ran.
pub fn align_robust(
    source: &[Vector3<f64>],
    target: &[Vector3<f64>],
    init: &Pose,
    map: &MapConfig,
    registration: &RegistrationConfig,
    confident: f64,
) -> (Pose, Verification, bool) {
    let local = align(source, target, init, map, registration);
    let grid = target_surfels(target, map);
    let sigma = registration.sigma_cell_fraction;
    let checked = verify(&grid, source, &local.target_from_source, sigma);
    if local.result.termination == Termination::Converged && checked.inlier_fraction() >= confident
    {
        return (local.target_from_source, checked, false);
    }
    match align_pair_global(source, target, map, registration) {
        Some(g) if g.verification.inlier_fraction() > checked.inlier_fraction() => {
            (g.target_from_source, g.verification, true)
        }
        _ => (local.target_from_source, checked, true),
    }
}
