//! Inserting points: where they land, statistics, surfels and bad input.

use egomap::map::{MapConfig, MultiResMap, ScanRejection, ScanUpdate};
use nalgebra::Vector3;

use super::{random_points, rng, scan, small_config};

#[test]
fn every_point_is_found_in_its_cell_at_every_level_that_holds_it() {
    let mut map = MultiResMap::new(small_config());
    let mut r = rng(1);
    let points = random_points(&mut r, Vector3::zeros(), 17.0, 3000);
    let report = map.integrate(&ScanUpdate {
        ray_cast: false,
        ..scan(Vector3::zeros(), &points, 7)
    });
    map.assert_well_formed();
    let mut outside = 0;
    for p in &points {
        let q = p.cast::<f64>();
        let mut found_somewhere = false;
        for level in 0..map.num_levels() {
            let key = map.cell_key(level, &q);
            let found = map
                .cell_points(level, key)
                .iter()
                .any(|r| r.point == [p.x, p.y, p.z]);
            assert_eq!(
                found,
                map.contains_key(level, key),
                "level {level} point {p:?}"
            );
            found_somewhere |= found;
        }
        outside += usize::from(!found_somewhere);
    }
    assert_eq!(report.dropped_outside_map, outside);
    assert_eq!(report.inserted + outside, points.len());
}

#[test]
fn a_planar_patch_gives_a_valid_surfel_with_its_normal() {
    let config = small_config();
    // One scan inserts at most `scan_points_per_cell` of its 400 points into the cell.
    let cap = config.scan_points_per_cell.min(config.points_per_cell) as u32;
    let mut map = MultiResMap::new(config);
    let points: Vec<Vector3<f32>> = (0..20)
        .flat_map(|i| {
            (0..20).map(move |j| Vector3::new(1.0 + 0.02 * i as f32, 1.0 + 0.02 * j as f32, 1.2))
        })
        .collect();
    map.integrate(&scan(Vector3::zeros(), &points, 1));
    let key = map.cell_key(0, &Vector3::new(1.2, 1.2, 1.2));
    let s = map.surfel(0, key).expect("valid surfel");
    assert!(s.normal.z.abs() > 0.999);
    assert_eq!(s.count, cap.min(points.len() as u32));
    assert!(map.surfel(0, [100, 100, 100]).is_none());
    map.assert_well_formed();
}

#[test]
fn statistics_equal_recomputation_after_many_evictions() {
    let config = MapConfig {
        points_per_cell: 16,
        ..small_config()
    };
    let mut map = MultiResMap::new(config);
    let mut r = rng(2);
    for id in 0..200 {
        let points = random_points(&mut r, Vector3::new(0.3, -0.4, 0.2), 1.5, 500);
        map.integrate(&ScanUpdate {
            ray_cast: false,
            ..scan(Vector3::zeros(), &points, id)
        });
    }
    map.assert_well_formed();
    let key = map.cell_key(0, &Vector3::new(0.3, -0.4, 0.2));
    let newest = map.cell_points(0, key);
    assert_eq!(newest.len(), 16);
    assert!(
        newest.iter().all(|p| p.scan_id >= 190),
        "the buffer keeps the newest points"
    );
}

#[test]
fn bad_points_are_dropped_and_counted() {
    let mut map = MultiResMap::new(small_config());
    let points = vec![
        Vector3::new(1.0, 1.0, 1.0),
        Vector3::new(f32::NAN, 0.0, 0.0),
        Vector3::new(0.0, f32::INFINITY, 0.0),
        Vector3::new(31.0, 0.0, 0.0),
        Vector3::new(25.0, 0.0, 0.0),
    ];
    let dirs = [Vector3::new(0.0, 0.0, 0.0), Vector3::new(1.0, 0.0, 0.0)];
    let report = map.integrate(&ScanUpdate {
        no_return_dirs: &dirs,
        ..scan(Vector3::zeros(), &points, 1)
    });
    assert_eq!(report.rejected, None);
    assert_eq!(report.inserted, 1);
    assert_eq!(report.dropped_non_finite, 2);
    assert_eq!(report.dropped_beyond_range, 1);
    assert_eq!(report.dropped_outside_map, 1);
    assert_eq!(report.dropped_no_returns, 1);
    assert_eq!(report.dropped(), 5);
    map.assert_well_formed();
}

