//! Queries on a view equal brute force over all cells of random maps.

use egomap::map::{MapView, MultiResMap, OccupancyState, PathCheck, Unknown};
use nalgebra::Vector3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::{random_points, rng, room_points, scan, small_config};

/// A random map: a room, clutter, several origins and shifts.
fn random_map(seed: u64) -> (MultiResMap, ChaCha8Rng) {
    let mut r = rng(seed);
    let mut map = MultiResMap::new(small_config());
    for id in 0..6u32 {
        let origin = Vector3::new(r.random_range(-2.0..2.0), r.random_range(-2.0..2.0), 0.0);
        map.recentre(&origin);
        let mut pts = room_points(&mut r, Vector3::new(0.5, -0.5, 1.0), 9.0, 3000);
        for _ in 0..4 {
            let c = Vector3::new(
                r.random_range(-6.0..6.0),
                r.random_range(-6.0..6.0),
                r.random_range(-3.0..3.0),
            );
            pts.extend(random_points(&mut r, c, 0.6, 150));
        }
        map.integrate(&scan(origin, &pts, id));
    }
    map.assert_well_formed();
    (map, r)
}

/// An obstacle cube: level, key, min and max corner.
type Cube = (usize, [i32; 3], Vector3<f64>, Vector3<f64>);

/// Effective obstacle cubes: occupied cells not inside the finer level's window.
fn obstacles(map: &MultiResMap) -> Vec<Cube> {
    let mut out = Vec::new();
    for level in 0..map.num_levels() {
        let s = map.cell_size(level);
        for c in map.occupied_cells(level) {
            if c.state != OccupancyState::Occupied {
                continue;
            }
            let (lo, hi) = (
                c.centre - Vector3::repeat(s / 2.0),
                c.centre + Vector3::repeat(s / 2.0),
            );
            if level > 0 {
                let (flo, fhi) = map.level_bounds(level - 1);
                if (0..3).all(|a| lo[a] >= flo[a] && hi[a] <= fhi[a]) {
                    continue;
                }
            }
            out.push((level, c.key, lo, hi));
        }
    }
    out
}

fn cube_distance(p: &Vector3<f64>, lo: &Vector3<f64>, hi: &Vector3<f64>) -> f64 {
    (p - p.sup(lo).inf(hi)).norm()
}

fn query_points(r: &mut ChaCha8Rng, n: usize) -> Vec<Vector3<f64>> {
    random_points(r, Vector3::zeros(), 22.0, n)
        .iter()
        .map(|p| p.cast())
        .collect()
}

#[test]
fn occupancy_equals_the_finest_level_holding_the_point() {
    let (map, mut r) = random_map(21);
    let view = map.view();
    let mut seen = [0usize; 4];
    for p in query_points(&mut r, 20_000) {
        let got = view.occupancy(&p);
        let level = (0..map.num_levels()).find(|&l| map.contains_key(l, map.cell_key(l, &p)));
        assert_eq!(got.level, level);
        let lo = level.and_then(|l| map.log_odds(l, map.cell_key(l, &p)));
        assert_eq!(got.log_odds, lo);
        let expected = match (level, lo) {
            (None, _) => OccupancyState::Outside,
            (Some(_), None) => OccupancyState::Unknown,
            (Some(_), Some(v)) if v > 0.0 => OccupancyState::Occupied,
            (Some(_), Some(v)) if v < 0.0 => OccupancyState::Free,
            _ => OccupancyState::Unknown,
        };
        assert_eq!(got.state, expected, "{p:?}");
        seen[expected as usize] += 1;
    }
    assert!(seen.iter().all(|&c| c > 50), "every state occurs: {seen:?}");
}

