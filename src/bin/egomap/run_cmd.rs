//! `egomap run` and `egomap align`: argument parsing and printing around the library.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};

use crate::common::load_config;
use egomap::Config;
use egomap::app::{RunOptions, RunSummary, SourceOptions};
use egomap::io::frames::read_frame;
use egomap::math::Pose;
use nalgebra::{Matrix4, Rotation3, Translation3, Vector3};

/// Arguments of `egomap run`.
#[derive(clap::Args)]
pub struct RunArgs {
    /// A folder of frames (.pcd / .bin, file-name order), an `egomap sim` dataset folder, or an
    /// MCAP file (our `egomap.v1.Scan` channels or ROS 2 `sensor_msgs/msg/PointCloud2`).
    input: PathBuf,
    /// Output folder: trajectory.tum, metrics.json, trajectory.png, map.png, recording.mcap.
    #[arg(long)]
    out: PathBuf,
    /// Ground-truth trajectory (default: a sim dataset's gt.tum, an MCAP file's own
    /// `/egomap/gt/pose`).
    #[arg(long)]
    gt: Option<PathBuf>,
    /// Format of --gt: kitti, tum or balm (detected from the file when absent).
    #[arg(long, value_enum)]
    gt_format: Option<crate::choices::PoseFormatArg>,
    /// Configuration file (default: built-in defaults = config/egomap.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// MCAP input: read scans only from this topic (default: every scan channel).
    #[arg(long)]
    topic: Option<String>,
    /// Do not write `recording.mcap` into the output folder.
    #[arg(long)]
    no_recording: bool,
    /// A folder of frames without stamps: seconds between two frames (default 0.1, or the
    /// ground truth's times where known).
    #[arg(long, conflicts_with = "frame_times")]
    frame_period: Option<f64>,
    /// A folder of frames: a file with one time (s) per frame, in order (first number a line).
    #[arg(long)]
    frame_times: Option<PathBuf>,
    /// Skip this many inputs at the start.
    #[arg(long, default_value_t = 0)]
    skip: usize,
    /// Process at most this many inputs (after --skip).
    #[arg(long)]
    n_scans: Option<usize>,
    /// Also write the final map into this folder: map.ply (cell centres, surfel normals, level,
    /// log-odds) and map.pcd.
    #[arg(long, value_name = "DIR")]
    save_map: Option<PathBuf>,
    /// Draw map.png from the cells between these heights only (m, world frame), e.g.
    /// `--map-slice 0.3 2.2` for the walls of a storey under its ceiling.
    #[arg(long, num_args = 2, value_names = ["Z_MIN", "Z_MAX"], allow_negative_numbers = true)]
    map_slice: Option<Vec<f64>>,
    /// Also run the allocentric layer (keyframes, loop closures, pose graph, `[slam]`): writes
    /// trajectory_slam.tum and a `slam` section in metrics.json.
    #[arg(long)]
    slam: bool,
    /// Insert scans at the odometry prior's poses, without registration (as `egomap serve
    /// --no-registration`).
    #[arg(long)]
    no_registration: bool,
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
    /// No initial guess: FPFH features, RANSAC, then the normal refinement, verified
    /// (`[registration.global]`).
    #[arg(long, conflicts_with = "init")]
    global: bool,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
    /// Configuration file.
    #[arg(long)]
    config: Option<PathBuf>,
}

/// `egomap run`.
pub fn run(args: RunArgs) -> anyhow::Result<()> {
    let config = load_config(args.config.as_deref())?;
    let source = SourceOptions {
        ground_truth: args.gt,
        ground_truth_format: args.gt_format.map(Into::into),
        scan_topic: args.topic,
        frame_period_secs: args.frame_period,
        frame_times: args.frame_times,
        skip: args.skip,
        max_scans: args.n_scans,
    };
    let mut options = RunOptions::new(&args.out);
    options.save_map = args.save_map;
    options.slam = args.slam;
    options.no_registration = args.no_registration;
    options.map_slice = match args.map_slice.as_deref() {
        Some(&[lo, hi]) if lo <= hi => Some((lo, hi)),
        Some(z) => anyhow::bail!("--map-slice {z:?}: two heights, Z_MIN not above Z_MAX"),
        None => None,
    };
    #[cfg(feature = "mcap")]
    {
        options.record = !args.no_recording;
    }
    run_and_print(&config, &args.input, &source, &options)
}

