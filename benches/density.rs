//! The seed's density experiment (issue 13 item 3), one command:
//! `cargo bench --no-default-features --bench density` (add `EGOMAP_PYTHON=<python with
//! small_gicp>` for small_gicp side by side; `EGOMAP_DENSITY_TRIALS` trials a cell, default 4).
//!
//! Simulated rotating-2D scans standing still, the angular step between lines at 1°, 2.25°,
//! 4.5°, 9°, 18° and 36° (the rotator's speed: `rotation_hz = step · 40 lines/s / 360°`, half a
//! rotation a scan), in the indoor and outdoor worlds, at two places each. The source scan is
//! taken 0.2 m and 5° of yaw away from the target scan (and half a line later in the rotation);
//! each trial starts from the truth perturbed by a random offset of the bin's size (translation
//! and rotation in random directions). Registered (a) pair-wise, source against the target scan,
//! and (b) scan to map, source against a map made of the target scan, with topological GICP,
//! k-NN GICP (ours: the same code without topology), surfel GMM, point-to-plane, and
//! small_gicp's GICP (pair-wise only, same 0.1 m subsampling, 10 neighbours). Success: within
//! 5 cm and 0.5° of the truth. Writes `density/table.md`, `density/trials.csv` and
//! `density/success.png` under the target directory and prints the table.
#![allow(clippy::unwrap_used)] // a benchmark that cannot set up fails loudly
#![allow(missing_docs)]

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use egomap::Config;
use egomap::math::{Pose, Twist, se3};
use egomap::pipeline::LocalMapper;
use egomap::registration::{
    LineBeam, Method, Registration, RegistrationConfig, ScanGeometry, align_with_topology,
};
use egomap::scan::Scan;
use egomap::sim::{
    BeamPattern, OdometryModel, ScannerKind, ScannerModel, Simulation, Trajectory, World,
};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};

const STEPS_DEG: [f64; 6] = [1.0, 2.25, 4.5, 9.0, 18.0, 36.0];
const OFFSETS: [(f64, f64); 4] = [(0.1, 3.0), (0.25, 7.5), (0.5, 15.0), (1.0, 30.0)];
const METHODS: [&str; 5] = [
    "topo-gicp",
    "knn-gicp",
    "surfel-gmm",
    "point-to-plane",
    "small_gicp",
];

struct Trial {
    mode: &'static str,
    world: &'static str,
    step_deg: f64,
    offset: usize,
    method: &'static str,
    dt_m: f64,
    dr_deg: f64,
    ms: f64,
}

fn scanner(step_deg: f64) -> ScannerModel {
    let mut s = ScannerModel::new(ScannerKind::Rotating2d);
    if let BeamPattern::Rotating2d(p) = &mut s.pattern {
        p.rotation_hz = step_deg * p.line_rate_hz / 360.0;
        p.lines_per_scan = (180.0 / step_deg).round() as usize;
    }
    s
}

fn scan(world: &str, step_deg: f64, at: Pose, stamp: f64, seed: u64) -> Scan {
    let sim = Simulation::new(
        World::by_name(world).unwrap(),
        scanner(step_deg),
        Trajectory::stationary(at),
        OdometryModel::default(),
        seed,
    );
    sim.scan_at(stamp, seed).scan
}

fn parts(scan: &Scan) -> (Vec<Vector3<f64>>, Vec<LineBeam>) {
    let points = scan.points.iter().map(|p| p.position.cast()).collect();
    let lines = scan
        .points
        .iter()
        .map(|p| LineBeam {
            ring: p.ring,
            beam: p.beam,
        })
        .collect();
    (points, lines)
}

fn random_offset(rng: &mut impl Rng, t_m: f64, r_deg: f64) -> Pose {
    let mut unit = || {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        v.normalize()
    };
    let (t, r) = (unit() * t_m, unit() * r_deg.to_radians());
    se3::exp(&Twist::new(t.x, t.y, t.z, r.x, r.y, r.z))
}

fn config(method: Method) -> Config {
    Config {
        registration: RegistrationConfig {
            method,
            ..RegistrationConfig::default()
        },
        ..Config::default()
    }
}

