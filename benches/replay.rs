//! Replay of the simulated 60 s MAV flight (rotating 2D scanner, mixed world) through the
//! pipeline from MCAP, without writing a recording: the figure is sensor time / wall time
//! (target ≥ 20× real time). Prints the real-time factor of each pass.
#![allow(clippy::unwrap_used)] // a benchmark that cannot set up fails loudly

use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use egomap::app::{McapScans, RunOptions, run_offline, write_sim_mcap};
use egomap::io::mcap::read::ReadOptions;
use egomap::sim::DatasetOptions;

const FLIGHT_SECS: f64 = 60.0;

fn replay(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("egomap-bench-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let input = dir.join("flight.mcap");
    let options = DatasetOptions {
        seconds: FLIGHT_SECS,
        world: "mixed".into(),
        ..DatasetOptions::default()
    };
    write_sim_mcap(&input, &options, &Default::default()).unwrap();
    let config = egomap::Config::default();
    let mut run = RunOptions::new(&dir.join("out"));
    run.record = false;
    let mut group = c.benchmark_group("replay");
    group.sample_size(10);
    group.bench_function("sim_60s_mav_mixed", |b| {
        b.iter(|| {
            let started = Instant::now();
            let scans = McapScans::open(&input, ReadOptions::default()).unwrap();
            let summary = run_offline(&config, scans, None, &run, |_| {}).unwrap();
            let wall = started.elapsed().as_secs_f64();
            eprintln!(
                "replay: {} scans, {:.1} s sensor time, pipeline {:.2} s ({:.1}x real time), with outputs {:.2} s ({:.1}x)",
                summary.outputs.metrics.scans,
                summary.sensor_secs,
                summary.wall_secs,
                summary.sensor_secs / summary.wall_secs,
                wall,
                summary.sensor_secs / wall
            );
        })
    });
    group.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

#[allow(missing_docs)]
mod group {
    use super::*;
    criterion_group! {
        name = benches;
        config = Criterion::default().without_plots();
        targets = replay
    }
}
use group::benches;
criterion_main!(benches);
