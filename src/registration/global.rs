//! Global registration without an initial guess (`egomap align --global`, re-localisation
//! against the map, and loop-closure candidates).
//!
//! 1. FPFH keypoints of both clouds ([`super::features`]) on a voxel derived from the source's
//!    size (at most [`GlobalConfig::max_keypoints`] keypoints).
//! 2. Correspondences: mutual nearest neighbours in descriptor space.
//! 3. RANSAC over triples of correspondences: a triple whose three edges differ in length by
//!    more than 10 % is skipped before any fit (Open3D's edge-length checker), the rest give a
//!    rigid fit (Kabsch) scored by the correspondences within [`GlobalConfig::inlier_voxels`]
//!    voxels; the few best distinct hypotheses are refitted on their inliers.
//! 4. Each hypothesis is refined by the normal registration against the target's surfels and
//!    verified ([`super::verify`]); the best verified one is the answer.
//! 5. The answer is polished by point-to-plane on the source's points at full resolution, not
//!    on the voxel subset, whose grid moves with the source's frame.
//!
//! Deterministic for a given [`GlobalConfig::seed`].

use std::time::Instant;

use nalgebra::{Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};

use super::features::{Descriptor, FeatureRadii, Keypoints, fpfh};
use super::{
    GlobalConfig, Method, Registration, RegistrationConfig, RegistrationResult, SurfelMap,
    Verification, verify,
};
use crate::math::{Pose, se3};

/// What global registration found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GlobalAlignment {
    /// `T_target_source` (`p_target = T · p_source`; for a map, `world_from_sensor`).
    pub target_from_source: Pose,
    /// The refinement of the winning hypothesis.
    pub result: RegistrationResult,
    /// Verification of the source at that pose against the target's surfels: the score.
    pub verification: Verification,
    /// The RANSAC pose the winner was refined from.
    pub coarse: Pose,
    /// Correspondences of the winning hypothesis within the inlier distance.
    pub ransac_inliers: usize,
    /// Mutual descriptor correspondences.
    pub correspondences: usize,
    /// Keypoints of the source and the target.
    pub keypoints: (usize, usize),
    /// The keypoint voxel (m).
    pub voxel_m: f64,
    /// Seconds of the whole call.
    pub secs: f64,
}

/// Aligns `source` (its own frame) to a target without a guess: `target_points` (the target's
/// frame, its viewpoint `target_viewpoint`) give the features, `target` (its surfels in the same
/// frame: a [`super::SurfelGrid`] or the map) the refinement and the verification. `None` when
/// either cloud has too few keypoints or no triple of correspondences agrees.
pub fn align_global<M: SurfelMap + ?Sized>(
    registration: &Registration,
    target: &M,
    target_points: &[Vector3<f64>],
    target_viewpoint: &Vector3<f64>,
    source: &[Vector3<f64>],
    config: &GlobalConfig,
) -> Option<GlobalAlignment> {
    let start = Instant::now();
    let radii = radii_for(source, config);
    let src = fpfh(source, &radii, &Vector3::zeros());
    let tgt = fpfh(target_points, &radii, target_viewpoint);
    tracing::debug!(
        voxel_m = radii.voxel_m,
        source = src.points.len(),
        target = tgt.points.len(),
        "global registration keypoints"
    );
    let pairs = mutual_matches(&src, &tgt);
    let hypotheses = ransac(&src, &tgt, &pairs, radii.voxel_m, config);
    let sigma = registration.config().sigma_cell_fraction;
    let mut best: Option<GlobalAlignment> = None;
    for (coarse, ransac_inliers) in hypotheses {
        let result = registration.register(target, source, &coarse);
        let verification = verify(target, source, &result.world_from_sensor, sigma);
        let candidate = GlobalAlignment {
            target_from_source: result.world_from_sensor,
            result,
            verification,
            coarse,
            ransac_inliers,
            correspondences: pairs.len(),
            keypoints: (src.points.len(), tgt.points.len()),
            voxel_m: radii.voxel_m,
            secs: 0.0,
        };
        let score = |a: &GlobalAlignment| {
            (
                a.result.termination.is_usable(),
                a.verification.inlier_fraction(),
            )
        };
        if best.as_ref().is_none_or(|b| {
            let (s, t) = (score(&candidate), score(b));
            s.0 && !t.0 || (s.0 == t.0 && s.1 > t.1)
        }) {
            best = Some(candidate);
        }
    }
    let best = best?;
    let result = polish(&full_resolution(registration), target, source, &best.result);
    let verification = verify(target, source, &result.world_from_sensor, sigma);
    Some(GlobalAlignment {
        target_from_source: result.world_from_sensor,
        result,
        verification,
        secs: start.elapsed().as_secs_f64(),
        ..best
    })
}

