//! Registration and map update per scan, single thread (`cargo bench --bench registration`):
//! - `sim_rotating2d`: one 21,600-point rotating-2D scan of the simulated indoor MAV flight,
//!   `LocalMapper::process` (deskew, register, insert with ray casting, recentre) on a map of
//!   the 20 scans before it;
//! - `sim_rotating2d_topological_gicp`: the same with `method = "topological-gicp"`;
//! - `balm`: one 76–90k-point BALM keyframe (frame 31) on a map of the 7 before it;
//! - `balm_sequence_per_frame`: the 17 frames after the first, in order, from the map of the
//!   first; criterion's time is per sequence, this bench prints it per frame;
//! - `fast_gicp_pair`: `egomap align` of the pair (target surfels included), from identity.
//!
//! The mapper is cloned outside the timed part, so every sample processes the same scan on the
//! same map.
#![allow(clippy::unwrap_used)] // a benchmark that cannot set up fails loudly
#![allow(missing_docs)] // criterion_group! generates an undocumented function

use std::path::PathBuf;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use egomap::Config;
use egomap::io::frames::read_frame;
use egomap::io::poses::{PoseFormat, read_poses};
use egomap::math::Pose;
use egomap::pipeline::LocalMapper;
use egomap::registration::{Method, align};
use egomap::sim::{OdometryModel, ScannerKind, ScannerModel, Simulation, Trajectory, World};
use nalgebra::Vector3;

fn data(subdir: &str) -> Option<PathBuf> {
    let root = std::env::var_os("EGOMAP_TEST_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data")));
    let dir = root.join(subdir);
    dir.is_dir().then_some(dir)
}

fn sim_rotating2d(c: &mut Criterion) {
    sim_rotating2d_with(c, "sim_rotating2d", Method::SurfelGmm);
}

/// The same scan with `method = "topological-gicp"` (issue 13: ≤ 10 ms median).
fn sim_rotating2d_topological_gicp(c: &mut Criterion) {
    sim_rotating2d_with(
        c,
        "sim_rotating2d_topological_gicp",
        Method::TopologicalGicp,
    );
}

fn sim_rotating2d_with(c: &mut Criterion, name: &str, method: Method) {
    let mut config = Config::default();
    config.registration.method = method;
    let sim = Simulation::new(
        World::indoor(),
        ScannerModel::new(ScannerKind::Rotating2d),
        Trajectory::mav_flight("indoor", 0).expect("indoor"),
        OdometryModel::default(),
        0,
    );
    let frames: Vec<_> = sim.frames(11.0).collect();
    let mut mapper = LocalMapper::new(&config);
    for f in &frames[..20] {
        mapper.process(&f.scan, &f.odom).expect("warm-up scan");
    }
    let next = &frames[20];
    c.bench_function(name, |b| {
        b.iter_batched(
            || mapper.clone(),
            |mut m| m.process(&next.scan, &next.odom).expect("scan"),
            BatchSize::LargeInput,
        )
    });
}

fn balm(c: &mut Criterion) {
    let Some(dir) = data("balm_realworld") else {
        return;
    };
    let poses = read_poses(&dir.join("alidarPose.csv"), PoseFormat::Balm).expect("poses");
    let scan = |i: usize| {
        let cloud = read_frame(&dir.join(format!("full{i}.pcd"))).expect("frame");
        cloud.into_scan(i as u64, poses[i].stamp_secs.unwrap_or(i as f64))
    };
    let mut mapper = LocalMapper::new(&Config::default());
    for i in 24..31 {
        mapper.process(&scan(i), &[]).expect("warm-up frame");
    }
    let next = scan(31);
    c.bench_function("balm", |b| {
        b.iter_batched(
            || mapper.clone(),
            |mut m| m.process(&next, &[]).expect("frame"),
            BatchSize::LargeInput,
        )
    });
    let mut first = LocalMapper::new(&Config::default());
    first.process(&scan(24), &[]).expect("first frame");
    let rest: Vec<_> = (25..=41).map(scan).collect();
    let mut per_frame_ms = Vec::new();
    c.bench_function("balm_sequence", |b| {
        b.iter_batched(
            || first.clone(),
            |mut m| {
                let t = std::time::Instant::now();
                for frame in &rest {
                    m.process(frame, &[]).expect("frame");
                }
                per_frame_ms.push(t.elapsed().as_secs_f64() * 1e3 / rest.len() as f64);
            },
            BatchSize::LargeInput,
        )
    });
    per_frame_ms.sort_by(f64::total_cmp);
    if let Some(median) = per_frame_ms.get(per_frame_ms.len() / 2) {
        println!(
            "balm_sequence: {} frames, {median:.1} ms per frame (median of {} runs)",
            rest.len(),
            per_frame_ms.len()
        );
    }
}

fn fast_gicp_pair(c: &mut Criterion) {
    let Some(dir) = data("fast_gicp_pair") else {
        return;
    };
    let points = |name: &str| -> Vec<Vector3<f64>> {
        read_frame(&dir.join(name))
            .expect("pcd")
            .positions
            .iter()
            .map(|p| p.cast())
            .collect()
    };
    let (target, source) = (points("251370668.pcd"), points("251371071.pcd"));
    let mut config = Config::default();
    config.registration.point_voxel_m = None;
    c.bench_function("fast_gicp_pair", |b| {
        b.iter(|| {
            align(
                &source,
                &target,
                &Pose::identity(),
                &config.map,
                &config.registration,
            )
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).without_plots();
    targets = sim_rotating2d, sim_rotating2d_topological_gicp, balm, fast_gicp_pair
}
criterion_main!(benches);