fn out_dir() -> PathBuf {
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/target")));
    target.join("density")
}

fn write_cloud(path: &Path, points: &[Vector3<f64>]) {
    let bytes: Vec<u8> = points
        .iter()
        .flat_map(|p| [p.x, p.y, p.z])
        .flat_map(f64::to_le_bytes)
        .collect();
    std::fs::write(path, bytes).unwrap();
}

fn pose_row(p: &Pose) -> String {
    let m = p.to_homogeneous();
    let v: Vec<String> = m.transpose().iter().map(|x| format!("{x:.12}")).collect();
    v.join(" ")
}

fn main() {
    if std::env::args().any(|a| a == "--list" || a == "--test") {
        return; // `cargo test --benches` / `cargo bench -- --list`: nothing to list
    }
    let trials_per_cell: usize = std::env::var("EGOMAP_DENSITY_TRIALS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(4);
    let dir = out_dir();
    let pairs = dir.join("pairs");
    std::fs::create_dir_all(&pairs).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(13);
    let motion = se3::exp(&Twist::new(0.2, 0.0, 0.0, 0.0, 0.0, 5f64.to_radians()));
    let mut trials = Vec::new();
    let mut python_jobs = String::new();
    let mut python_meta = Vec::new();
    let (mut gmm_cfg, mut p2p_cfg, gicp_cfg) = (
        config(Method::SurfelGmm),
        config(Method::PointToPlane),
        config(Method::TopologicalGicp),
    );
    gmm_cfg.registration.max_iterations = 30;
    p2p_cfg.registration.max_iterations = 30;
    for world in ["indoor", "outdoor"] {
        let flight = Trajectory::mav_flight(world, 1).unwrap();
        for (place, at_secs) in [8.0, 23.0].into_iter().enumerate() {
            let at = flight.pose_at(at_secs);
            for &step in &STEPS_DEG {
                let seed = (place as u64) * 100 + (step * 4.0) as u64;
                let target = scan(world, step, at, 0.0, seed);
                // Half a line later: the source's lines fall between the target's.
                let line_secs = 1.0 / 40.0;
                let source = scan(world, step, at * motion, 0.5 * line_secs, seed + 1);
                let (tp, tl) = parts(&target);
                let (sp, sl) = parts(&source);
                let mut mapper = LocalMapper::new(&gicp_cfg);
                mapper.process(&target, &[]).unwrap();
                let tag = format!("{world}_{place}_{step}");
                write_cloud(&pairs.join(format!("{tag}_target.bin")), &tp);
                write_cloud(&pairs.join(format!("{tag}_source.bin")), &sp);
                for (offset, &(t_m, r_deg)) in OFFSETS.iter().enumerate() {
                    for _ in 0..trials_per_cell {
                        let init = random_offset(&mut rng, t_m, r_deg) * motion;
                        let error = |estimate: &Pose| {
                            let (dt, dr) = se3::magnitude(&(motion.inverse() * estimate));
                            (dt, dr.to_degrees())
                        };
                        let mut push = |mode, method, estimate: &Pose, secs: f64| {
                            let (dt_m, dr_deg) = error(estimate);
                            trials.push(Trial {
                                mode,
                                world,
                                step_deg: step,
                                offset,
                                method,
                                dt_m,
                                dr_deg,
                                ms: secs * 1e3,
                            });
                        };
                        // (a) pair-wise.
                        let runs: [(&str, &Config, bool); 4] = [
                            ("topo-gicp", &gicp_cfg, true),
                            ("knn-gicp", &gicp_cfg, false),
                            ("surfel-gmm", &gmm_cfg, false),
                            ("point-to-plane", &p2p_cfg, false),
                        ];
                        for (name, c, topo) in runs {
                            let t = Instant::now();
                            let a = align_with_topology(
                                &sp,
                                topo.then_some(sl.as_slice()),
                                &tp,
                                topo.then_some(tl.as_slice()),
                                &init,
                                &c.map,
                                &c.registration,
                            );
                            push(
                                "pair",
                                name,
                                &a.target_from_source,
                                t.elapsed().as_secs_f64(),
                            );
                        }
                        // (b) scan to map.
                        for (name, c, topo) in runs {
                            let r = Registration::new(
                                c.registration.clone(),
                                ScanGeometry::of_map(&c.map),
                            );
                            let t = Instant::now();
                            let (_, result) = r.register_scan_staged(
                                mapper.map(),
                                &sp,
                                topo.then_some(sl.as_slice()),
                                &init,
                            );
                            push(
                                "map",
                                name,
                                &result.world_from_sensor,
                                t.elapsed().as_secs_f64(),
                            );
                        }
                        writeln!(python_jobs, "{tag} {}", pose_row(&init)).unwrap();
                        python_meta.push((world, step, offset));
                    }
                }
                eprintln!(
                    "{world} place {place} step {step}°: {} / {} points",
                    sp.len(),
                    tp.len()
                );
            }
        }
    }
    if let Some(python) = std::env::var_os("EGOMAP_PYTHON") {
        let jobs = dir.join("small_gicp_jobs.txt");
        std::fs::write(&jobs, &python_jobs).unwrap();
        let script = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/benches/peers/density_small_gicp.py"
        );
        let out = std::process::Command::new(python)
            .arg(script)
            .arg(&pairs)
            .arg(&jobs)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8(out.stdout).unwrap();
        for (line, &(world, step, offset)) in text.lines().zip(&python_meta) {
            let v: Vec<f64> = line
                .split_whitespace()
                .map(|s| s.parse().unwrap())
                .collect();
            let m = nalgebra::Matrix4::from_row_slice(&v[..16]);
            let r = nalgebra::Rotation3::from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned());
            let estimate = Pose::from_parts(
                nalgebra::Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
                r.into(),
            );
            let (dt, dr) = se3::magnitude(&(motion.inverse() * estimate));
            trials.push(Trial {
                mode: "pair",
                world,
                step_deg: step,
                offset,
                method: "small_gicp",
                dt_m: dt,
                dr_deg: dr.to_degrees(),
                ms: v[16],
            });
        }
    } else {
        eprintln!("EGOMAP_PYTHON not set: small_gicp left out");
    }
    report(&trials, &dir);
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn report(trials: &[Trial], dir: &Path) {
    let mut csv = String::from("mode,world,step_deg,offset_m,offset_deg,method,dt_m,dr_deg,ms\n");
    for t in trials {
        let (om, od) = OFFSETS[t.offset];
        writeln!(
            csv,
            "{},{},{},{om},{od},{},{:.5},{:.4},{:.2}",
            t.mode, t.world, t.step_deg, t.method, t.dt_m, t.dr_deg, t.ms
        )
        .unwrap();
    }
    std::fs::write(dir.join("trials.csv"), csv).unwrap();
    let ok = |t: &Trial| t.dt_m <= 0.05 && t.dr_deg <= 0.5;
    let mut md = String::new();
    for mode in ["pair", "map"] {
        writeln!(
            md,
            "\n### {mode}: success rate (≤ 5 cm, ≤ 0.5°) per angular step, all offsets and worlds; \
             median error of the successes (cm / °); median time (ms)\n"
        )
        .unwrap();
        writeln!(md, "| step | {} |", METHODS.join(" | ")).unwrap();
        writeln!(md, "|---|{}", "---|".repeat(METHODS.len())).unwrap();
        for &step in &STEPS_DEG {
            let mut row = format!("| {step}° |");
            for m in METHODS {
                let sel: Vec<&Trial> = trials
                    .iter()
                    .filter(|t| t.mode == mode && t.method == m && t.step_deg == step)
                    .collect();
                if sel.is_empty() {
                    row.push_str(" n/a |");
                    continue;
                }
                let good: Vec<&&Trial> = sel.iter().filter(|t| ok(t)).collect();
                write!(
                    row,
                    " {:.0} % ({:.1} / {:.2}; {:.1} ms) |",
                    100.0 * good.len() as f64 / sel.len() as f64,
                    100.0 * median(good.iter().map(|t| t.dt_m).collect()),
                    median(good.iter().map(|t| t.dr_deg).collect()),
                    median(sel.iter().map(|t| t.ms).collect())
                )
                .unwrap();
            }
            writeln!(md, "{row}").unwrap();
        }
        writeln!(
            md,
            "\n{mode}: success rate per step and offset bin (topo-gicp / knn-gicp / small_gicp)\n"
        )
        .unwrap();
        writeln!(
            md,
            "| step | {} |",
            OFFSETS.map(|(m, d)| format!("≤ {m} m, {d}°")).join(" | ")
        )
        .unwrap();
        writeln!(md, "|---|{}", "---|".repeat(OFFSETS.len())).unwrap();
        for &step in &STEPS_DEG {
            let mut row = format!("| {step}° |");
            for o in 0..OFFSETS.len() {
                let rate = |m: &str| {
                    let sel: Vec<&Trial> = trials
                        .iter()
                        .filter(|t| {
                            t.mode == mode && t.method == m && t.step_deg == step && t.offset == o
                        })
                        .collect();
                    if sel.is_empty() {
                        "n/a".to_string()
                    } else {
                        let good = sel.iter().filter(|t| ok(t)).count();
                        format!("{:.0}", 100.0 * good as f64 / sel.len() as f64)
                    }
                };
                write!(
                    row,
                    " {} / {} / {} |",
                    rate("topo-gicp"),
                    rate("knn-gicp"),
                    rate("small_gicp")
                )
                .unwrap();
            }
            writeln!(md, "{row}").unwrap();
        }
    }
    std::fs::write(dir.join("table.md"), &md).unwrap();
    let rate = |mode: &str, method: &str, step: f64| {
        let sel: Vec<&Trial> = trials
            .iter()
            .filter(|t| t.mode == mode && t.method == method && t.step_deg == step)
            .collect();
        (!sel.is_empty())
            .then(|| 100.0 * sel.iter().filter(|t| ok(t)).count() as f64 / sel.len() as f64)
    };
    if let Err(e) = png(&dir.join("success.png"), &rate) {
        eprintln!("no picture: {e}");
    }
    println!("{md}\n(written to {})", dir.display());
}

