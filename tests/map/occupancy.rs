//! Occupancy by ray casting: the discretised cast equals the naive one, hits and misses,
//! surfel-aware clearing, no-return clearing.

use egomap::map::{CastMode, MultiResMap, ScanUpdate};
use nalgebra::Vector3;

use super::{rng, room_points, scan, small_config, window_keys};

fn all_log_odds(map: &MultiResMap) -> Vec<Option<f32>> {
    (0..map.num_levels())
        .flat_map(|l| window_keys(map, l).into_iter().map(move |k| (l, k)))
        .map(|(l, k)| map.log_odds(l, k))
        .collect()
}

fn build(mode: CastMode, scans: usize) -> MultiResMap {
    let mut map = MultiResMap::new(small_config());
    let mut r = rng(11);
    for id in 0..scans as u32 {
        let origin = Vector3::new(0.3 * f64::from(id), -0.2, 0.1);
        let points = room_points(&mut r, Vector3::new(1.0, 0.5, 0.0), 6.0, 4000);
        let dirs = [Vector3::new(0.0f32, 0.6, 0.8), Vector3::new(-0.8, 0.0, 0.6)];
        map.integrate_with(
            &ScanUpdate {
                no_return_dirs: &dirs,
                ..scan(origin, &points, id)
            },
            mode,
        );
    }
    map.assert_well_formed();
    map
}

#[test]
fn one_ray_per_end_cell_equals_one_ray_per_point() {
    let (a, b) = (build(CastMode::PerEndCell, 5), build(CastMode::PerPoint, 5));
    let (la, lb) = (all_log_odds(&a), all_log_odds(&b));
    assert!(
        la.iter().filter(|v| v.is_some()).count() > 1000,
        "a real test needs observed cells"
    );
    assert_eq!(la, lb);
}

#[test]
fn rays_to_cell_centres_agree_with_rays_to_the_points_almost_everywhere() {
    let (a, b) = (
        build(CastMode::PerEndCell, 5),
        build(CastMode::PerPointExact, 5),
    );
    let (la, lb) = (all_log_odds(&a), all_log_odds(&b));
    let state = |v: &Option<f32>| v.map(|x| x > 0.0);
    let observed = la
        .iter()
        .zip(&lb)
        .filter(|(x, y)| x.is_some() || y.is_some())
        .count();
    let differ = la
        .iter()
        .zip(&lb)
        .filter(|(x, y)| state(x) != state(y))
        .count();
    let fraction = differ as f64 / observed as f64;
    assert!(
        fraction < 0.05,
        "{differ} of {observed} cells differ in state"
    );
}

#[test]
fn hits_occupy_and_rays_free_the_cells_in_front() {
    let map = build(CastMode::PerEndCell, 3);
    let behind_wall = map.cell_key(2, &Vector3::new(11.0, 0.5, 0.5));
    assert_eq!(
        map.log_odds(2, behind_wall),
        None,
        "unknown behind the wall"
    );
    let inside = map.cell_key(0, &Vector3::new(1.0, 0.4, 0.3));
    assert!(
        map.log_odds(0, inside).expect("observed") < 0.0,
        "free inside the room"
    );
    let floor = map.cell_key(1, &Vector3::new(1.0, 0.5, -6.0));
    assert!(
        map.log_odds(1, floor).expect("observed") > 0.0,
        "occupied floor"
    );
}

fn wall(x: f32) -> Vec<Vector3<f32>> {
    (0..40)
        .flat_map(|i| {
            (0..40).map(move |j| Vector3::new(x, -1.0 + 0.05 * i as f32, -1.0 + 0.05 * j as f32))
        })
        .collect()
}

#[test]
fn a_grazing_ray_keeps_a_wall_and_a_piercing_ray_clears_it() {
    let mut map = MultiResMap::new(small_config());
    let pts = wall(2.1);
    for id in 0..3 {
        map.integrate(&scan(Vector3::zeros(), &pts, id));
    }
    let key = map.cell_key(0, &Vector3::new(2.1, 0.2, 0.2));
    let before = map.log_odds(0, key).expect("wall observed");
    assert!(map.surfel(0, key).is_some());
    // Parallel to the wall, 0.3 m in front of it, through the wall's cells.
    let grazing = [Vector3::new(2.4f32, 3.0, 0.2)];
    map.integrate(&scan(Vector3::new(2.4, -3.0, 0.2), &grazing, 3));
    assert_eq!(
        map.log_odds(0, key),
        Some(before),
        "grazing ray cleared the wall"
    );
    // Straight through the wall to a point behind it.
    let behind = [Vector3::new(3.9f32, 0.2, 0.2)];
    map.integrate(&scan(Vector3::new(0.0, 0.2, 0.2), &behind, 4));
    assert!(
        map.log_odds(0, key).unwrap() < before,
        "piercing ray did not clear"
    );
    map.assert_well_formed();
}

