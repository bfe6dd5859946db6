//! The allocentric layer, single thread (`cargo bench --no-default-features --bench slam`):
//! - `optimise/N`: Levenberg–Marquardt on a pose graph of N keyframes (a 1 m-spaced path
//!   round a circle, twice, with loop edges between the laps), from an estimate whose yaw
//!   drifted by 30° over the path; 600 keyframes is a 10-minute flight at 1 m/s with a keyframe a
//!   metre;
//! - `register_keyframes`: one loop-candidate registration (target surfels, registration,
//!   verification) between two keyframes of the simulated indoor flight 12 scans apart; the
//!   memory of a keyframe is printed.
#![allow(clippy::unwrap_used)] // a benchmark that cannot set up fails loudly
#![allow(missing_docs)] // criterion_group! generates an undocumented function

use criterion::{BatchSize, BenchmarkId, Criterion, criterion_group, criterion_main};
use egomap::Config;
use egomap::math::{Pose, Twist, se3};
use egomap::pipeline::LocalMapper;
use egomap::sim::{OdometryModel, ScannerKind, ScannerModel, Simulation, Trajectory, World};
use egomap::slam::edge::{information_of, isotropic_covariance};
use egomap::slam::loops::register_keyframes;
use egomap::slam::{Edge, EdgeKind, Keyframe, OptimiseSettings, PoseGraph};

/// `n` keyframes 1 m apart on two laps of a circle; odometry edges, and a loop edge from each
/// second-lap keyframe (every 5th) to its first-lap twin.
fn graph(n: usize) -> PoseGraph {
    let lap = n / 2;
    let radius = lap as f64 / (2.0 * std::f64::consts::PI);
    let truth: Vec<Pose> = (0..n)
        .map(|k| {
            let a = k as f64 / radius;
            se3::exp(&Twist::new(
                radius * a.sin(),
                radius * (1.0 - a.cos()),
                0.0,
                0.0,
                0.0,
                a,
            ))
        })
        .collect();
    let info = information_of(&isotropic_covariance(0.03, 0.3f64.to_radians())).unwrap();
    let edge = |from: usize, to: usize, kind| Edge {
        from,
        to,
        from_from_to: truth[from].inverse() * truth[to],
        information: info,
        kind,
        active: true,
    };
    let bias = se3::exp(&Twist::new(
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        (30.0 / n as f64).to_radians(),
    ));
    let mut g = PoseGraph::new();
    g.add_node(truth[0]).unwrap();
    for k in 1..n {
        let e = edge(k - 1, k, EdgeKind::Odometry);
        let guess = g.poses()[k - 1] * e.from_from_to * bias;
        g.add_node_with_edge(guess, Some(e)).unwrap();
    }
    for k in (lap..n).step_by(5) {
        g.add_edge(edge(k - lap, k, EdgeKind::Loop)).unwrap();
    }
    g
}

fn optimise(c: &mut Criterion) {
    let settings = OptimiseSettings {
        max_iterations: 50,
        loop_kernel_scale: 3.0,
    };
    let mut group = c.benchmark_group("optimise");
    group.sample_size(10);
    for n in [100, 600, 2000] {
        let g = graph(n);
        let mut probe = g.clone();
        let report = probe.optimise(&settings).unwrap();
        println!(
            "optimise/{n}: {} edges, {} iterations, cost {:.3e} -> {:.3e}, converged {}",
            g.edges().len(),
            report.iterations,
            report.initial_cost,
            report.final_cost,
            report.converged
        );
        group.bench_with_input(BenchmarkId::from_parameter(n), &g, |b, g| {
            b.iter_batched(
                || g.clone(),
                |mut g| g.optimise(&settings).unwrap(),
                BatchSize::LargeInput,
            )
        });
    }
    group.finish();
}

fn register(c: &mut Criterion) {
    let config = Config::default();
    let sim = Simulation::new(
        World::indoor(),
        ScannerModel::new(ScannerKind::Rotating2d),
        Trajectory::mav_flight("indoor", 0).unwrap(),
        OdometryModel::default(),
        0,
    );
    let mut mapper = LocalMapper::new(&config);
    let mut keyframes = Vec::new();
    for (i, frame) in sim.frames(13.0).enumerate() {
        let estimate = mapper.process(&frame.scan, &frame.odom).unwrap();
        if i == 12 || i == 24 {
            let kf = Keyframe::capture(
                mapper.map(),
                estimate.stamp_secs,
                &estimate.world_from_sensor,
                &estimate.covariance,
                &config.slam,
            )
            .unwrap();
            println!(
                "keyframe at scan {i}: {} points, {:.0} KB",
                kf.points_in_keyframe.len(),
                kf.memory_bytes() as f64 / 1024.0
            );
            keyframes.push(kf);
        }
    }
    let (a, b) = (&keyframes[0], &keyframes[1]);
    let guess = a.world_from_keyframe.inverse() * b.world_from_keyframe;
    let mut group = c.benchmark_group("slam");
    group.sample_size(10);
    group.bench_function("register_keyframes", |bench| {
        bench.iter(|| register_keyframes(a, b, &guess, &config.map, &config.registration).unwrap())
    });
    group.finish();
}

criterion_group!(benches, optimise, register);
criterion_main!(benches);
