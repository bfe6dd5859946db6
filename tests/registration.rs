//! Registration on synthetic scenes: recovery of known offsets, degeneracy, failures as values.

use egomap::map::MapConfig;
use egomap::math::{Pose, Twist, se3};
use egomap::registration::{
    Method, Registration, RegistrationConfig, ScanGeometry, SurfelGrid, Termination,
};
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// An axis-aligned rectangle: centre, the two in-plane half extents (as vectors).
struct Rect {
    centre: Vector3<f64>,
    u: Vector3<f64>,
    v: Vector3<f64>,
}

fn rect(c: [f64; 3], u: [f64; 3], v: [f64; 3]) -> Rect {
    Rect {
        centre: Vector3::from(c),
        u: Vector3::from(u),
        v: Vector3::from(v),
    }
}

/// A room 12 × 8 × 3 m with a pillar and a box.
fn room() -> Vec<Rect> {
    vec![
        rect([0.0, 0.0, 0.0], [6.0, 0.0, 0.0], [0.0, 4.0, 0.0]),
        rect([0.0, 0.0, 3.0], [6.0, 0.0, 0.0], [0.0, 4.0, 0.0]),
        rect([6.0, 0.0, 1.5], [0.0, 4.0, 0.0], [0.0, 0.0, 1.5]),
        rect([-6.0, 0.0, 1.5], [0.0, 4.0, 0.0], [0.0, 0.0, 1.5]),
        rect([0.0, 4.0, 1.5], [6.0, 0.0, 0.0], [0.0, 0.0, 1.5]),
        rect([0.0, -4.0, 1.5], [6.0, 0.0, 0.0], [0.0, 0.0, 1.5]),
        rect([2.25, 1.0, 1.5], [0.0, 0.25, 0.0], [0.0, 0.0, 1.5]),
        rect([2.0, 1.25, 1.5], [0.25, 0.0, 0.0], [0.0, 0.0, 1.5]),
        rect([-3.0, -2.0, 1.0], [0.5, 0.0, 0.0], [0.0, 0.5, 0.0]),
        rect([-3.5, -2.0, 0.5], [0.0, 0.5, 0.0], [0.0, 0.0, 0.5]),
        rect([-3.0, -1.5, 0.5], [0.5, 0.0, 0.0], [0.0, 0.0, 0.5]),
    ]
}

/// A corridor 3 m wide, 2.5 m high and 80 m long: nothing fixes the position along x.
fn corridor() -> Vec<Rect> {
    vec![
        rect([0.0, 0.0, 0.0], [40.0, 0.0, 0.0], [0.0, 1.5, 0.0]),
        rect([0.0, 0.0, 2.5], [40.0, 0.0, 0.0], [0.0, 1.5, 0.0]),
        rect([0.0, 1.5, 1.25], [40.0, 0.0, 0.0], [0.0, 0.0, 1.25]),
        rect([0.0, -1.5, 1.25], [40.0, 0.0, 0.0], [0.0, 0.0, 1.25]),
    ]
}

/// `n` noisy points on the surfaces within `max_range` of `sensor`, in the sensor frame
/// (`world_from_sensor` given), area-weighted.
fn sample(scene: &[Rect], world_from_sensor: &Pose, n: usize, seed: u64) -> Vec<Vector3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let areas: Vec<f64> = scene.iter().map(|r| r.u.norm() * r.v.norm()).collect();
    let total: f64 = areas.iter().sum();
    let sensor_from_world = world_from_sensor.inverse();
    let origin = world_from_sensor.translation.vector;
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let mut pick = rng.random::<f64>() * total;
        let r = scene
            .iter()
            .zip(&areas)
            .find(|(_, a)| {
                pick -= **a;
                pick <= 0.0
            })
            .map_or(&scene[0], |(r, _)| r);
        let (a, b) = (rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        let normal = r.u.cross(&r.v).normalize();
        let noise = 0.01 * (rng.random::<f64>() - 0.5) * 2.0;
        let p = r.centre + a * r.u + b * r.v + noise * normal;
        if (p - origin).norm() < 20.0 {
            out.push((sensor_from_world * Point3::from(p)).coords);
        }
    }
    out
}

fn geometry() -> ScanGeometry {
    ScanGeometry::of_map(&MapConfig::default())
}

/// A target "map": the surfels of a cloud in its own frame, unbounded.
fn target(points: &[Vector3<f64>]) -> SurfelGrid {
    geometry().unbounded().surfels(points, 10)
}

fn errors(a: &Pose, b: &Pose) -> (f64, f64) {
    se3::magnitude(&(a.inverse() * b))
}

