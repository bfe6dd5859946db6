//! Keyframe-to-keyframe registration with the scan-to-map surfel metric, and the checks a loop
//! closure must pass before it enters the graph.

use std::time::Instant;

use nalgebra::Matrix6;

use super::Keyframe;
use crate::map::MapConfig;
use crate::math::{Pose, se3};
use crate::registration::global::align_global;
use crate::registration::{
    Registration, RegistrationConfig, RegistrationResult, ScanGeometry, SurfelGrid, Termination,
    Verification, target_surfels, verify,
};

/// One keyframe registered against another.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KeyframeMatch {
    /// `target_from_source`.
    pub target_from_source: Pose,
    /// Its covariance over the left twist (registration's inverse Hessian).
    pub covariance: Matrix6<f64>,
    /// How registration ended.
    pub termination: Termination,
    /// The source's points at the result against the target's surfels.
    pub verification: Verification,
    /// Wall-clock time of surfels, registration and verification (s).
    pub secs: f64,
}

impl KeyframeMatch {
    /// The match of a registration `result` verified as `verification`, timed from `start`.
    fn of(result: &RegistrationResult, verification: Verification, start: Instant) -> Self {
        Self {
            target_from_source: result.world_from_sensor,
            covariance: result.covariance,
            termination: result.termination,
            verification,
            secs: start.elapsed().as_secs_f64(),
        }
    }
}

/// Why a loop candidate was refused.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum LoopRejection {
    /// One of the keyframes holds no points (dropped for memory).
    #[error("a keyframe holds no points")]
    NoPoints,
    /// Registration did not converge to a usable pose.
    #[error("registration ended {}", .0.name())]
    Registration(Termination),
    /// Too few of the source's points lie on the target's surfels at the result.
    #[error("{inlier_fraction:.2} of the points verified, {required:.2} required")]
    Unverified {
        /// The verified fraction.
        inlier_fraction: f64,
        /// The configured minimum.
        required: f64,
    },
    /// The result moved the estimate farther than the search radius or the rotation limit.
    #[error("correction of {translation_m:.2} m / {rotation_deg:.1}° exceeds the search bounds")]
    Inconsistent {
        /// Translation of the correction (m).
        translation_m: f64,
        /// Rotation of the correction (degrees).
        rotation_deg: f64,
    },
    /// Global registration found no agreeing triple of feature correspondences.
    #[error("global registration found no match")]
    NoGlobalMatch,
    /// The registration covariance is not finite and positive definite.
    #[error("registration covariance not finite and positive definite")]
    BadCovariance,
}

/// Registers `source` against `target` from `guess` (`target_from_source`).
pub fn register_keyframes(
    target: &Keyframe,
    source: &Keyframe,
    guess: &Pose,
    map: &MapConfig,
    registration: &RegistrationConfig,
) -> Result<KeyframeMatch, LoopRejection> {
    let (start, grid, registration) = prepare(target, source, map, registration)?;
    let source_points = source.points_f64();
    let result = registration.register(&grid, &source_points, guess);
    let sigma = registration.config().sigma_cell_fraction;
    let verification = verify(&grid, &source_points, &result.world_from_sensor, sigma);
    Ok(KeyframeMatch::of(&result, verification, start))
}

/// Registers `source` against `target` without a guess (FPFH + RANSAC, refined and verified
/// on the target's surfels: [`align_global`], its settings `registration.global`).
pub fn register_keyframes_globally(
    target: &Keyframe,
    source: &Keyframe,
    map: &MapConfig,
    registration: &RegistrationConfig,
) -> Result<KeyframeMatch, LoopRejection> {
    let (start, grid, registration) = prepare(target, source, map, registration)?;
    let found = align_global(
        &registration,
        &grid,
        &target.points_f64(),
        &nalgebra::Vector3::zeros(),
        &source.points_f64(),
        &registration.config().global,
    )
    .ok_or(LoopRejection::NoGlobalMatch)?;
    Ok(KeyframeMatch::of(&found.result, found.verification, start))
}

/// The clock, the target's surfels and the registration of a keyframe pair.
fn prepare(
    target: &Keyframe,
    source: &Keyframe,
    map: &MapConfig,
    registration: &RegistrationConfig,
) -> Result<(Instant, SurfelGrid, Registration), LoopRejection> {
    if target.points_in_keyframe.is_empty() || source.points_in_keyframe.is_empty() {
        return Err(LoopRejection::NoPoints);
    }
    let start = Instant::now();
    let grid = target_surfels(&target.points_f64(), map);
    let registration =
        Registration::new(registration.clone(), ScanGeometry::of_map(map).unbounded());
    Ok((start, grid, registration))
}

/// The checks of a loop closure: converged, verified, and a correction of the guess within
/// `max_translation_m` and `max_rotation_deg`.
pub fn check_match(
    found: &KeyframeMatch,
    guess: &Pose,
    min_inlier_fraction: f64,
    max_translation_m: f64,
    max_rotation_deg: f64,
) -> Result<(), LoopRejection> {
    if found.termination != Termination::Converged {
        return Err(LoopRejection::Registration(found.termination));
    }
    let inlier_fraction = found.verification.inlier_fraction();
    if inlier_fraction < min_inlier_fraction {
        return Err(LoopRejection::Unverified {
            inlier_fraction,
            required: min_inlier_fraction,
        });
    }
    let (translation_m, rotation_rad) =
        se3::magnitude(&(guess.inverse() * found.target_from_source));
    let rotation_deg = rotation_rad.to_degrees();
    if translation_m > max_translation_m || rotation_deg > max_rotation_deg {
        return Err(LoopRejection::Inconsistent {
            translation_m,
            rotation_deg,
        });
    }
    Ok(())
}
