//! Map benchmarks (criterion, single thread): insertion, scan updates with ray casting, shift
//! versus clear, view creation and queries; memory after 100 real scans is printed first.
//! Times are the benchmark thread's CPU time (see `map/cpu_time.rs`).
#![allow(clippy::unwrap_used)] // a benchmark that cannot set up fails loudly

#[path = "map/cpu_time.rs"]
mod cpu_time;
#[path = "map/data.rs"]
mod data;

use std::hint::black_box;

use criterion::measurement::Measurement;
use criterion::{BatchSize, BenchmarkId, Criterion, Throughput};
use egomap::Config;
use egomap::map::{CastMode, MapConfig, MultiResMap, ScanUpdate};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn profile(name: &str) -> MapConfig {
    let path = format!("{}/config/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).expect("shipped profile");
    Config::from_toml_str(&text).expect("valid profile").map
}

fn update(
    points: &[Vector3<f32>],
    origin: Vector3<f64>,
    id: u32,
    ray_cast: bool,
) -> ScanUpdate<'_> {
    ScanUpdate {
        origin,
        points,
        no_return_dirs: &[],
        scan_id: id,
        stamp_secs: f64::from(id) * 0.5,
        ray_cast,
    }
}

fn kitti() -> Vec<Vec<Vector3<f32>>> {
    let dir = data::data_dir("kitti_labelled_pair");
    ["000000.bin", "000001.bin"]
        .iter()
        .map(|n| data::read_xyz_bin(&dir.join(n)))
        .collect()
}

/// A map after `scans` updates: the KITTI pair alternately, moving 0.69 m forward each scan.
fn car_map(scans: u32, clouds: &[Vec<Vector3<f32>>]) -> MultiResMap {
    car_map_with(profile("car"), scans, clouds)
}

fn car_map_with(config: MapConfig, scans: u32, clouds: &[Vec<Vector3<f32>>]) -> MultiResMap {
    let mut map = MultiResMap::new(config);
    for id in 0..scans {
        let shift = Vector3::new(0.69 * id as f32, 0.0, 0.0);
        let pts: Vec<Vector3<f32>> = clouds[id as usize % 2].iter().map(|p| p + shift).collect();
        let origin = shift.cast::<f64>();
        map.recentre(&origin);
        map.integrate(&update(&pts, origin, id, true));
    }
    map
}

/// A map after `scans` updates of the synthetic rotating-2D scan along a path through the hall.
fn mav_map(scans: u32) -> MultiResMap {
    let mut map = MultiResMap::new(profile("mav"));
    for id in 0..scans {
        let origin = Vector3::new(
            -8.0 + 0.16 * f64::from(id),
            0.3 * (f64::from(id) * 0.1).sin(),
            1.0,
        );
        let pts = data::rotating_2d_scan(&origin);
        map.recentre(&origin);
        map.integrate(&update(&pts, origin, id, true));
    }
    map
}

/// BALM's real indoor frames (18, cycled with their poses) into the MAV profile.
fn balm_map(scans: u32) -> Option<MultiResMap> {
    let dir = data::data_dir("balm_realworld");
    let poses = data::read_balm_poses(&dir.join("alidarPose.csv"));
    let frames: Vec<Vec<Vector3<f32>>> = (24..42)
        .map(|i| data::read_pcd_binary(&dir.join(format!("full{i}.pcd"))))
        .collect();
    if poses.len() < 42 || frames.iter().any(Vec::is_empty) {
        return None;
    }
    let mut map = MultiResMap::new(profile("mav"));
    for id in 0..scans {
        let i = id as usize % frames.len();
        let pose = poses[24 + i];
        let pts: Vec<Vector3<f32>> = frames[i]
            .iter()
            .map(|p| {
                pose.transform_point(&p.cast::<f64>().into())
                    .coords
                    .cast::<f32>()
            })
            .collect();
        let origin = pose.translation.vector;
        map.recentre(&origin);
        map.integrate(&update(&pts, origin, id, true));
    }
    Some(map)
}

