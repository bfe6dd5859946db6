//! Global registration without an initial guess (issue 12 item 3): seeded trials on the real
//! fast_gicp pair and on simulated pairs, the source moved by up to 10 m, any yaw and up to 10°
//! of roll and pitch: the 100 trials of the issue each, about a minute together in release
//! (`cargo test --release --test tests global_100 -- --nocapture`).

use egomap::Config;
use egomap::math::{Pose, se3};
use egomap::registration::align_pair_global;
use egomap::sim::{OdometryModel, ScannerKind, ScannerModel, Simulation, Trajectory, World};
use nalgebra::{Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::metrics::median;
use super::real_data::fast_gicp_pair;
use super::sim_runs::mav;

/// A random rigid motion: translation up to 10 m in a random direction, any yaw, roll and
/// pitch up to 10°.
pub fn random_offset(rng: &mut ChaCha8Rng) -> Pose {
    let dir = Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    )
    .normalize();
    let t = dir * rng.random_range(0.0..10.0);
    let tilt = 10f64.to_radians();
    let rotation = UnitQuaternion::from_euler_angles(
        rng.random_range(-tilt..tilt),
        rng.random_range(-tilt..tilt),
        rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
    );
    Pose::from_parts(Translation3::from(t), rotation)
}

fn moved(points: &[Vector3<f64>], pose: &Pose) -> Vec<Vector3<f64>> {
    points
        .iter()
        .map(|p| (pose * Point3::from(*p)).coords)
        .collect()
}

/// One trial: `source` moved by a random offset, aligned globally to `target`; `(ok, ms)` where
/// ok is within 5 cm and 0.5° of `reference` (`T_target_source` of the unmoved source).
fn trial(
    source: &[Vector3<f64>],
    target: &[Vector3<f64>],
    reference: &Pose,
    rng: &mut ChaCha8Rng,
    config: &Config,
) -> (bool, bool, f64, String) {
    let offset = random_offset(rng);
    let source = moved(source, &offset);
    let expected = reference * offset.inverse();
    let Some(a) = align_pair_global(&source, target, &config.map, &config.registration) else {
        return (false, false, 0.0, "no hypothesis".into());
    };
    let (dt, dr) = se3::magnitude(&(expected.inverse() * a.target_from_source));
    let ok = dt <= 0.05 && dr.to_degrees() <= 0.5;
    let near = dt <= 0.1 && dr.to_degrees() <= 0.5;
    let line = format!(
        "{dt:.3} m {:.2}° {} it {} inliers {:.2} ransac {}/{} keypoints {:?} voxel {:.2} {:.0} ms",
        dr.to_degrees(),
        a.result.termination.name(),
        a.result.iterations,
        a.verification.inlier_fraction(),
        a.ransac_inliers,
        a.correspondences,
        a.keypoints,
        a.voxel_m,
        a.secs * 1e3
    );
    (ok, near, a.secs * 1e3, line)
}

/// `trials` trials on the pairs `pair(k)`; prints each and the totals, returns the successes
/// within 5 cm / 0.5° and within 10 cm / 0.5°.
fn trials(
    name: &str,
    trials: usize,
    seed: u64,
    pair: impl Fn(usize) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>, Pose),
) -> (usize, usize) {
    let config = Config::default();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut ok, mut near_ok, mut times) = (0, 0, Vec::new());
    for k in 0..trials {
        let (source, target, reference) = pair(k);
        let (good, near, ms, line) = trial(&source, &target, &reference, &mut rng, &config);
        println!("{name} {k}: {} {line}", if good { "ok " } else { "BAD" });
        ok += usize::from(good);
        near_ok += usize::from(near);
        times.push(ms);
    }
    println!(
        "{name}: {ok} of {trials} within 5 cm / 0.5°, {near_ok} within 10 cm / 0.5°, median {:.0} ms a call",
        median(times)
    );
    (ok, near_ok)
}

fn fast_gicp_trials(n: usize) -> Option<(usize, usize)> {
    let (source, target, reference) = fast_gicp_pair()?;
    Some(trials("fast_gicp", n, 12, |_| {
        (source.clone(), target.clone(), reference)
    }))
}

/// A stationary simulated scan (sensor frame) of `world` from `pose`.
fn scan_from(world: World, kind: ScannerKind, pose: Pose, seed: u64) -> Vec<Vector3<f64>> {
    let sim = Simulation::new(
        world,
        ScannerModel::new(kind),
        Trajectory::stationary(pose),
        OdometryModel::perfect(50.0),
        seed,
    );
    let frame = sim.scan_at(0.0, 0);
    frame
        .scan
        .points
        .iter()
        .map(|p| p.position.cast::<f64>())
        .collect()
}

/// Simulated pair `k`: rotating-2D scans of the indoor world from the MAV flight's poses at
/// `1.5 k` s and 1 s later (the flight's own motion between them: up to ~1 m and 90°).
fn sim_pair(k: usize) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>, Pose) {
    let flight = mav("indoor", 1);
    let t = 1.5 * k as f64;
    let a = flight.trajectory().pose_at(t);
    let b = flight.trajectory().pose_at(t + 1.0);
    let target = scan_from(World::indoor(), ScannerKind::Rotating2d, a, 2 * k as u64);
    let source = scan_from(
        World::indoor(),
        ScannerKind::Rotating2d,
        b,
        2 * k as u64 + 1,
    );
    (source, target, a.inverse() * b)
}

fn sim_trials(n: usize) -> (usize, usize) {
    trials("sim", n, 13, sim_pair)
}

/// The 100 trials on the real pair. The global stage finds the right basin every time;
/// the final refinement on the full points puts the rotation 0.12° from `relative.txt` (itself
/// a registration result good to a few cm) and the translation 1.0–3.8 cm: 100 of 100 within
/// 5 cm / 0.5° (85 when the refinement saw the voxel subset, whose grid moves with the source).
#[test]
fn global_100_fast_gicp_pair() {
    if let Some((ok, near)) = fast_gicp_trials(100) {
        assert!(ok >= 95, "{ok} of 100 within 5 cm");
        assert_eq!(near, 100, "{near} of 100 within 10 cm");
    }
}

/// The 100 trials on simulated pairs: 94 of 100 (84 with the voxel subset's
/// refinement); the six others are five wrong hypotheses of the symmetric indoor world (1–12 m,
/// 90° or 180° off) and one 0.68° off.
#[test]
fn global_100_simulated_pairs() {
    let (ok, _) = sim_trials(100);
    assert!(ok >= 90, "{ok} of 100");
}