/// The final refinement's registration: point-to-plane on the source's points at full
/// resolution (an even stride down to `max_refine_points`, no voxel subset). The voxel subset
/// is taken on the source's own grid, so where the pair constrains a direction weakly the
/// minimum moves with the source's frame: on the fast_gicp pair moved by 100 random offsets
/// 0.7–7.5 cm and 0.26–0.30° from `relative.txt` (85 within 5 cm / 0.5°) after the voxel
/// subset, 1.0–3.8 cm and 0.12° after the full points (100); simulated pairs 84 → 94 of 100.
fn full_resolution(registration: &Registration) -> Registration {
    let config = RegistrationConfig {
        method: Method::PointToPlane,
        point_voxel_m: None,
        ..registration.config().clone()
    };
    Registration::new(config, registration.geometry().clone())
}

/// `first` (a registration of `source`) repeated from its own result while that moves it by
/// more than a millimetre or 0.01° (at most twice): from a RANSAC pose decimetres off the first
/// run can stop short along a weakly constrained direction.
fn polish<M: SurfelMap + ?Sized>(
    registration: &Registration,
    target: &M,
    source: &[Vector3<f64>],
    first: &RegistrationResult,
) -> RegistrationResult {
    let mut result = *first;
    for _ in 0..2 {
        if !result.termination.is_usable() {
            break;
        }
        let again = registration.register(target, source, &result.world_from_sensor);
        let (dt, dr) =
            se3::magnitude(&(result.world_from_sensor.inverse() * again.world_from_sensor));
        let iterations = result.iterations + again.iterations;
        result = RegistrationResult {
            iterations,
            ..again
        };
        if dt < 1e-3 && dr < 1e-2f64.to_radians() {
            break;
        }
    }
    result
}

/// The keypoint voxel: `min_voxel_m`, grown until the source has at most `max_keypoints`
/// voxel centroids (centroids scale about with the inverse square of the voxel on surfaces).
fn radii_for(source: &[Vector3<f64>], config: &GlobalConfig) -> FeatureRadii {
    let mut voxel = config.min_voxel_m;
    for _ in 0..8 {
        let n = super::features::voxel_centroids(source, voxel).len();
        if n <= config.max_keypoints {
            break;
        }
        voxel *= (n as f64 / config.max_keypoints as f64).sqrt().max(1.05);
    }
    FeatureRadii {
        voxel_m: voxel,
        normal_m: config.normal_voxels * voxel,
        feature_m: config.feature_voxels * voxel,
    }
}

fn squared_distance(a: &Descriptor, b: &Descriptor) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// The index of the descriptor of `among` nearest to `d`.
fn nearest(d: &Descriptor, among: &[Descriptor]) -> Option<usize> {
    let mut best = (f32::INFINITY, None);
    for (i, e) in among.iter().enumerate() {
        let s = squared_distance(d, e);
        if s < best.0 {
            best = (s, Some(i));
        }
    }
    best.1
}

/// Pairs `(source, target)` whose descriptors are each other's nearest neighbours.
fn mutual_matches(src: &Keypoints, tgt: &Keypoints) -> Vec<(usize, usize)> {
    let forward: Vec<Option<usize>> = src
        .descriptors
        .iter()
        .map(|d| nearest(d, &tgt.descriptors))
        .collect();
    let mut backward: Vec<Option<usize>> = vec![None; tgt.descriptors.len()];
    let wanted: Vec<bool> = {
        let mut w = vec![false; tgt.descriptors.len()];
        forward.iter().flatten().for_each(|&j| w[j] = true);
        w
    };
    for (j, d) in tgt.descriptors.iter().enumerate() {
        if wanted[j] {
            backward[j] = nearest(d, &src.descriptors);
        }
    }
    forward
        .iter()
        .enumerate()
        .filter_map(|(i, f)| f.filter(|&j| backward[j] == Some(i)).map(|j| (i, j)))
        .collect()
}

/// The rigid `T` minimising `Σ |T s − t|²` (Kabsch / Umeyama without scale).
fn kabsch(pairs: impl Iterator<Item = (Vector3<f64>, Vector3<f64>)> + Clone) -> Option<Pose> {
    let n = pairs.clone().count();
    if n < 3 {
        return None;
    }
    let (cs, ct) = pairs
        .clone()
        .fold((Vector3::zeros(), Vector3::zeros()), |(a, b), (s, t)| {
            (a + s, b + t)
        });
    let (cs, ct) = (cs / n as f64, ct / n as f64);
    let h = pairs.fold(Matrix3::zeros(), |h, (s, t)| {
        h + (t - ct) * (s - cs).transpose()
    });
    let svd = h.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let d = (u * v_t).determinant().signum();
    let r = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * v_t;
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let t = ct - rotation * cs;
    let pose = Pose::from_parts(Translation3::from(t), rotation);
    pose.translation
        .vector
        .iter()
        .all(|v| v.is_finite())
        .then_some(pose)
}