/// Runs `input` offline with a progress bar and prints the summary; an error when no scan got
/// a pose.
pub(crate) fn run_and_print(
    config: &Config,
    input: &Path,
    source: &SourceOptions,
    options: &RunOptions,
) -> anyhow::Result<()> {
    let bar = progress_bar();
    let summary = egomap::app::run(config, input, source, options, |total| {
        if let Some(total) = total {
            bar.set_length(total as u64);
        }
        bar.inc(1);
    });
    bar.finish_and_clear();
    let summary = summary?;
    print_summary(input, options, &summary)
}

fn print_summary(input: &Path, options: &RunOptions, summary: &RunSummary) -> anyhow::Result<()> {
    if let Some(warning) = &summary.warning {
        eprintln!("warning: {warning}");
    }
    println!(
        "egomap run: {} → {}",
        input.display(),
        options.out_dir.display()
    );
    println!("{summary}");
    if summary.accepted() == 0 {
        let first = summary.failures.iter().chain(&summary.skipped).next();
        let why = first.map(|e| format!(": {e}")).unwrap_or_default();
        // Scans that were read and refused are results (the summary gives each reason); an
        // input of which nothing could be read is an error.
        if summary.failures.is_empty() {
            bail!("{}: no scan got a pose{why}", input.display());
        }
        eprintln!("warning: {}: no scan got a pose{why}", input.display());
    }
    Ok(())
}

fn progress_bar() -> indicatif::ProgressBar {
    if !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(0);
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} scans {elapsed} eta {eta}")
    {
        bar.set_style(style);
    }
    bar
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
    if args.global {
        return align_global(&source, &target, &config, args.json);
    }
    let init = match &args.init {
        Some(p) => read_matrix(p)?,
        None => Pose::identity(),
    };
    let a = egomap::registration::align(&source, &target, &init, &config.map, &config.registration);
    let rows = matrix_rows(&a.target_from_source);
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
        print_matrix(&rows);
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

fn matrix_rows(pose: &Pose) -> Vec<[f64; 4]> {
    let m = pose.to_homogeneous();
    (0..4)
        .map(|i| [m[(i, 0)], m[(i, 1)], m[(i, 2)], m[(i, 3)]])
        .collect()
}

fn print_matrix(rows: &[[f64; 4]]) {
    println!("T_target_source (p_target = T · p_source):");
    for r in rows {
        println!(
            "  {:>12.6} {:>12.6} {:>12.6} {:>12.6}",
            r[0], r[1], r[2], r[3]
        );
    }
}

/// `egomap align --global`.
fn align_global(
    source: &[Vector3<f64>],
    target: &[Vector3<f64>],
    config: &Config,
    json: bool,
) -> anyhow::Result<()> {
    let Some(a) =
        egomap::registration::align_pair_global(source, target, &config.map, &config.registration)
    else {
        bail!("global registration found no hypothesis (too few keypoints or correspondences)");
    };
    let rows = matrix_rows(&a.target_from_source);
    let time_ms = a.secs * 1e3;
    let inlier_fraction = a.verification.inlier_fraction();
    if json {
        let doc = serde_json::json!({
            "T_target_source": rows,
            "termination": a.result.termination.name(),
            "iterations": a.result.iterations,
            "time_ms": time_ms,
            "inlier_fraction": inlier_fraction,
            "ransac_inliers": a.ransac_inliers,
            "correspondences": a.correspondences,
            "keypoints": [a.keypoints.0, a.keypoints.1],
            "voxel_m": a.voxel_m,
            "residual": a.result.residual,
        });
        println!("{doc}");
    } else {
        print_matrix(&rows);
        println!(
            "termination {}  iterations {}  time {time_ms:.1} ms  verified {:.2} of the points on \
             the target's surfels  RANSAC {} of {} correspondences  keypoints {} / {} ({:.2} m voxel)",
            a.result.termination.name(),
            a.result.iterations,
            inlier_fraction,
            a.ransac_inliers,
            a.correspondences,
            a.keypoints.0,
            a.keypoints.1,
            a.voxel_m
        );
    }
    Ok(())
}