#[test]
fn bad_scans_are_refused_and_leave_the_map_unchanged() {
    let mut map = MultiResMap::new(small_config());
    let mut r = rng(3);
    let points = random_points(&mut r, Vector3::zeros(), 3.0, 500);
    map.integrate(&scan(Vector3::zeros(), &points, 10));
    let before = (map.points_unsorted(0), map.points_unsorted(2));
    let nan_origin = Vector3::new(f64::NAN, 0.0, 0.0);
    let cases = [
        (scan(Vector3::zeros(), &points, 9), "stale"),
        (scan(nan_origin, &points, 11), "origin"),
        (scan(Vector3::zeros(), &[], 12), "empty"),
        (
            ScanUpdate {
                stamp_secs: f64::NAN,
                ..scan(Vector3::zeros(), &points, 13)
            },
            "stamp",
        ),
    ];
    for (update, what) in cases {
        let report = map.integrate(&update);
        let expected = match what {
            "stale" => ScanRejection::StaleStamp {
                stamp: 9.0,
                last: 10.0,
            },
            "origin" => ScanRejection::NonFiniteOrigin,
            "empty" => ScanRejection::Empty,
            _ => ScanRejection::NonFiniteStamp,
        };
        assert_eq!(report.rejected, Some(expected), "{what}");
        assert_eq!(report.inserted, 0);
    }
    assert_eq!((map.points_unsorted(0), map.points_unsorted(2)), before);
    map.assert_well_formed();
}

#[test]
fn clear_box_forgets_the_cells_it_touches_and_clear_forgets_all() {
    let mut map = MultiResMap::new(small_config());
    let mut r = rng(4);
    let points = random_points(&mut r, Vector3::zeros(), 3.0, 2000);
    map.integrate(&scan(Vector3::zeros(), &points, 1));
    let (lo, hi) = (Vector3::new(0.1, 0.1, 0.1), Vector3::new(1.9, 1.9, 1.9));
    map.clear_box(&lo, &hi);
    map.assert_well_formed();
    for level in 0..map.num_levels() {
        for p in map.points_unsorted(level) {
            let k = map.cell_key(level, &p.position());
            let (kl, kh) = (map.cell_key(level, &lo), map.cell_key(level, &hi));
            assert!(
                (0..3).any(|a| k[a] < kl[a] || k[a] > kh[a]),
                "level {level}: {p:?} survived"
            );
        }
    }
    assert!(!map.is_empty());
    map.clear();
    assert!(map.is_empty());
    map.assert_well_formed();
}

#[test]
fn neighbourhood_inside_is_the_window_minus_its_border() {
    let map = MultiResMap::new(small_config());
    let m = map.level_min_key(1);
    assert!(map.neighbourhood_inside(1, [m[0] + 1, m[1] + 1, m[2] + 1]));
    assert!(map.neighbourhood_inside(1, [m[0] + 14, m[1] + 14, m[2] + 14]));
    assert!(!map.neighbourhood_inside(1, [m[0], m[1] + 5, m[2] + 5]));
    assert!(!map.neighbourhood_inside(1, [m[0] + 5, m[1] + 15, m[2] + 5]));
    assert!(!map.neighbourhood_inside(7, [0, 0, 0]));
}

mod garbage {
    use egomap::map::{MultiResMap, ScanUpdate};
    use nalgebra::Vector3;
    use proptest::prelude::*;

    use super::super::small_config;

    fn coord() -> impl Strategy<Value = f32> {
        prop_oneof![
            Just(f32::NAN),
            Just(f32::INFINITY),
            Just(f32::NEG_INFINITY),
            Just(1e30f32),
            Just(-3e9f32),
            -40.0f32..40.0,
        ]
    }

    fn origin() -> impl Strategy<Value = f64> {
        prop_oneof![
            Just(f64::NAN),
            Just(1e12),
            Just(-2e9),
            -1e5f64..1e5,
            -10.0f64..10.0
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 128, rng_seed: proptest::test_runner::RngSeed::Fixed(3), ..ProptestConfig::default() })]

        #[test]
        fn garbage_input_never_panics_nor_corrupts_the_map(
            scans in prop::collection::vec(
                (prop::collection::vec((coord(), coord(), coord()), 0..40), (origin(), origin(), origin()), -5.0f64..5.0),
                1..6,
            )
        ) {
            let mut map = MultiResMap::new(small_config());
            for (id, (pts, (ox, oy, oz), stamp)) in scans.iter().enumerate() {
                let points: Vec<Vector3<f32>> = pts.iter().map(|&(x, y, z)| Vector3::new(x, y, z)).collect();
                let origin = Vector3::new(*ox, *oy, *oz);
                map.recentre(&origin);
                let dirs = points.clone();
                let report = map.integrate(&ScanUpdate {
                    origin,
                    points: &points,
                    no_return_dirs: &dirs,
                    scan_id: id as u32,
                    stamp_secs: *stamp,
                    ray_cast: true,
                });
                if report.rejected.is_none() {
                    prop_assert_eq!(report.inserted + report.dropped_non_finite + report.dropped_beyond_range + report.dropped_outside_map, points.len());
                }
                map.assert_well_formed();
                let view = map.view();
                for p in &points {
                    let q = p.cast::<f64>();
                    view.occupancy(&q);
                    view.nearest_obstacle(&q, 3.0);
                    view.raycast(&origin, &q, 30.0);
                    view.check_path(&[origin, q], 0.5);
                }
            }
        }
    }
}
