//! Real data: the fast_gicp pair and the BALM keyframe sequence.

use egomap::Config;
use egomap::io::frames::read_frame;
use egomap::io::poses::{PoseFormat, read_poses};
use egomap::math::{Pose, se3};
use egomap::pipeline::LocalMapper;
use egomap::registration::Method;
use egomap::registration::align;
use nalgebra::{Matrix4, Vector3};

use super::metrics::{median, rpe};
use crate::support::test_data;

fn points(path: &std::path::Path) -> Vec<Vector3<f64>> {
    let cloud = read_frame(path).expect("readable frame");
    cloud
        .positions
        .iter()
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .map(|p| p.cast())
        .collect()
}

fn relative_txt(path: &std::path::Path) -> Pose {
    let text = std::fs::read_to_string(path).expect("relative.txt");
    let v: Vec<f64> = text
        .split_whitespace()
        .map(|s| s.parse().unwrap())
        .collect();
    let m = Matrix4::from_row_slice(&v[..16]);
    let r = nalgebra::Rotation3::from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned());
    Pose::from_parts(
        nalgebra::Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        r.into(),
    )
}

pub fn pair_config(method: Method) -> Config {
    let mut config = Config::default();
    config.registration.method = method;
    config
}

/// Source cloud, target cloud and `relative.txt` (`T_target_source`).
pub type Pair = (Vec<Vector3<f64>>, Vec<Vector3<f64>>, Pose);

/// The fast_gicp pair.
pub fn fast_gicp_pair() -> Option<Pair> {
    let dir = test_data("fast_gicp_pair")?;
    let target = points(&dir.join("251370668.pcd"));
    let source = points(&dir.join("251371071.pcd"));
    Some((source, target, relative_txt(&dir.join("relative.txt"))))
}

#[test]
fn fast_gicp_pair_from_identity() {
    let Some((source, target, reference)) = fast_gicp_pair() else {
        return;
    };
    // Every point in the refinement: with 10 cm voxels the result is 3.1 cm / 0.29° off.
    let mut config = pair_config(Method::SurfelGmm);
    config.registration.point_voxel_m = None;
    let a = align(
        &source,
        &target,
        &Pose::identity(),
        &config.map,
        &config.registration,
    );
    let (dt, dr) = se3::magnitude(&(reference.inverse() * a.target_from_source));
    println!(
        "pair: {dt:.4} m {:.3}° {:?} it {} target {:.1} ms register {:.1} ms",
        dr.to_degrees(),
        a.result.termination,
        a.result.iterations,
        a.target_secs * 1e3,
        a.register_secs * 1e3
    );
    assert_eq!(
        a.result.termination,
        egomap::registration::Termination::Converged
    );
    assert!(
        dt <= 0.03 && dr.to_degrees() <= 0.3,
        "{dt} m {}°",
        dr.to_degrees()
    );
}

/// BALM frames 24–41 through a mapper with `method`, no prior; `each` sees every estimate.
/// `(failed, RPE median m, RPE median deg, register + update median ms)`, printed; `None`
/// (with a notice) without the data.
pub fn balm_run(
    method: Method,
    mut each: impl FnMut(u64, &egomap::pipeline::PoseEstimate),
) -> Option<(usize, f64, f64, f64)> {
    let Some(dir) = test_data("balm_realworld") else {
        println!("skipped: no balm_realworld in EGOMAP_TEST_DATA");
        return None;
    };
    let poses = read_poses(&dir.join("alidarPose.csv"), PoseFormat::Balm).expect("poses");
    let mut mapper = LocalMapper::new(&pair_config(method));
    let (mut truth, mut est) = (Vec::new(), Vec::new());
    let mut failed = 0;
    let mut times = Vec::new();
    for i in 24..=41u64 {
        let cloud = read_frame(&dir.join(format!("full{i}.pcd"))).expect("frame");
        let stamp = poses[i as usize].stamp_secs.unwrap_or(i as f64 * 0.5);
        match mapper.process(&cloud.into_scan(i, stamp), &[]) {
            Ok(e) => {
                each(i, &e);
                truth.push(poses[i as usize].world_from_sensor);
                est.push(e.world_from_sensor);
                times.push((e.timings.register_secs + e.timings.update_map_secs) * 1e3);
            }
            Err(e) => {
                println!("  {i}: {e}");
                failed += 1;
            }
        }
    }
    let errors = rpe(&truth, &est);
    let (t, r) = (
        median(errors.iter().map(|e| e.0).collect()),
        median(errors.iter().map(|e| e.1.to_degrees()).collect()),
    );
    let time = median(times);
    println!(
        "BALM {method:?}: failed {failed} RPE median {t:.4} m {r:.3}° time median {time:.1} ms"
    );
    Some((failed, t, r, time))
}

