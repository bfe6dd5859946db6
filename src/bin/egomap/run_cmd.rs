//! `egomap run` and `egomap align`: argument parsing and printing around the library.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use egomap::Config;
use egomap::app::folder::{OfflineRun, open_sequence, run_sequence, write_outputs};
use egomap::io::frames::read_frame;
use egomap::io::poses::PoseFormat;
use egomap::math::Pose;
use nalgebra::{Matrix4, Rotation3, Translation3, Vector3};

/// Arguments of `egomap run`.
#[derive(clap::Args)]
pub struct RunArgs {
    /// A folder of frames (.pcd / .bin, file-name order), an `egomap sim` dataset folder, or an
    /// MCAP file (our `egomap.v1.Scan` channels or ROS 2 `sensor_msgs/msg/PointCloud2`).
    input: PathBuf,
    /// Output folder: trajectory.tum, metrics.json, trajectory.png, map.png.
    #[arg(long)]
    out: PathBuf,
    /// Ground-truth trajectory (a sim dataset's gt.tum is used automatically).
    #[arg(long)]
    gt: Option<PathBuf>,
    /// Format of --gt: kitti, tum or balm (guessed from the file when absent).
    #[arg(long)]
    gt_format: Option<String>,
    /// Configuration file (default: built-in defaults = config/egomap.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// MCAP input: read scans only from this topic (default: every scan channel).
    #[arg(long)]
    topic: Option<String>,
    /// MCAP input: do not write `recording.mcap` into the output folder.
    #[arg(long)]
    no_recording: bool,
}

/// Arguments of `egomap align`.
#[derive(clap::Args)]
pub struct AlignArgs {
    /// The cloud to move (.pcd / .bin).
    source: PathBuf,
    /// The cloud to align to.
    target: PathBuf,
    /// Initial T_target_source: 16 (or 12, row-major 3×4) numbers.
    #[arg(long)]
    init: Option<PathBuf>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
    /// Configuration file.
    #[arg(long)]
    config: Option<PathBuf>,
}

fn load_config(path: Option<&Path>) -> anyhow::Result<Config> {
    match path {
        Some(p) => Config::from_path(p).with_context(|| format!("config {}", p.display())),
        None => Ok(Config::default()),
    }
}

fn gt_format(args: &RunArgs, gt: &Path) -> anyhow::Result<PoseFormat> {
    if let Some(f) = &args.gt_format {
        return f.parse().map_err(anyhow::Error::msg);
    }
    let text = std::fs::read_to_string(gt).with_context(|| format!("reading {}", gt.display()))?;
    PoseFormat::detect(&text).with_context(|| {
        format!(
            "cannot tell the format of {}: pass --gt-format",
            gt.display()
        )
    })
}

/// `egomap run`.
pub fn run(args: RunArgs) -> anyhow::Result<()> {
    if is_mcap(&args.input) {
        return run_mcap(args);
    }
    let config = load_config(args.config.as_deref())?;
    let gt = match &args.gt {
        Some(p) => Some((p.as_path(), gt_format(&args, p)?)),
        None => None,
    };
    let sequence = open_sequence(&args.input, gt)
        .with_context(|| format!("opening {}", args.input.display()))?;
    let bar = progress_bar(sequence.frames.len() as u64);
    let started = Instant::now();
    let result = run_sequence(&sequence, &config, |_| bar.inc(1));
    bar.finish_and_clear();
    write_outputs(&args.out, &result)?;
    print_summary(&args, &result, started.elapsed().as_secs_f64());
    Ok(())
}

fn is_mcap(path: &Path) -> bool {
    path.is_file()
        && path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}

#[cfg(feature = "mcap")]
fn run_mcap(args: RunArgs) -> anyhow::Result<()> {
    let gt_format = match (&args.gt, &args.gt_format) {
        (Some(p), Some(_)) => Some(gt_format(&args, p)?),
        _ => None,
    };
    crate::record_cli::run(crate::record_cli::RunArgs {
        input: args.input,
        out: args.out,
        config: args.config,
        gt: args.gt,
        gt_format,
        topic: args.topic,
        no_recording: args.no_recording,
    })
}

#[cfg(not(feature = "mcap"))]
fn run_mcap(args: RunArgs) -> anyhow::Result<()> {
    bail!(
        "{}: MCAP input needs the `mcap` feature",
        args.input.display()
    )
}

fn progress_bar(len: u64) -> indicatif::ProgressBar {
    if !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(len);
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} scans {elapsed} eta {eta}")
    {
        bar.set_style(style);
    }
    bar
}