fn registration(method: Method) -> Registration {
    let config = RegistrationConfig {
        method,
        ..RegistrationConfig::default()
    };
    Registration::new(config, geometry().unbounded())
}

fn recovers_room_offsets(method: Method, tol_m: f64, tol_deg: f64) {
    let sensor = Pose::translation(0.5, -0.5, 1.5);
    let map = target(&sample(&room(), &sensor, 40_000, 1));
    for seed in 0..5u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(100 + seed);
        let offset = Twist::from_fn(|k, _| {
            let limit = if k < 3 { 0.3 } else { 5f64.to_radians() };
            rng.random_range(-limit..limit)
        });
        let truth = se3::exp(&offset);
        let scan = sample(&room(), &(sensor * truth), 20_000, 10 + seed);
        let result = registration(method).register(&map, &scan, &Pose::identity());
        let (dt, dr) = errors(&result.world_from_sensor, &truth);
        println!(
            "{method:?} seed {seed}: {dt:.4} m {:.3}° {:?} it {} condition {:.2e}",
            dr.to_degrees(),
            result.termination,
            result.iterations,
            result.condition
        );
        assert_eq!(result.termination, Termination::Converged, "seed {seed}");
        assert!(
            dt < tol_m && dr.to_degrees() < tol_deg,
            "seed {seed}: {dt} m {dr} rad"
        );
    }
}

#[test]
fn gmm_recovers_room_offsets() {
    recovers_room_offsets(Method::SurfelGmm, 0.01, 0.1);
}

#[test]
fn point_to_plane_recovers_room_offsets() {
    recovers_room_offsets(Method::PointToPlane, 0.01, 0.1);
}

#[test]
fn a_single_plane_is_degenerate() {
    let plane = vec![rect([0.0, 0.0, 0.0], [15.0, 0.0, 0.0], [0.0, 15.0, 0.0])];
    let sensor = Pose::translation(0.0, 0.0, 1.5);
    let map = target(&sample(&plane, &sensor, 20_000, 3));
    let scan = sample(&plane, &sensor, 20_000, 4);
    let result = registration(Method::SurfelGmm).register(&map, &scan, &Pose::identity());
    let c = result.covariance;
    println!(
        "plane: condition {:.2e} variances {:?}",
        result.condition,
        c.diagonal().as_slice()
    );
    assert_eq!(result.termination, Termination::Degenerate);
    // In-plane translations and the yaw are unobservable, the height is not.
    assert!(
        c[(0, 0)] > 1e4 * c[(2, 2)] && c[(1, 1)] > 1e4 * c[(2, 2)],
        "{c}"
    );
    assert!(c[(5, 5)] > 1e4 * c[(3, 3)], "{c}");
}

#[test]
fn a_corridor_is_degenerate_along_its_axis() {
    let sensor = Pose::translation(0.0, 0.3, 1.2);
    let map = target(&sample(&corridor(), &sensor, 30_000, 5));
    for method in [Method::SurfelGmm, Method::PointToPlane] {
        let scan = sample(&corridor(), &sensor, 20_000, 6);
        let result = registration(method).register(&map, &scan, &Pose::identity());
        let c = result.covariance;
        println!(
            "corridor {method:?}: condition {:.2e} variances {:?}",
            result.condition,
            c.diagonal().as_slice()
        );
        assert_eq!(result.termination, Termination::Degenerate, "{method:?}");
        for k in 1..6 {
            assert!(c[(0, 0)] > 100.0 * c[(k, k)], "{method:?} axis {k}: {c}");
        }
    }
}

#[test]
fn failures_are_values() {
    let sensor = Pose::translation(0.5, -0.5, 1.5);
    let scan = sample(&room(), &sensor, 5_000, 7);
    let reg = registration(Method::SurfelGmm);
    let empty = target(&[]);
    assert_eq!(
        reg.register(&empty, &scan, &Pose::identity()).termination,
        Termination::EmptyMap
    );
    let map = target(&sample(&room(), &sensor, 20_000, 8));
    let tiny = &scan[..5];
    assert_eq!(
        reg.register(&map, tiny, &Pose::identity()).termination,
        Termination::TooFewPoints
    );
    let one_spot = vec![Vector3::new(1.0, 2.0, 0.5); 1000];
    assert_eq!(
        reg.register(&map, &one_spot, &Pose::identity()).termination,
        Termination::TooFewPoints
    );
    let far = reg.register(&map, &scan, &Pose::translation(500.0, 0.0, 0.0));
    assert_eq!(far.termination, Termination::NoOverlap);
}
