#![allow(clippy::unwrap_used)] // a benchmark that cannot set up fails loudly
#![allow(missing_docs)] // criterion_group! generates undocumented functions
//! The rotating-2D assembler, single thread, target (issue 14) ≤ 20 µs a line of 1080 beams:
//! - `half_rotation_*`: one half rotation of the simulated UTM-30LX (20 lines) into a 3D scan by
//!   a fresh assembler (its first scan: buffers grow as it goes);
//! - `steady_5s_first_echo`: 5 s of lines (200 lines, 10 scans) through one assembler, as a
//!   server runs it: each line a fresh allocation, freed once assembled (later scans reserve
//!   the size of the last).
//!
//! Throughput is in lines: criterion's `elem/s` inverted is the time a line. Times are the
//! benchmark thread's CPU time (see `map/cpu_time.rs`): the machine's cores are shared.

#[path = "map/cpu_time.rs"]
mod cpu_time;

use std::hint::black_box;

use criterion::measurement::Measurement;
use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use egomap::assembler::{Assembler, EchoSelection, LaserInput};
use egomap::sim::{
    LaserOptions, OdometryModel, ScannerKind, ScannerModel, Simulation, Trajectory, World,
    assembler_config,
};

fn half_rotation<M: Measurement>(c: &mut Criterion<M>) {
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
        config.shadow_filter.enabled = true;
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
    // As a real scanner's assembler runs: the shadow filter on (the simulator's own
    // configuration turns it off where it simulates no mixed pixels).
    let mut config = assembler_config(sim.scanner()).unwrap();
    config.shadow_filter.enabled = true;
    let inputs = sim.laser_inputs(5.0, 10, &LaserOptions::default()).unwrap();
    let mut inputs: Vec<_> = inputs.into_iter().map(|(_, i)| i).collect();
    for k in 1..10 {
        let more = sim
            .laser_inputs(5.0 + 0.5 * k as f64, 10 + k, &LaserOptions::default())
            .unwrap();
        inputs.extend(more.into_iter().map(|(_, i)| i));
    }
    let lines = inputs
        .iter()
        .filter(|i| matches!(i, LaserInput::Line(_)))
        .count();
    group.throughput(Throughput::Elements(lines as u64));
    // Lines arrive one at a time, as from a transport: each is a fresh allocation (a clone
    // here, about what decoding costs) freed once assembled. Made all at once in the setup
    // and freed in the routine instead, the allocator returns and refaults megabytes per
    // batch (a third of the time in the kernel), which no server sees.
    group.bench_function("steady_5s_first_echo", |b| {
        b.iter_batched_ref(
            || Assembler::new(config.clone()).unwrap(),
            |a| {
                let mut scans = 0;
                for input in &inputs {
                    a.push(input.clone()).unwrap();
                    while a.pop_scan().is_some() {
                        scans += 1;
                    }
                }
                black_box(scans)
            },
            BatchSize::LargeInput,
        );
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().with_measurement(cpu_time::ThreadCpuTime::default());
    targets = half_rotation
}
criterion_main!(benches);
