#![allow(clippy::unwrap_used)] // a benchmark that cannot set up fails loudly
#![allow(missing_docs)] // criterion_group! generates undocumented functions
//! The rotating-2D assembler: one half rotation of the simulated UTM-30LX (20 lines of 1080
//! beams, first echo) into a 3D scan, single thread. Target (issue 14): ≤ 20 µs a line.

use std::hint::black_box;

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use egomap::assembler::{Assembler, EchoSelection, LaserInput};
use egomap::sim::{
    LaserOptions, OdometryModel, ScannerKind, ScannerModel, Simulation, Trajectory, World,
    assembler_config,
};

fn half_rotation(c: &mut Criterion) {
    let sim = Simulation::new(
        World::mixed(),
        ScannerModel::new(ScannerKind::Rotating2d),
        Trajectory::mav_flight("mixed", 1).unwrap(),
        OdometryModel::default(),
        1,
    );
    let inputs = sim.laser_inputs(5.0, 10, &LaserOptions::default()).unwrap();
    let (lines, angles): (Vec<_>, Vec<_>) = inputs
        .into_iter()
        .map(|(_, i)| i)
        .partition(|i| matches!(i, LaserInput::Line(_)));
    let mut group = c.benchmark_group("assembler");
    group.throughput(Throughput::Elements(lines.len() as u64));
    for (name, echoes) in [
        ("half_rotation_first_echo", EchoSelection::First),
        ("half_rotation_all_echoes", EchoSelection::All),
    ] {
        let mut config = assembler_config(sim.scanner()).unwrap();
        config.echoes = echoes;
        let ready = || {
            let mut a = Assembler::new(config.clone()).unwrap();
            for angle in &angles {
                a.push(angle.clone()).unwrap();
            }
            (a, lines.clone())
        };
        group.bench_function(name, |b| {
            b.iter_batched(
                ready,
                |(mut a, lines)| {
                    for line in lines {
                        a.push(line).unwrap();
                    }
                    a.finish();
                    black_box(a.pop_scan())
                },
                BatchSize::LargeInput,
            );
        });
    }
    group.finish();
}

criterion_group!(benches, half_rotation);
criterion_main!(benches);