/// `success.png`: success rate over the angular step, pair-wise (left) and scan to map (right),
/// one line per method.
fn png(
    path: &Path,
    rate: &dyn Fn(&str, &str, f64) -> Option<f64>,
) -> Result<(), Box<dyn std::error::Error>> {
    use plotters::prelude::*;
    let labels = egomap::plot::labels_available();
    let root = BitMapBackend::new(path, (1200, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let colours = [RED, BLUE, GREEN, MAGENTA, BLACK];
    for (area, mode) in root.split_evenly((1, 2)).iter().zip(["pair", "map"]) {
        let mut builder = ChartBuilder::on(area);
        builder.margin(15);
        if labels {
            builder
                .caption(
                    format!("{mode}: success (≤ 5 cm, ≤ 0.5°)"),
                    ("egomap-sans", 20),
                )
                .x_label_area_size(35)
                .y_label_area_size(45);
        }
        let mut chart = builder.build_cartesian_2d(-0.2f64..5.2, 0.0f64..105.0)?;
        if labels {
            chart
                .configure_mesh()
                .x_labels(6)
                .x_label_formatter(&|x| {
                    let k = x.round() as usize;
                    STEPS_DEG.get(k).map_or(String::new(), |s| format!("{s}°"))
                })
                .y_desc("%")
                .label_style(("egomap-sans", 14))
                .draw()?;
        }
        for (m, colour) in METHODS.iter().zip(colours) {
            let line: Vec<(f64, f64)> = STEPS_DEG
                .iter()
                .enumerate()
                .filter_map(|(k, &s)| rate(mode, m, s).map(|r| (k as f64, r)))
                .collect();
            if line.is_empty() {
                continue;
            }
            let series =
                chart.draw_series(LineSeries::new(line.clone(), colour.stroke_width(2)))?;
            if labels {
                series
                    .label(*m)
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour));
            }
            chart.draw_series(line.iter().map(|&p| Circle::new(p, 4, colour.filled())))?;
        }
        if labels {
            chart
                .configure_series_labels()
                .label_font(("egomap-sans", 14))
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()?;
        }
    }
    root.present()?;
    Ok(())
}