/// The RANSAC hypotheses `(pose, inliers)`, best first, at most `config.hypotheses` of them and
/// pairwise more than a metre or 10° apart.
fn ransac(
    src: &Keypoints,
    tgt: &Keypoints,
    pairs: &[(usize, usize)],
    voxel_m: f64,
    config: &GlobalConfig,
) -> Vec<(Pose, usize)> {
    if pairs.len() < 3 {
        return Vec::new();
    }
    let s = |k: usize| src.points[pairs[k].0];
    let t = |k: usize| tgt.points[pairs[k].1];
    let inlier_sq = (config.inlier_voxels * voxel_m).powi(2);
    let count = |pose: &Pose| {
        (0..pairs.len())
            .filter(|&k| ((pose * Point3::from(s(k))).coords - t(k)).norm_squared() <= inlier_sq)
            .count()
    };
    let min_edge = 2.0 * voxel_m;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(config.seed);
    let mut best: Vec<(Pose, usize)> = Vec::new();
    let mut needed = config.max_iterations;
    let mut iteration = 0;
    while iteration < needed.min(config.max_iterations) {
        iteration += 1;
        let k = [
            rng.random_range(0..pairs.len()),
            rng.random_range(0..pairs.len()),
            rng.random_range(0..pairs.len()),
        ];
        if k[0] == k[1] || k[1] == k[2] || k[0] == k[2] {
            continue;
        }
        let consistent = [(0, 1), (1, 2), (0, 2)].iter().all(|&(a, b)| {
            let ls = (s(k[a]) - s(k[b])).norm();
            let lt = (t(k[a]) - t(k[b])).norm();
            ls > min_edge && ls.min(lt) > 0.9 * ls.max(lt)
        });
        if !consistent {
            continue;
        }
        let Some(pose) = kabsch(k.iter().map(|&i| (s(i), t(i)))) else {
            continue;
        };
        let inliers = count(&pose);
        if inliers < 3 {
            continue;
        }
        keep(&mut best, pose, inliers, config.hypotheses);
        let ratio = best[0].1 as f64 / pairs.len() as f64;
        let miss = 1.0 - ratio.powi(3);
        if miss <= 0.0 {
            break;
        }
        needed = ((1.0 - config.confidence).ln() / miss.ln()).ceil().max(1.0) as usize;
    }
    tracing::debug!(
        iteration,
        correspondences = pairs.len(),
        inliers = best.first().map(|b| b.1),
        "global registration RANSAC"
    );
    best.into_iter()
        .map(|(pose, _)| {
            let inliers: Vec<(Vector3<f64>, Vector3<f64>)> = (0..pairs.len())
                .filter(|&k| {
                    ((pose * Point3::from(s(k))).coords - t(k)).norm_squared() <= inlier_sq
                })
                .map(|k| (s(k), t(k)))
                .collect();
            let refit = kabsch(inliers.iter().copied()).unwrap_or(pose);
            (refit, count(&refit))
        })
        .collect()
}

/// Keeps the `limit` best distinct hypotheses in `best`, best first.
fn keep(best: &mut Vec<(Pose, usize)>, pose: Pose, inliers: usize, limit: usize) {
    let close = |a: &Pose| {
        let (dt, dr) = se3::magnitude(&(a.inverse() * pose));
        dt < 1.0 && dr < 10f64.to_radians()
    };
    if let Some(k) = best.iter().position(|(p, _)| close(p)) {
        if best[k].1 >= inliers {
            return;
        }
        best.remove(k);
    }
    let at = best
        .iter()
        .position(|b| b.1 < inliers)
        .unwrap_or(best.len());
    best.insert(at, (pose, inliers));
    best.truncate(limit);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Twist;

    #[test]
    fn kabsch_recovers_a_rigid_motion() {
        let pose = se3::exp(&Twist::new(3.0, -1.0, 0.5, 0.4, -0.2, 2.8));
        let pts = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.2, 0.0),
            Vector3::new(0.3, 2.0, 0.1),
            Vector3::new(-0.5, 0.4, 1.5),
        ];
        let pairs = pts.iter().map(|p| (*p, (pose * Point3::from(*p)).coords));
        let got = kabsch(pairs).unwrap();
        let (dt, dr) = se3::magnitude(&(got.inverse() * pose));
        assert!(dt < 1e-9 && dr < 1e-9, "{dt} {dr}");
    }

    #[test]
    fn keep_holds_distinct_hypotheses_best_first() {
        let mut best = Vec::new();
        keep(&mut best, Pose::identity(), 5, 2);
        keep(&mut best, Pose::translation(0.1, 0.0, 0.0), 8, 2);
        keep(&mut best, Pose::translation(5.0, 0.0, 0.0), 6, 2);
        keep(&mut best, Pose::translation(9.0, 0.0, 0.0), 1, 2);
        let counts: Vec<usize> = best.iter().map(|b| b.1).collect();
        assert_eq!(counts, [8, 6]);
    }
}