#[test]
fn nearest_obstacle_equals_brute_force() {
    let (map, mut r) = random_map(22);
    let view = map.view();
    let obs = obstacles(&map);
    assert!(obs.len() > 200);
    let mut found = 0;
    for (i, p) in query_points(&mut r, 3000).iter().enumerate() {
        let radius = [0.5, 2.0, 10.0][i % 3];
        let brute = obs
            .iter()
            .map(|(_, _, lo, hi)| cube_distance(p, lo, hi))
            .filter(|&d| d <= radius)
            .fold(None, |m: Option<f64>, d| Some(m.map_or(d, |m| m.min(d))));
        let got = view.nearest_obstacle(p, radius);
        assert_eq!(got.map(|g| g.distance), brute, "{p:?} r {radius}");
        if let Some(g) = got {
            found += 1;
            assert!(((g.point - p).norm() - g.distance).abs() < 1e-9);
            let on = obs
                .iter()
                .any(|(l, _, lo, hi)| *l == g.level && cube_distance(&g.point, lo, hi) < 1e-12);
            assert!(on, "the closest point lies on an obstacle of its level");
        }
    }
    assert!(found > 500);
}

#[test]
fn obstacles_in_box_equal_brute_force_sorted_and_truncated() {
    let (map, mut r) = random_map(23);
    let view = map.view();
    let obs = obstacles(&map);
    for _ in 0..200 {
        let a = query_points(&mut r, 2);
        let (min, max) = (a[0].inf(&a[1]), a[0].sup(&a[1]));
        let mut brute: Vec<(usize, [i32; 3])> = obs
            .iter()
            .filter(|(l, k, _, _)| {
                let (kl, kh) = (map.cell_key(*l, &min), map.cell_key(*l, &max));
                (0..3).all(|i| k[i] >= kl[i] && k[i] <= kh[i])
            })
            .map(|(l, k, _, _)| (*l, *k))
            .collect();
        brute.sort_unstable();
        let got: Vec<(usize, [i32; 3])> = view
            .obstacles_in_box(&min, &max, usize::MAX)
            .iter()
            .map(|o| (o.level, o.key))
            .collect();
        assert_eq!(got, brute);
        let few: Vec<(usize, [i32; 3])> = view
            .obstacles_in_box(&min, &max, 5)
            .iter()
            .map(|o| (o.level, o.key))
            .collect();
        assert_eq!(few, brute.iter().take(5).copied().collect::<Vec<_>>());
    }
}

/// Entry parameter of the ray into the box, if it enters within `t_max`.
fn ray_box(
    o: &Vector3<f64>,
    d: &Vector3<f64>,
    lo: &Vector3<f64>,
    hi: &Vector3<f64>,
    t_max: f64,
) -> Option<f64> {
    let (mut t0, mut t1) = (0.0f64, t_max);
    for a in 0..3 {
        let (ta, tb) = ((lo[a] - o[a]) / d[a], (hi[a] - o[a]) / d[a]);
        t0 = t0.max(ta.min(tb));
        t1 = t1.min(ta.max(tb));
    }
    (t0 <= t1).then_some(t0)
}

#[test]
fn raycast_equals_brute_force() {
    let (map, mut r) = random_map(24);
    let view = map.view();
    let obs = obstacles(&map);
    let mut hits = 0;
    for p in query_points(&mut r, 3000) {
        let d = Vector3::new(
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
        )
        .normalize();
        let brute = obs
            .iter()
            .filter_map(|(_, _, lo, hi)| ray_box(&p, &d, lo, hi, 20.0))
            .fold(None, |m: Option<f64>, t| Some(m.map_or(t, |m| m.min(t))));
        let got = view.raycast(&p, &d, 20.0);
        match (got, brute) {
            (None, None) => {}
            (Some(g), Some(b)) => {
                hits += 1;
                assert!(
                    (g.distance - b).abs() < 1e-6,
                    "{p:?} {d:?}: {} vs {b}",
                    g.distance
                );
                assert!((g.point - (p + d * g.distance)).norm() < 1e-9);
            }
            other => panic!("{p:?} {d:?}: {other:?}"),
        }
    }
    assert!(hits > 500);
}