fn print_summary(args: &RunArgs, run: &OfflineRun, secs: f64) {
    let m = &run.metrics;
    println!(
        "egomap run: {} → {}",
        args.input.display(),
        args.out.display()
    );
    println!(
        "  scans {}  failed {}  points/scan (median) {:.0}  wall time {secs:.1} s",
        m.scans, m.failed_scans, m.points_per_scan_median
    );
    let t = &m.time_per_scan_ms;
    let r = m.register_and_update_ms.unwrap_or_default();
    println!(
        "  time/scan ms: median {:.1}  p95 {:.1}  max {:.1}   (register + map update: median {:.1})",
        t.median, t.p95, t.max, r.median
    );
    let stage = |f: fn(&egomap::pipeline::StageTimings) -> f64| {
        let ms: Vec<f64> = run.estimates.iter().map(|e| f(&e.timings) * 1e3).collect();
        egomap::eval::TimeStats::of(&ms).median
    };
    println!(
        "  stage medians ms: preprocess {:.1}  deskew {:.1}  register {:.1}  map update {:.1}  recentre {:.1}",
        stage(|t| t.preprocess_secs),
        stage(|t| t.deskew_secs),
        stage(|t| t.register_secs),
        stage(|t| t.update_map_secs),
        stage(|t| t.recentre_secs),
    );
    let mut terminations: Vec<(&str, usize)> = Vec::new();
    for e in &run.estimates {
        let name = match (e.source, e.registration) {
            (egomap::pipeline::PoseSource::OdometryGate, _) | (_, None) => e.source.name(),
            (_, Some(r)) => r.termination.name(),
        };
        match terminations.iter_mut().find(|(n, _)| *n == name) {
            Some((_, count)) => *count += 1,
            None => terminations.push((name, 1)),
        }
    }
    let listed: Vec<String> = terminations
        .iter()
        .map(|(n, c)| format!("{n} {c}"))
        .collect();
    println!("  registration: {}", listed.join("  "));
    if let (Some(ate), Some(rt), Some(rr)) =
        (m.ate_rmse_m, m.rpe_trans_median_m, m.rpe_rot_median_deg)
    {
        println!("  ATE (aligned) {ate:.4} m   RPE median {rt:.4} m {rr:.3}°");
    }
    for (path, e) in run.failures.iter().take(5) {
        println!("  failed {}: {e}", path.display());
    }
    for (path, e) in run.unreadable.iter().take(5) {
        println!("  unreadable {}: {e}", path.display());
    }
    println!("  wrote trajectory.tum, metrics.json, trajectory.png, map.png");
}

fn read_points(path: &Path) -> anyhow::Result<Vec<Vector3<f64>>> {
    let cloud = read_frame(path).with_context(|| format!("reading {}", path.display()))?;
    Ok(cloud
        .positions
        .iter()
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .map(|p| p.cast())
        .collect())
}

fn read_matrix(path: &Path) -> anyhow::Result<Pose> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let v: Vec<f64> = text
        .split(|c: char| c.is_whitespace() || c == ',')
        .filter(|s| !s.is_empty())
        .map(str::parse)
        .collect::<Result<_, _>>()
        .with_context(|| format!("{}: not a list of numbers", path.display()))?;
    if v.len() != 16 && v.len() != 12 {
        bail!(
            "{}: expected 16 or 12 numbers, found {}",
            path.display(),
            v.len()
        );
    }
    let mut m = Matrix4::identity();
    for (k, x) in v.iter().take(12).enumerate() {
        m[(k / 4, k % 4)] = *x;
    }
    let r = Rotation3::from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned());
    Ok(Pose::from_parts(
        Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        r.into(),
    ))
}

/// `egomap align`.
pub fn align(args: AlignArgs) -> anyhow::Result<()> {
    let config = load_config(args.config.as_deref())?;
    let source = read_points(&args.source)?;
    let target = read_points(&args.target)?;
    let init = match &args.init {
        Some(p) => read_matrix(p)?,
        None => Pose::identity(),
    };
    let a = egomap::registration::align(&source, &target, &init, &config.map, &config.registration);
    let m = a.target_from_source.to_homogeneous();
    let rows: Vec<[f64; 4]> = (0..4)
        .map(|i| [m[(i, 0)], m[(i, 1)], m[(i, 2)], m[(i, 3)]])
        .collect();
    let time_ms = (a.target_secs + a.register_secs) * 1e3;
    if args.json {
        let doc = serde_json::json!({
            "T_target_source": rows,
            "termination": a.result.termination.name(),
            "iterations": a.result.iterations,
            "time_ms": time_ms,
            "target_ms": a.target_secs * 1e3,
            "register_ms": a.register_secs * 1e3,
            "inliers": a.result.inliers,
            "candidates": a.result.candidates,
            "residual": a.result.residual,
            "condition": a.result.condition,
        });
        println!("{doc}");
    } else {
        println!("T_target_source (p_target = T · p_source):");
        for r in &rows {
            println!(
                "  {:>12.6} {:>12.6} {:>12.6} {:>12.6}",
                r[0], r[1], r[2], r[3]
            );
        }
        println!(
            "termination {}  iterations {}  time {time_ms:.1} ms (target {:.1} ms, register {:.1} ms)",
            a.result.termination.name(),
            a.result.iterations,
            a.target_secs * 1e3,
            a.register_secs * 1e3
        );
    }
    Ok(())
}
