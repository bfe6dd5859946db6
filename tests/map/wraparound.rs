//! Wrap-around (ring addressing) against a flat model: after any sequence of inserts and
//! shifts, every level holds exactly the points a list of world positions says it should.

use egomap::map::{MapConfig, MultiResMap, ScanUpdate};
use nalgebra::Vector3;
use proptest::prelude::*;

use super::small_config;

#[derive(Clone, Debug)]
enum Op {
    /// Points relative to the current centre (m).
    Insert(Vec<(f32, f32, f32)>),
    /// Move the robot by this much (m).
    Move(f64, f64, f64),
}

fn op() -> impl Strategy<Value = Op> {
    let coord = -18.0f32..18.0;
    let pts = prop::collection::vec((coord.clone(), coord.clone(), coord), 1..60);
    let step = -12.0f64..12.0;
    prop_oneof![
        pts.prop_map(Op::Insert),
        (step.clone(), step.clone(), step).prop_map(|(x, y, z)| Op::Move(x, y, z)),
        (-80.0f64..80.0).prop_map(|x| Op::Move(x, 0.0, 0.0)),
    ]
}

/// The model: per level, the points it must hold.
struct Model {
    levels: Vec<Vec<[f32; 3]>>,
}

fn in_window(map: &MultiResMap, level: usize, min: [i32; 3], p: &[f32; 3]) -> bool {
    let k = map.cell_key(level, &Vector3::new(p[0], p[1], p[2]).cast());
    let n = map.config().cells_per_axis as i32;
    (0..3).all(|a| k[a] >= min[a] && k[a] < min[a] + n)
}

impl Model {
    fn insert(&mut self, map: &MultiResMap, p: [f32; 3]) {
        for (i, l) in self.levels.iter_mut().enumerate() {
            if in_window(map, i, map.level_min_key(i), &p) {
                l.push(p);
            }
        }
    }

    /// Coarsest first: drop what left, refill newly exposed cells from the coarser level.
    fn shift(&mut self, map: &MultiResMap, old: &[[i32; 3]]) {
        for i in (0..self.levels.len()).rev() {
            let new = map.level_min_key(i);
            self.levels[i].retain(|p| in_window(map, i, new, p));
            if i + 1 < self.levels.len() {
                let refill: Vec<[f32; 3]> = self.levels[i + 1]
                    .iter()
                    .filter(|p| in_window(map, i, new, p) && !in_window(map, i, old[i], p))
                    .copied()
                    .collect();
                self.levels[i].extend(refill);
            }
        }
    }
}

fn sorted(mut v: Vec<[f32; 3]>) -> Vec<[u32; 3]> {
    let mut out: Vec<[u32; 3]> = v.drain(..).map(|p| p.map(f32::to_bits)).collect();
    out.sort_unstable();
    out
}

fn run(ops: &[Op]) {
    let config = MapConfig {
        points_per_cell: 4096,
        max_range_m: 200.0,
        ..small_config()
    };
    let mut map = MultiResMap::new(config);
    let mut model = Model {
        levels: vec![Vec::new(); map.num_levels()],
    };
    let mut robot = Vector3::zeros();
    for (id, op) in ops.iter().enumerate() {
        match op {
            Op::Insert(pts) => {
                let pts: Vec<Vector3<f32>> = pts
                    .iter()
                    .map(|&(x, y, z)| (robot + Vector3::new(x, y, z).cast::<f64>()).cast::<f32>())
                    .collect();
                pts.iter().for_each(|p| model.insert(&map, [p.x, p.y, p.z]));
                map.integrate(&ScanUpdate {
                    origin: robot,
                    points: &pts,
                    no_return_dirs: &[],
                    scan_id: id as u32,
                    stamp_secs: id as f64,
                    ray_cast: id % 2 == 0,
                });
            }
            Op::Move(x, y, z) => {
                robot += Vector3::new(*x, *y, *z);
                let old: Vec<[i32; 3]> = (0..map.num_levels())
                    .map(|i| map.level_min_key(i))
                    .collect();
                map.recentre(&robot);
                model.shift(&map, &old);
                for i in 0..map.num_levels() {
                    let step = 2.0 * map.cell_size(i) + 1e-9;
                    let (lo, hi) = map.level_bounds(i);
                    let c = (lo + hi) * 0.5;
                    assert!(
                        (c - robot).amax() <= step,
                        "level {i} centre {c:?} robot {robot:?}"
                    );
                }
            }
        }
        map.assert_well_formed();
        for (i, expected) in model.levels.iter().enumerate() {
            let got: Vec<[f32; 3]> = map.points_unsorted(i).iter().map(|r| r.point).collect();
            assert_eq!(
                sorted(got),
                sorted(expected.clone()),
                "level {i} after op {id}: {op:?}"
            );
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, rng_seed: proptest::test_runner::RngSeed::Fixed(7), ..ProptestConfig::default() })]

    #[test]
    fn shifts_keep_every_point_inside_and_nothing_outside(ops in prop::collection::vec(op(), 1..25)) {
        run(&ops);
    }
}

#[test]
fn walking_in_small_steps_around_a_loop_keeps_the_model() {
    let mut ops = Vec::new();
    for i in 0..80 {
        let a = f64::from(i) * 0.15;
        ops.push(Op::Insert(vec![
            (1.0, 2.0, 0.5),
            (-3.0, 0.25, 1.0),
            (6.0, -7.0, -1.0),
        ]));
        ops.push(Op::Move(0.9 * a.cos(), 0.9 * a.sin(), 0.1));
    }
    run(&ops);
}