#[test]
fn balm_sequence() {
    let Some(mixture) = balm_run(Method::SurfelGmm, |_, _| {}) else {
        return;
    };
    let point_to_plane = balm_run(Method::PointToPlane, |_, _| {}).expect("the data is here");
    // The mixture (with point refinement) meets the bounds without any prior; point-to-plane
    // alone from constant velocity does not converge over the 3–29° steps (kept for the record).
    let (failed, t, r, _) = mixture;
    assert_eq!(failed, 0);
    assert!(t <= 0.015 && r <= 0.15, "BALM RPE {t} m {r}°");
    assert!(
        point_to_plane.2 > r,
        "point-to-plane alone is expected to be worse here"
    );
}

/// The robustness sweep: registers `source` against `target`'s surfels from 100 seeded initial
/// offsets up to 1 m and 15° around `reference` (uniform in magnitude, random direction),
/// prints the success rate (≤ 5 cm and ≤ 0.5°) per quarter of the offset range and returns how
/// many of the 100 succeeded.
fn robustness_sweep(
    name: &str,
    source: &[Vector3<f64>],
    target: &[Vector3<f64>],
    reference: &Pose,
    seed: u64,
) -> usize {
    use rand::{Rng, SeedableRng};
    let config = pair_config(Method::SurfelGmm);
    let grid = egomap::registration::target_surfels(target, &config.map);
    let registration = egomap::registration::Registration::new(
        config.registration.clone(),
        egomap::registration::ScanGeometry::of_map(&config.map).unbounded(),
    );
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut bins = [(0usize, 0usize); 4];
    for _ in 0..100 {
        let s: f64 = rng.random();
        let dir = |rng: &mut rand_chacha::ChaCha8Rng| {
            Vector3::new(
                rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
            )
            .normalize()
        };
        let (t, r) = (dir(&mut rng) * s, dir(&mut rng) * s * 15f64.to_radians());
        let offset = se3::exp(&egomap::math::Twist::new(t.x, t.y, t.z, r.x, r.y, r.z));
        let init = offset * reference;
        let result = registration.register(&grid, source, &init);
        let (dt, dr) = se3::magnitude(&(reference.inverse() * result.world_from_sensor));
        let bin = ((s * 4.0) as usize).min(3);
        bins[bin].1 += 1;
        if dt <= 0.05 && dr.to_degrees() <= 0.5 {
            bins[bin].0 += 1;
        }
    }
    let total: usize = bins.iter().map(|b| b.0).sum();
    for (k, (ok, n)) in bins.iter().enumerate() {
        println!(
            "{name} offset {:.2}–{:.2} m / {:.1}–{:.1}°: {ok}/{n}",
            k as f64 * 0.25,
            (k + 1) as f64 * 0.25,
            k as f64 * 3.75,
            (k + 1) as f64 * 3.75
        );
    }
    println!("{name} success {total}/100");
    total
}