fn print_memory(name: &str, map: &MultiResMap) {
    let live: usize = (0..map.num_levels()).map(|l| map.allocated_cells(l)).sum();
    let m = map.memory();
    println!(
        "memory {name}: {:.1} MB total = cells {:.1} MB ({} in slabs, {live} live, {} B per cell) + dense {:.1} MB + scratch {:.1} MB",
        m.total() as f64 / 1e6,
        m.cells as f64 / 1e6,
        m.slab_cells,
        m.bytes_per_cell(),
        m.dense as f64 / 1e6,
        m.scratch as f64 / 1e6,
    );
}

fn memory_report(clouds: &[Vec<Vector3<f32>>]) {
    print_memory("car profile, 100 KITTI scans", &car_map(100, clouds));
    print_memory(
        "MAV profile, 100 synthetic rotating-2D scans",
        &mav_map(100),
    );
    if let Some(map) = balm_map(100) {
        print_memory("MAV profile, 100 BALM real frames", &map);
    }
}

fn bench_insert<M: Measurement>(c: &mut Criterion<M>, clouds: &[Vec<Vector3<f32>>]) {
    let mut g = c.benchmark_group("insert_no_raycast");
    let scan = data::rotating_2d_scan(&Vector3::new(0.0, 0.0, 1.0));
    for (name, cfg, pts) in [
        ("mav_21600", profile("mav"), &scan),
        ("car_kitti_124k", profile("car"), &clouds[0]),
    ] {
        let mut map = MultiResMap::new(cfg);
        let mut id = 0;
        g.throughput(Throughput::Elements(pts.len() as u64));
        g.bench_function(name, |b| {
            b.iter(|| {
                id += 1;
                black_box(map.integrate(&update(pts, Vector3::zeros(), id, false)));
            })
        });
    }
    g.finish();
}

fn bench_scan_update<M: Measurement>(c: &mut Criterion<M>, clouds: &[Vec<Vector3<f32>>]) {
    let mut g = c.benchmark_group("scan_update_raycast");
    g.sample_size(20);
    let origin = Vector3::new(0.0, 0.0, 1.0);
    let scan = data::rotating_2d_scan(&origin);
    let cases = [
        (
            "mav_21600",
            profile("mav"),
            &scan,
            origin,
            CastMode::PerEndCell,
        ),
        (
            "mav_21600_naive_per_point",
            profile("mav"),
            &scan,
            origin,
            CastMode::PerPoint,
        ),
        (
            "car_kitti_124k",
            profile("car"),
            &clouds[0],
            Vector3::zeros(),
            CastMode::PerEndCell,
        ),
    ];
    for (name, cfg, pts, o, mode) in cases {
        let mut map = MultiResMap::new(cfg);
        let mut id = 0;
        g.bench_function(name, |b| {
            b.iter(|| {
                id += 1;
                black_box(map.integrate_with(&update(pts, o, id, true), mode));
            })
        });
    }
    g.finish();
}

