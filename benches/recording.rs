//! Recording throughput: an OS1-64-class stream (64 rings × 2048 columns at 10 Hz, 1.3 M
//! points/s) into an MCAP file with zstd chunks.
//!
//! `cargo bench --no-default-features --features mcap --bench recording`
//! - criterion `record/os1_64_x10`: ten scans queued and written; throughput in protobuf bytes;
//! - then a 10 Hz real-time run (5 s, queue of 4 scans = 0.4 s of slack) that prints the drops
//!   and the written MB/s.
#![allow(clippy::unwrap_used)] // a benchmark that cannot set up fails loudly
#![allow(missing_docs)] // `criterion_group!` generates undocumented items

use std::sync::Arc;
use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput, criterion_group};
use egomap::io::mcap::record::{Recorder, RecorderConfig};
use egomap::{Scan, ScanPoint};
use nalgebra::Vector3;
use prost::Message;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const RINGS: usize = 64;
const COLUMNS: usize = 2048;
const RATE_HZ: f64 = 10.0;

/// One spinning-lidar scan of a street: ground 1.8 m below, building fronts 12 m to the sides,
/// open ends at 80 m; centimetre noise; times along the rotation.
fn os1_64_scan(seq: u64, rng: &mut ChaCha8Rng) -> Scan {
    let mut points = Vec::with_capacity(RINGS * COLUMNS);
    for col in 0..COLUMNS {
        let azimuth = col as f64 / COLUMNS as f64 * std::f64::consts::TAU;
        for ring in 0..RINGS {
            let elevation = (-16.6 + 33.2 * ring as f64 / (RINGS - 1) as f64).to_radians();
            let dir = Vector3::new(
                elevation.cos() * azimuth.cos(),
                elevation.cos() * azimuth.sin(),
                elevation.sin(),
            );
            let to_ground = if dir.z < 0.0 {
                -1.8 / dir.z
            } else {
                f64::INFINITY
            };
            let to_wall = if dir.y.abs() > 1e-6 {
                12.0 / dir.y.abs()
            } else {
                f64::INFINITY
            };
            let range = to_ground.min(to_wall).min(80.0) + rng.random_range(-0.01..0.01);
            points.push(ScanPoint {
                position: (dir * range).cast::<f32>(),
                time_offset_secs: (col as f64 / COLUMNS as f64 / RATE_HZ) as f32,
                intensity: f32::from(rng.random_range(0u8..=255)),
                ring: ring as u16,
                beam: col as u16,
            });
        }
    }
    Scan {
        seq,
        stamp_secs: 1.7e9 + seq as f64 / RATE_HZ,
        points,
        no_returns: Vec::new(),
    }
}

fn scans(n: usize) -> Vec<Arc<Scan>> {
    let mut rng = ChaCha8Rng::seed_from_u64(64);
    (0..n as u64)
        .map(|seq| Arc::new(os1_64_scan(seq, &mut rng)))
        .collect()
}

fn scratch() -> std::path::PathBuf {
    std::env::temp_dir().join(format!(
        "egomap-bench-recording-{}.mcap",
        std::process::id()
    ))
}

fn bench_record(c: &mut Criterion) {
    let batch = scans(10);
    let wire_bytes: usize = batch
        .iter()
        .map(|s| egomap::wire::scan_to_proto(s, "os_lidar").encoded_len())
        .sum();
    let path = scratch();
    let mut group = c.benchmark_group("record");
    group.sample_size(10);
    group.throughput(Throughput::Bytes(wire_bytes as u64));
    group.bench_function("os1_64_x10", |b| {
        b.iter(|| {
            let config = RecorderConfig::default();
            let recorder = Recorder::create(&path, &config).unwrap();
            for scan in &batch {
                assert!(recorder.record_scan(scan.clone(), "os_lidar"));
            }
            recorder.finish().unwrap()
        })
    });
    group.finish();
    let _ = std::fs::remove_file(&path);
}

/// Feeds scans at 10 Hz for `seconds` and prints drops, written bytes and MB/s.
fn realtime(seconds: f64) {
    let n = (seconds * RATE_HZ) as usize;
    let pool = scans(10);
    let path = scratch();
    let config = RecorderConfig {
        queue_len: 4,
        ..Default::default()
    };
    let recorder = Recorder::create(&path, &config).unwrap();
    let start = Instant::now();
    for i in 0..n {
        let due = start + Duration::from_secs_f64(i as f64 / RATE_HZ);
        std::thread::sleep(due.saturating_duration_since(Instant::now()));
        let mut scan = (*pool[i % pool.len()]).clone();
        scan.seq = i as u64;
        recorder.record_scan(Arc::new(scan), "os_lidar");
    }
    let stats = recorder.finish().unwrap();
    let elapsed = start.elapsed().as_secs_f64();
    let mb = stats.file_bytes as f64 / 1e6;
    println!(
        "realtime 10 Hz x {} points, {n} scans in {elapsed:.2} s: dropped {}, file {mb:.1} MB = {:.1} MB/s, {:.2} M points/s",
        RINGS * COLUMNS,
        stats.dropped,
        mb / elapsed,
        (n * RINGS * COLUMNS) as f64 / elapsed / 1e6
    );
    let _ = std::fs::remove_file(&path);
}

criterion_group! {
    name = benches;
    // Plots need fonts this machine may lack; the numbers are what matter.
    config = Criterion::default().without_plots();
    targets = bench_record
}

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    realtime(5.0);
}