#[test]
fn no_return_beams_clear_up_to_the_configured_range() {
    let mut map = MultiResMap::new(small_config());
    let dirs = [Vector3::new(0.0f32, 0.0, 1.0)];
    map.integrate(&ScanUpdate {
        no_return_dirs: &dirs,
        ..scan(Vector3::new(0.1, 0.1, 0.1), &[], 0)
    });
    for z in [0.6, 3.2, 9.0] {
        let k = map.cell_key(2, &Vector3::new(0.1, 0.1, z));
        assert!(map.log_odds(2, k).expect("cleared") < 0.0, "z = {z}");
    }
    let k = map.cell_key(2, &Vector3::new(0.1, 0.1, 13.0));
    assert_eq!(map.log_odds(2, k), None, "beyond the no-return range");
}

#[test]
fn ray_casting_off_leaves_occupancy_unknown() {
    let mut map = MultiResMap::new(small_config());
    let pts = wall(2.1);
    map.integrate(&ScanUpdate {
        ray_cast: false,
        ..scan(Vector3::zeros(), &pts, 0)
    });
    let key = map.cell_key(0, &Vector3::new(2.1, 0.2, 0.2));
    assert!(!map.cell_points(0, key).is_empty());
    assert_eq!(map.log_odds(0, key), None);
}

#[test]
fn log_odds_decay_towards_unknown_with_the_half_life() {
    let mut config = small_config();
    config.occupancy.decay_half_life_secs = Some(1.0);
    let mut map = MultiResMap::new(config);
    let pts = wall(2.1);
    map.integrate(&scan(Vector3::zeros(), &pts, 0));
    let key = map.cell_key(0, &Vector3::new(2.1, 0.2, 0.2));
    let before = map.log_odds(0, key).expect("observed");
    // Two seconds later, a scan that does not touch the wall.
    let elsewhere = [Vector3::new(-2.0f32, -2.0, -2.0)];
    map.integrate(&scan(Vector3::new(-1.0, -1.0, -1.0), &elsewhere, 2));
    let after = map.log_odds(0, key).expect("still observed");
    assert!((after - before * 0.25).abs() < 1e-6, "{before} -> {after}");
}

#[test]
fn cells_entering_a_fine_level_inherit_points_and_occupancy_from_the_coarser_level() {
    let mut map = MultiResMap::new(small_config());
    // A wall at x = 6.1 m: outside level 0 (±4 m), inside level 1 (±8 m). The coarse cells keep
    // their newest points, which lie at y > 0.5 (the wall is sampled with y outermost).
    let pts = wall(6.1);
    for id in 0..3 {
        map.integrate(&scan(Vector3::zeros(), &pts, id));
    }
    let on_wall = Vector3::new(6.1, 0.8, 0.2);
    let in_front = Vector3::new(5.2, 0.2, 0.2);
    assert!(!map.contains_key(0, map.cell_key(0, &on_wall)));
    map.recentre(&Vector3::new(3.0, 0.0, 0.0));
    map.assert_well_formed();
    let (k0, k1) = (map.cell_key(0, &on_wall), map.cell_key(1, &on_wall));
    assert!(map.contains_key(0, k0), "the wall entered level 0");
    let fine: Vec<_> = map.cell_points(0, k0).iter().map(|r| r.point).collect();
    let coarse_in_fine: Vec<_> = map
        .cell_points(1, k1)
        .iter()
        .filter(|r| map.cell_key(0, &r.position()) == k0)
        .map(|r| r.point)
        .collect();
    assert!(!fine.is_empty());
    assert_eq!(fine, coarse_in_fine);
    assert_eq!(map.log_odds(0, k0), map.log_odds(1, k1));
    assert!(map.log_odds(0, k0).unwrap() > 0.0);
    let (f0, f1) = (map.cell_key(0, &in_front), map.cell_key(1, &in_front));
    assert!(map.log_odds(1, f1).unwrap() < 0.0);
    assert_eq!(
        map.log_odds(0, f0),
        map.log_odds(1, f1),
        "free space is inherited"
    );
}