/// The first sampled path length within `radius` of an obstacle.
fn sampled_first_contact(obs: &[Cube], w: &[Vector3<f64>], radius: f64, step: f64) -> Option<f64> {
    let mut travelled = 0.0;
    for s in w.windows(2) {
        let len = (s[1] - s[0]).norm();
        let n = (len / step).ceil() as usize;
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let x = s[0] + (s[1] - s[0]) * t;
            if obs
                .iter()
                .any(|(_, _, lo, hi)| cube_distance(&x, lo, hi) <= radius)
            {
                return Some(travelled + len * t);
            }
        }
        travelled += len;
    }
    None
}

#[test]
fn check_path_equals_dense_sampling() {
    let (map, mut r) = random_map(25);
    let view = map.view();
    let obs = obstacles(&map);
    let step = 0.002;
    let (mut clear, mut hit) = (0, 0);
    for i in 0..60 {
        let start = query_points(&mut r, 1)[0] * 0.15;
        let steps = random_points(&mut r, Vector3::zeros(), 1.0, 2);
        let w = [
            start,
            start + steps[0].cast(),
            start + (steps[0] + steps[1]).cast(),
        ];
        let radius = [0.1, 0.3, 0.6][i % 3];
        let brute = sampled_first_contact(&obs, &w, radius, step);
        match (view.check_path(&w, radius), brute) {
            (PathCheck::Clear, None) => clear += 1,
            (
                PathCheck::Collision {
                    point,
                    distance,
                    segment,
                },
                Some(b),
            ) => {
                hit += 1;
                assert!(
                    distance <= b + 1e-9 && distance >= b - step - 1e-9,
                    "{distance} vs {b}"
                );
                let d = obs
                    .iter()
                    .map(|(_, _, lo, hi)| cube_distance(&point, lo, hi))
                    .fold(f64::INFINITY, f64::min);
                assert!(d <= radius + 1e-6);
                assert!(segment < 2);
            }
            other => panic!("path {w:?} r {radius}: {other:?}"),
        }
    }
    assert!(clear > 3 && hit > 3, "clear {clear} hit {hit}");
}

#[test]
fn queries_outside_the_map_and_on_nonsense_answer_without_panicking() {
    let (map, _) = random_map(26);
    let view = map.view();
    let far = Vector3::new(1e6, 0.0, 0.0);
    assert_eq!(view.occupancy(&far).state, OccupancyState::Outside);
    assert_eq!(
        view.occupancy(&Vector3::new(f64::NAN, 0.0, 0.0)).state,
        OccupancyState::Outside
    );
    assert_eq!(view.nearest_obstacle(&far, 10.0), None);
    assert_eq!(view.nearest_obstacle(&Vector3::zeros(), f64::NAN), None);
    assert_eq!(
        view.raycast(&far, &Vector3::new(1.0, 0.0, 0.0), 100.0),
        None
    );
    assert_eq!(
        view.raycast(&Vector3::zeros(), &Vector3::zeros(), 10.0),
        None
    );
    assert_eq!(view.check_path(&[], 1.0), PathCheck::Clear);
    assert!(view.obstacles_in_box(&far, &(far * 2.0), 10).is_empty());
    let inside = view.obstacles_in_box(&Vector3::repeat(-40.0), &Vector3::repeat(40.0), 100_000);
    assert_eq!(inside.len(), obstacles(&map).len());
}

#[test]
fn a_view_is_send_sync_and_does_not_change_when_the_map_does() {
    fn send_sync<T: Send + Sync>(_: &T) {}
    let (mut map, mut r) = random_map(27);
    let view: MapView = map.view();
    send_sync(&view);
    let probe = query_points(&mut r, 500);
    let before = view.occupancy_batch(&probe);
    map.clear();
    assert_eq!(view.occupancy_batch(&probe), before);
    assert!(
        map.view()
            .occupancy_batch(&probe)
            .iter()
            .all(|o| o.log_odds.is_none())
    );
}

