#![allow(clippy::unwrap_used)] // a benchmark that cannot set up fails loudly
#![allow(missing_docs)] // criterion_group! generates undocumented functions
//! Simulator speed: one full scan (every beam cast from its own pose), single thread.
//! Targets (issue 3): a 21,600-beam rotating-2D scan ≤ 5 ms, a 64 × 1024 scan ≤ 20 ms.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use egomap::sim::{OdometryModel, ScannerKind, ScannerModel, Simulation, Trajectory, World};

fn simulation(world: World, kind: ScannerKind, trajectory: Trajectory) -> Simulation {
    Simulation::new(
        world,
        ScannerModel::new(kind),
        trajectory,
        OdometryModel::default(),
        1,
    )
}

fn scans(c: &mut Criterion) {
    let mav = |name: &str| Trajectory::mav_flight(name, 1).expect("built-in world");
    let cases = [
        (
            "rotating2d_indoor_mav",
            simulation(World::indoor(), ScannerKind::Rotating2d, mav("indoor")),
        ),
        (
            "rotating2d_mixed_mav",
            simulation(World::mixed(), ScannerKind::Rotating2d, mav("mixed")),
        ),
        (
            "vlp16_outdoor_car",
            simulation(
                World::outdoor(),
                ScannerKind::Vlp16,
                Trajectory::ground_vehicle(1),
            ),
        ),
        (
            "os1_64_outdoor_car",
            simulation(
                World::outdoor(),
                ScannerKind::Os1_64,
                Trajectory::ground_vehicle(1),
            ),
        ),
        (
            "os1_64_indoor_mav",
            simulation(World::indoor(), ScannerKind::Os1_64, mav("indoor")),
        ),
    ];
    let mut group = c.benchmark_group("sim_scan");
    for (name, sim) in &cases {
        let mut k = 0u64;
        group.bench_function(*name, |b| {
            b.iter(|| {
                // Cycle through 20 scan stamps of the first 10 s.
                k = (k + 1) % 20;
                let period = sim.scanner().scan_period_secs();
                black_box(sim.scan_at(k as f64 * period, k))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, scans);
criterion_main!(benches);
