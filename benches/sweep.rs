//! The robustness sweep (issue 12): success rate (≤ 5 cm, ≤ 0.5° from the reference) of pairwise
//! alignment from offsets out to 5 m / 180°, on the real fast_gicp pair and a simulated VLP-16
//! pair. Each trial starts from `reference` moved by an offset of scale `s` (translation `s·5 m`,
//! rotation `s·180°`, random directions). Two methods: `local` (the normal registration from the
//! offset) and `robust` (local, then global registration when local is not verified above 0.7).
//! Writes `target/sweep/robustness.csv` and prints the table:
//! `cargo bench --bench sweep [-- TRIALS_PER_BIN]` (default 10).
#![allow(clippy::unwrap_used)] // a benchmark that cannot set up fails loudly
#![allow(missing_docs)]

use std::io::Write;
use std::path::PathBuf;

use egomap::Config;
use egomap::io::frames::read_frame;
use egomap::math::{Pose, Twist, se3};
use egomap::registration::{align, align_robust};
use egomap::sim::{OdometryModel, ScannerKind, ScannerModel, Simulation, Trajectory, World};
use nalgebra::{Matrix4, Vector3};
use rand::{Rng, SeedableRng};

const BINS: usize = 10;

fn data(subdir: &str) -> Option<PathBuf> {
    let root = std::env::var_os("EGOMAP_TEST_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data")));
    let dir = root.join(subdir);
    dir.is_dir().then_some(dir)
}

fn points(path: &std::path::Path) -> Vec<Vector3<f64>> {
    let cloud = read_frame(path).unwrap();
    cloud
        .positions
        .iter()
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .map(|p| p.cast())
        .collect()
}

type Pair = (Vec<Vector3<f64>>, Vec<Vector3<f64>>, Pose);

fn fast_gicp() -> Option<Pair> {
    let dir = data("fast_gicp_pair")?;
    let text = std::fs::read_to_string(dir.join("relative.txt")).unwrap();
    let v: Vec<f64> = text
        .split_whitespace()
        .map(|s| s.parse().unwrap())
        .collect();
    let m = Matrix4::from_row_slice(&v[..16]);
    let r = nalgebra::Rotation3::from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned());
    let reference = Pose::from_parts(
        nalgebra::Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        r.into(),
    );
    Some((
        points(&dir.join("251371071.pcd")),
        points(&dir.join("251370668.pcd")),
        reference,
    ))
}

fn simulated() -> Pair {
    let scan_from = |pose: Pose| {
        let sim = Simulation::new(
            World::outdoor(),
            ScannerModel::new(ScannerKind::Vlp16),
            Trajectory::stationary(pose),
            OdometryModel::perfect(50.0),
            7,
        );
        let frame = sim.scan_at(0.0, 0);
        frame
            .scan
            .points
            .iter()
            .map(|p| p.position.cast::<f64>())
            .collect::<Vec<_>>()
    };
    let a = Pose::translation(0.0, 0.0, 1.8);
    let b = a * se3::exp(&Twist::new(0.4, 0.1, 0.0, 0.0, 0.0, 5f64.to_radians()));
    (scan_from(b), scan_from(a), a.inverse() * b)
}

fn main() {
    let trials: usize = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(10);
    let config = Config::default();
    let mut pairs: Vec<(&str, Pair)> = vec![("sim", simulated())];
    if let Some(p) = fast_gicp() {
        pairs.insert(0, ("fast_gicp", p));
    }
    let out = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/target/sweep"));
    std::fs::create_dir_all(&out).unwrap();
    let mut csv = std::fs::File::create(out.join("robustness.csv")).unwrap();
    writeln!(csv, "pair,method,offset_m,offset_deg,trials,success").unwrap();
    println!("pair       offset          local   robust");
    for (name, (source, target, reference)) in &pairs {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2026);
        for bin in 0..BINS {
            let (mut local_ok, mut robust_ok) = (0, 0);
            for _ in 0..trials {
                let s = (bin as f64 + rng.random::<f64>()) / BINS as f64;
                let mut dir = || {
                    Vector3::new(
                        rng.random::<f64>() - 0.5,
                        rng.random::<f64>() - 0.5,
                        rng.random::<f64>() - 0.5,
                    )
                    .normalize()
                };
                let (t, r) = (dir() * s * 5.0, dir() * s * std::f64::consts::PI);
                let init = se3::exp(&Twist::new(t.x, t.y, t.z, r.x, r.y, r.z)) * reference;
                let ok = |pose: &Pose| {
                    let (dt, dr) = se3::magnitude(&(reference.inverse() * pose));
                    dt <= 0.05 && dr.to_degrees() <= 0.5
                };
                let local = align(source, target, &init, &config.map, &config.registration);
                local_ok += usize::from(ok(&local.target_from_source));
                let (pose, _, _) = align_robust(
                    source,
                    target,
                    &init,
                    &config.map,
                    &config.registration,
                    config.pipeline.retry_inlier_fraction,
                );
                robust_ok += usize::from(ok(&pose));
            }
            let (hi_m, hi_deg) = ((bin + 1) as f64 * 0.5, (bin + 1) as f64 * 18.0);
            println!(
                "{name:<10} ≤ {hi_m:.1} m / {hi_deg:>3.0}°   {local_ok:>2}/{trials}   {robust_ok:>2}/{trials}"
            );
            for (method, n) in [("local", local_ok), ("robust", robust_ok)] {
                writeln!(csv, "{name},{method},{hi_m},{hi_deg},{trials},{n}").unwrap();
            }
        }
    }
    println!("wrote {}", out.join("robustness.csv").display());
}