/// Shift by one step against a full clear, for N = 16, 32, 64: the shift touches the border
/// (∝ N²), the clear every slot (∝ N³).
fn bench_shift<M: Measurement>(c: &mut Criterion<M>, clouds: &[Vec<Vector3<f32>>]) {
    let mut g = c.benchmark_group("shift_vs_clear");
    for n in [16usize, 32, 64] {
        let config = MapConfig {
            cells_per_axis: n,
            ..profile("car")
        };
        let map = car_map_with(config, 4, clouds);
        // Just past level 0's shift step (2 cells = 1 m) from its centre along x.
        let target = map.centre() + Vector3::new(1.01, 0.0, 0.0);
        let mut moved = map.clone();
        moved.recentre(&target);
        let shifted: Vec<usize> = (0..map.num_levels())
            .filter(|&l| moved.level_min_key(l) != map.level_min_key(l))
            .collect();
        println!("shift_vs_clear/recentre_one_step/{n}: shifts levels {shifted:?}");
        // Outputs are returned so that dropping the map is not timed.
        g.bench_with_input(BenchmarkId::new("recentre_one_step", n), &map, |b, map| {
            b.iter_batched(
                || map.clone(),
                |mut m| {
                    m.recentre(&target);
                    m
                },
                BatchSize::LargeInput,
            )
        });
        g.bench_with_input(BenchmarkId::new("clear_all", n), &map, |b, map| {
            b.iter_batched(
                || map.clone(),
                |mut m| {
                    m.clear();
                    m
                },
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();
}

fn bench_queries<M: Measurement>(c: &mut Criterion<M>, name: &str, map: &MultiResMap) {
    let mut g = c.benchmark_group(format!("queries_{name}"));
    g.bench_function("view", |b| b.iter(|| black_box(map.view())));
    let view = map.view();
    let mut r = ChaCha8Rng::seed_from_u64(5);
    let (lo, hi) = map.level_bounds(0);
    let probes: Vec<Vector3<f64>> = (0..4096)
        .map(|_| {
            Vector3::new(
                r.random_range(lo.x..hi.x),
                r.random_range(lo.y..hi.y),
                r.random_range(-1.0..2.0),
            )
        })
        .collect();
    let dirs: Vec<Vector3<f64>> = (0..4096)
        .map(|_| {
            Vector3::new(
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
                r.random_range(-0.3..0.3),
            )
            .normalize()
        })
        .collect();
    let mut i = 0;
    let mut next = || {
        i = (i + 1) % probes.len();
        i
    };
    g.bench_function("occupancy", |b| {
        b.iter(|| black_box(view.occupancy(&probes[next()])))
    });
    g.bench_function("nearest_2m", |b| {
        b.iter(|| black_box(view.nearest_obstacle(&probes[next()], 2.0)))
    });
    g.bench_function("nearest_10m", |b| {
        b.iter(|| black_box(view.nearest_obstacle(&probes[next()], 10.0)))
    });
    g.bench_function("raycast_20m", |b| {
        b.iter(|| {
            let k = next();
            black_box(view.raycast(&probes[k], &dirs[k], 20.0))
        })
    });
    g.finish();
}

/// The per-point transforms of the pipeline on a KITTI scan: deskew with a constant-velocity
/// motion over 0.1 s, and sensor → world.
fn bench_points(c: &mut Criterion<impl Measurement>, clouds: &[Vec<Vector3<f32>>]) {
    use egomap::math::{Twist, se3};
    use egomap::pipeline::deskew::{ScanMotion, transform_points};
    let cloud = &clouds[0];
    let points: Vec<egomap::ScanPoint> = cloud
        .iter()
        .enumerate()
        .map(|(i, p)| egomap::ScanPoint {
            time_offset_secs: 0.1 * i as f32 / cloud.len() as f32,
            ..egomap::ScanPoint::at(p.x, p.y, p.z)
        })
        .collect();
    let motion = ScanMotion::constant_velocity(&Twist::new(10.0, 0.5, 0.1, 0.01, 0.02, 0.3), 0.1);
    let pose = se3::exp(&Twist::new(120.0, -40.0, 3.0, 0.05, -0.02, 1.2));
    let deskewed = motion.deskew(&points);
    let mut g = c.benchmark_group("points");
    g.throughput(Throughput::Elements(points.len() as u64));
    g.bench_function("deskew", |b| b.iter(|| black_box(motion.deskew(&points))));
    g.bench_function("to_world", |b| {
        b.iter(|| black_box(transform_points(&pose, &deskewed)))
    });
    g.finish();
}

fn main() {
    let clouds = kitti();
    if clouds.iter().any(Vec::is_empty) {
        eprintln!("SKIPPED: the KITTI scans are missing (set EGOMAP_TEST_DATA)");
        return;
    }
    if std::env::var_os("EGOMAP_BENCH_NO_MEMORY").is_none() {
        memory_report(&clouds);
    }
    let mut c = Criterion::default()
        .with_measurement(cpu_time::ThreadCpuTime::default())
        .without_plots()
        .configure_from_args();
    bench_points(&mut c, &clouds);
    bench_insert(&mut c, &clouds);
    bench_scan_update(&mut c, &clouds);
    bench_shift(&mut c, &clouds);
    bench_queries(&mut c, "car_kitti", &car_map(10, &clouds));
    bench_queries(&mut c, "mav_hall", &mav_map(20));
    c.final_summary();
}
