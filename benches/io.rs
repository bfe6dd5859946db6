//! Reader and evaluation speed: parsing a real BALM PCD frame (90k points × 8 fields), a
//! synthetic 100k-point `binary_compressed` PCD, and the full metrics of KITTI 00 (4541 poses).
#![allow(clippy::unwrap_used)] // a benchmark that cannot set up fails loudly

use criterion::{Criterion, criterion_group, criterion_main};
use egomap::eval::{Accuracy, Matched};
use egomap::io::PointCloud;
use egomap::io::pcd::{Encoding, parse_pcd, to_pcd_bytes};
use egomap::io::poses::{PoseFormat, read_poses};
use nalgebra::Vector3;
use std::hint::black_box;
use std::path::PathBuf;

fn data(path: &str) -> Option<PathBuf> {
    let root = std::env::var_os("EGOMAP_TEST_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data")));
    Some(root.join(path)).filter(|p| p.exists())
}

fn synthetic(n: usize) -> PointCloud {
    let f = |i: usize, k: f32| ((i as f32) * 0.013 + k).sin() * 20.0;
    PointCloud {
        positions: (0..n)
            .map(|i| Vector3::new(f(i, 0.0), f(i, 1.0), f(i, 2.0)))
            .collect(),
        intensity: Some((0..n).map(|i| (i % 256) as f32).collect()),
        time: Some((0..n).map(|i| i as f32 * 1e-6).collect()),
        ring: Some((0..n).map(|i| (i % 64) as u16).collect()),
    }
}

fn readers(c: &mut Criterion) {
    if let Some(path) = data("balm_realworld/full36.pcd") {
        let bytes = std::fs::read(path).unwrap();
        c.bench_function("parse_pcd balm full36 (90k points, binary)", |b| {
            b.iter(|| parse_pcd(black_box(&bytes)).unwrap())
        });
    }
    let packed = to_pcd_bytes(&synthetic(100_000), Encoding::BinaryCompressed);
    c.bench_function("parse_pcd 100k points binary_compressed", |b| {
        b.iter(|| parse_pcd(black_box(&packed)).unwrap())
    });
}

fn metrics(c: &mut Criterion) {
    let Some(path) = data("kitti00_groundtruth/KITTI_00_gt.txt") else {
        return;
    };
    let gt = read_poses(&path, PoseFormat::Kitti).unwrap();
    let matched: Vec<Matched> = gt
        .iter()
        .map(|p| Matched {
            stamp_secs: None,
            est: p.world_from_sensor,
            gt: p.world_from_sensor,
        })
        .collect();
    c.bench_function("Accuracy::of KITTI 00 (4541 poses)", |b| {
        b.iter(|| Accuracy::of(black_box(&matched)))
    });
}

#[allow(missing_docs)]
mod group {
    use super::*;
    criterion_group! {
        name = benches;
        // Criterion's own plots need a system font that plotters' ab_glyph build cannot find.
        config = Criterion::default().without_plots();
        targets = readers, metrics
    }
}
use group::benches;
criterion_main!(benches);