/// The first sampled `t` along the ray whose point blocks under `unknown=occupied`: occupied,
/// unknown, or outside the map (as `occupancy` answers it, the finest level holding the point).
fn sampled_first_blocking(
    view: &MapView,
    o: &Vector3<f64>,
    d: &Vector3<f64>,
    t_max: f64,
    step: f64,
) -> Option<f64> {
    let n = (t_max / step).ceil() as usize;
    (0..=n).map(|i| (i as f64 * step).min(t_max)).find(|&t| {
        let state = view.occupancy(&(o + d * t)).state;
        state != OccupancyState::Free
    })
}

#[test]
fn raycast_with_unknown_occupied_equals_dense_sampling() {
    let (map, mut r) = random_map(26);
    let view = map.view();
    let step = 1e-3;
    let (mut unknown_hits, mut outside_hits, mut occupied_hits) = (0, 0, 0);
    for p in query_points(&mut r, 400) {
        let d = Vector3::new(
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
        )
        .normalize();
        let brute = sampled_first_blocking(&view, &p, &d, 40.0, step);
        let got = view.raycast_with(&p, &d, 40.0, Unknown::Occupied);
        match (got, brute) {
            (None, None) => {}
            (Some(g), Some(b)) => {
                assert!(
                    g.distance <= b + 1e-9 && g.distance >= b - step - 1e-9,
                    "{p:?} {d:?}: {} vs sampled {b}",
                    g.distance
                );
                match g.state {
                    OccupancyState::Unknown => unknown_hits += 1,
                    OccupancyState::Outside => outside_hits += 1,
                    OccupancyState::Occupied => occupied_hits += 1,
                    OccupancyState::Free => panic!("a free cell stopped the ray"),
                }
                // Never further than the optimistic answer.
                if let Some(free) = view.raycast(&p, &d, 40.0) {
                    assert!(g.distance <= free.distance + 1e-9);
                }
            }
            other => panic!("{p:?} {d:?}: {other:?}"),
        }
    }
    assert!(
        unknown_hits > 20 && outside_hits > 5 && occupied_hits > 20,
        "unknown {unknown_hits} outside {outside_hits} occupied {occupied_hits}"
    );
}

#[test]
fn check_path_with_unknown_occupied_stops_at_unknown_space_and_the_map_edge() {
    let (map, mut r) = random_map(27);
    let view = map.view();
    let mut blocked_earlier = 0;
    for i in 0..60 {
        let a = query_points(&mut r, 1)[0] * 0.15;
        let b = a + random_points(&mut r, Vector3::zeros(), 1.0, 1)[0].cast::<f64>() * 8.0;
        let w = [a, b];
        let radius = [0.0, 0.1, 0.3][i % 3];
        let optimistic = view.check_path(&w, radius);
        let conservative = view.check_path_with(&w, radius, Unknown::Occupied);
        let along = |c: &PathCheck| match c {
            PathCheck::Clear => f64::INFINITY,
            PathCheck::Collision { distance, .. } => *distance,
        };
        assert!(along(&conservative) <= along(&optimistic) + 1e-9, "{w:?}");
        // Radius 0: the first sampled point of the segment that is not free bounds the contact.
        if radius == 0.0 {
            let len = (b - a).norm();
            let d = (b - a) / len;
            if let Some(t) = sampled_first_blocking(&view, &a, &d, len, 1e-3) {
                assert!(
                    along(&conservative) <= t + 1e-9,
                    "{w:?}: {conservative:?} vs {t}"
                );
            }
        }
        if along(&conservative) < along(&optimistic) {
            blocked_earlier += 1;
        }
    }
    assert!(blocked_earlier >= 3, "{blocked_earlier}");
    // A path that leaves the map collides where its sphere reaches the edge.
    let (lo, hi) = map.level_bounds(map.num_levels() - 1);
    let centre = (lo + hi) * 0.5;
    let out = Vector3::new(hi.x + 5.0, centre.y, centre.z);
    match view.check_path_with(&[centre, out], 0.5, Unknown::Occupied) {
        PathCheck::Collision { point, .. } => assert!(point.x <= hi.x - 0.5 + 1e-6, "{point:?}"),
        PathCheck::Clear => panic!("a path out of the map is clear under unknown=occupied"),
    }
}