/// Robustness sweep on the real pair: success against `relative.txt` in ≥ 95 of 100 trials.
#[test]
fn fast_gicp_pair_robustness_sweep() {
    let Some((source, target, reference)) = fast_gicp_pair() else {
        return;
    };
    let total = robustness_sweep("pair", &source, &target, &reference, 2026);
    assert!(total >= 95, "success {total}/100");
}

/// A simulated VLP-16 pair: two static scans 0.4 m and 5° apart, outdoor; (source, target,
/// target_from_source).
fn simulated_vlp16_pair() -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>, Pose) {
    use egomap::sim::{OdometryModel, ScannerKind, ScannerModel, Simulation, Trajectory, World};
    let scan_from = |pose: Pose| {
        let sim = Simulation::new(
            World::outdoor(),
            ScannerModel::new(ScannerKind::Vlp16),
            Trajectory::stationary(pose),
            OdometryModel::perfect(50.0),
            7,
        );
        let frame = sim.frames(0.2).next().expect("one scan");
        frame
            .scan
            .points
            .iter()
            .map(|p| p.position.cast::<f64>())
            .collect::<Vec<_>>()
    };
    let a = Pose::translation(0.0, 0.0, 1.8);
    let b = a * se3::exp(&egomap::math::Twist::new(
        0.4,
        0.1,
        0.0,
        0.0,
        0.0,
        5f64.to_radians(),
    ));
    (scan_from(b), scan_from(a), a.inverse() * b)
}

/// The same sweep on the simulated VLP-16 pair.
#[test]
fn simulated_pair_robustness_sweep() {
    let (source, target, reference) = simulated_vlp16_pair();
    let total = robustness_sweep("sim", &source, &target, &reference, 7);
    assert!(total >= 95, "success {total}/100");
}

/// Issue 12's wide basin: `align_robust` (local registration, then global registration when
/// local does not verify) from `trials` seeded offsets uniform in magnitude up to 2 m and 45°
/// (random directions) around `reference`; how many end within 5 cm / 0.5°.
fn robust_sweep(
    name: &str,
    (source, target, reference): &(Vec<Vector3<f64>>, Vec<Vector3<f64>>, Pose),
    trials: usize,
) -> usize {
    use rand::{Rng, SeedableRng};
    let config = egomap::Config::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2026);
    let mut ok = 0;
    for _ in 0..trials {
        let s: f64 = rng.random();
        let mut dir = || {
            Vector3::new(
                rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
            )
            .normalize()
        };
        let (t, r) = (dir() * s * 2.0, dir() * s * 45f64.to_radians());
        let init = se3::exp(&egomap::math::Twist::new(t.x, t.y, t.z, r.x, r.y, r.z)) * reference;
        let (pose, _, _) = egomap::registration::align_robust(
            source,
            target,
            &init,
            &config.map,
            &config.registration,
            config.pipeline.retry_inlier_fraction,
        );
        let (dt, dr) = se3::magnitude(&(reference.inverse() * pose));
        ok += usize::from(dt <= 0.05 && dr.to_degrees() <= 0.5);
    }
    println!("{name}: robust alignment from offsets up to 2 m / 45°: {ok}/{trials}");
    ok
}

/// ≥ 95 % success from offsets up to 2 m / 45° on the real fast_gicp pair and the simulated
/// VLP-16 pair (`cargo bench --bench sweep` draws the curve out to 5 m / 180°).
#[test]
fn robust_alignment_from_offsets_up_to_two_metres_and_45_degrees() {
    let trials = 20;
    let mut pairs = vec![("sim", simulated_vlp16_pair())];
    match fast_gicp_pair() {
        Some(pair) => pairs.push(("fast_gicp", pair)),
        None => println!("skipped the real pair: no fast_gicp_pair in EGOMAP_TEST_DATA"),
    }
    for (name, pair) in &pairs {
        let ok = robust_sweep(name, pair, trials);
        assert!(ok * 100 >= trials * 95, "{name}: {ok}/{trials}");
    }
}
