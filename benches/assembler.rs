#![allow(clippy::unwrap_used)] // a benchmark that cannot set up fails loudly
#![allow(missing_docs)] // criterion_group! generates undocumented functions
//! The rotating-2D assembler, single thread, target (issue 14) ≤ 20 µs a line of 1080 beams:
//! - `half_rotation_*`: one half rotation of the simulated UTM-30LX (20 lines) into a 3D scan by
//!   a fresh assembler (its first scan: buffers grow as it goes);
//! - `steady_5s_first_echo`: 5 s of lines (200 lines, 10 scans) at a time through one
//!   assembler that lives on, as a server runs it (30 s of flight, then a new assembler): each
//!   line a fresh allocation (made before the clock starts), freed once assembled, each scan
//!   dropped once popped; `_with_copy` also times the copy of every line. (Until
//!   session 8 a fresh assembler took every 5 s, so every tenth scan was a first scan, growing
//!   from nothing: copies and fresh pages that a running server does not see.)
//!
//! Throughput is in lines: criterion's `elem/s` inverted is the time a line. Times are the
//! benchmark thread's CPU time (see `map/cpu_time.rs`): the machine's cores are shared.

#[path = "map/cpu_time.rs"]
mod cpu_time;

use std::hint::black_box;
use std::time::Duration;

use criterion::measurement::Measurement;
use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use egomap::assembler::{Assembler, EchoSelection, LaserInput};
use egomap::sim::{
    LaserOptions, OdometryModel, ScannerKind, ScannerModel, Simulation, Trajectory, World,
    assembler_config,
};

/// Chunks of 5 s in the steady stream.
const STEADY_CHUNKS: usize = 6;

fn half_rotation(c: &mut Criterion<cpu_time::ThreadCpuTime>) {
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
    // 30 s of flight in chunks of 5 s (10 half rotations each), fed in order to one assembler
    // that lives across iterations, as a server's does; a new one only when the stream starts
    // over (one iteration in six).
    let chunks: Vec<Vec<LaserInput>> = (0..STEADY_CHUNKS)
        .map(|chunk| {
            (0..10)
                .flat_map(|k| {
                    let scan = chunk * 10 + k;
                    sim.laser_inputs(
                        5.0 + 0.5 * scan as f64,
                        10 + scan as u64,
                        &LaserOptions::default(),
                    )
                    .unwrap()
                    .into_iter()
                    .map(|(_, i)| i)
                })
                .collect()
        })
        .collect();
    let lines = chunks[0]
        .iter()
        .filter(|i| matches!(i, LaserInput::Line(_)))
        .count();
    group.throughput(Throughput::Elements(lines as u64));
    // Each line is a fresh allocation, freed by the assembler once assembled, as from a
    // transport. `steady_5s_first_echo` times the assembler alone: the chunk's copies are made
    // before the clock starts. `steady_5s_first_echo_with_copy` times the copy of each line
    // too (a clone per push, about what decoding costs a server before the assembler).
    for (name, copy_timed) in [
        ("steady_5s_first_echo", false),
        ("steady_5s_first_echo_with_copy", true),
    ] {
        let mut assembler = Assembler::new(config.clone()).unwrap();
        let mut next = 0;
        group.bench_function(name, |b| {
            b.iter_custom(|iters| {
                let clock = cpu_time::ThreadCpuTime::default();
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    if next == 0 {
                        assembler = Assembler::new(config.clone()).unwrap();
                    }
                    let mut scans = 0;
                    let mut feed = |input: LaserInput| {
                        assembler.push(input).unwrap();
                        while let Some(scan) = assembler.pop_scan() {
                            scans += 1;
                            drop(black_box(scan));
                        }
                    };
                    let start = if copy_timed {
                        let start = clock.start();
                        chunks[next].iter().for_each(|input| feed(input.clone()));
                        start
                    } else {
                        let copies = chunks[next].clone();
                        let start = clock.start();
                        copies.into_iter().for_each(&mut feed);
                        start
                    };
                    total += clock.end(start);
                    black_box(scans);
                    next = (next + 1) % chunks.len();
                }
                total
            });
        });
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().with_measurement(cpu_time::ThreadCpuTime::default());
    targets = half_rotation
}
criterion_main!(benches);
