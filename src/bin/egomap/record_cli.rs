//! `egomap run` and `egomap replay` (offline), `egomap sim --format mcap`: arguments and output.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use egomap::app::{McapScans, RunOptions, RunSummary, read_ground_truth, run_offline};
use egomap::io::mcap::read::{ReadOptions, list_topics};
use egomap::trajectory::StampedPose;

/// `egomap run INPUT --out DIR`.
#[derive(clap::Args)]
pub struct RunArgs {
    /// An MCAP file: our `egomap.v1.Scan` channels or ROS 2 `sensor_msgs/msg/PointCloud2`.
    pub input: PathBuf,
    /// Output folder: trajectory.tum, metrics.json, trajectory.png, map.png, recording.mcap.
    #[arg(long, default_value = "out/run")]
    pub out: PathBuf,
    /// Configuration file (default: the built-in defaults).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Ground truth (kitti, tum or balm); default: the recording's own `/egomap/gt/pose`.
    #[arg(long)]
    pub gt: Option<PathBuf>,
    /// Format of `--gt` (default: detected from the content).
    #[arg(long)]
    pub gt_format: Option<egomap::io::poses::PoseFormat>,
    /// Read scans only from this topic (default: every scan channel).
    #[arg(long)]
    pub topic: Option<String>,
    /// Do not write `recording.mcap`.
    #[arg(long)]
    pub no_recording: bool,
}

/// `egomap replay FILE.mcap`.
#[derive(clap::Args)]
pub struct ReplayArgs {
    /// The recording.
    pub input: PathBuf,
    /// Playback rate (1 = recorded speed).
    #[arg(long, conflicts_with = "max_speed")]
    pub rate: Option<f64>,
    /// As fast as possible (the default for offline replay).
    #[arg(long)]
    pub max_speed: bool,
    /// Publish the scans (and odometry) over Zenoh to a server instead of processing them here.
    #[arg(long)]
    pub publish: bool,
    /// Key prefix to publish under (with `--publish`).
    #[arg(long, default_value = "egomap/robot")]
    pub prefix: String,
    /// Zenoh configuration file (with `--publish`).
    #[arg(long)]
    pub zenoh: Option<PathBuf>,
    /// Output folder of the offline replay.
    #[arg(long, default_value = "out/replay")]
    pub out: PathBuf,
    /// Configuration file (default: the built-in defaults).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Read scans only from this topic.
    #[arg(long)]
    pub topic: Option<String>,
}

fn load_config(path: Option<&Path>) -> Result<egomap::Config> {
    Ok(match path {
        Some(path) => egomap::Config::from_path(path)?,
        None => egomap::Config::default(),
    })
}

/// The ground truth: `--gt`, else the recording's own (`None` when it has none).
fn ground_truth(
    input: &Path,
    gt: Option<&Path>,
    format: Option<egomap::io::poses::PoseFormat>,
) -> Result<Option<Vec<StampedPose>>> {
    if let Some(path) = gt {
        return Ok(Some(egomap::app::evaluate::read_trajectory(path, format)?));
    }
    let (poses, bad) = read_ground_truth(input)?;
    if bad > 0 {
        eprintln!("warning: {bad} malformed ground-truth poses skipped");
    }
    Ok((!poses.is_empty()).then_some(poses))
}

/// Processes an MCAP file offline and prints what it wrote.
fn process(
    input: &Path,
    topic: Option<String>,
    gt: Option<Vec<StampedPose>>,
    options: &RunOptions,
    config: &egomap::Config,
) -> Result<()> {
    let read = ReadOptions {
        scan_topic: topic,
        ..ReadOptions::default()
    };
    let mut scans = McapScans::open(input, read)?;
    let result = run_offline(config, scans.by_ref(), gt.as_deref(), options);
    if let Some(warning) = scans.warning() {
        eprintln!("warning: {warning}");
    }
    let summary = match result {
        Err(egomap::app::RunError::NoScans(why)) => {
            let (topics, _) = list_topics(input)?;
            let names: Vec<_> = topics
                .iter()
                .map(|t| format!("{} [{}]", t.topic, t.schema_name))
                .collect();
            let why = why.map(|w| format!(" ({w})")).unwrap_or_default();
            bail!(
                "{}: no scans{why}; topics: {}",
                input.display(),
                names.join(", ")
            );
        }
        other => other?,
    };
    print_summary(&summary);
    Ok(())
}

fn print_summary(s: &RunSummary) {
    let m = &s.outputs.metrics;
    for e in s.read_errors.iter().take(5) {
        eprintln!("skipped: {e}");
    }
    println!(
        "{} scans ({} failed, {} unreadable), {:.1} s of sensor time in {:.2} s wall ({:.1}x real time), {:.1} ms/scan median",
        m.scans,
        m.failed_scans,
        s.read_errors.len(),
        s.sensor_secs,
        s.wall_secs,
        s.sensor_secs / s.wall_secs.max(1e-9),
        m.time_per_scan_ms.median
    );
    if let (Some(ate), Some(rpe)) = (m.ate_rmse_m, m.rpe_trans_median_m) {
        println!("ATE {ate:.3} m RMSE, RPE {rpe:.3} m median per scan");
    }
    for path in [
        &s.outputs.trajectory,
        &s.outputs.metrics_path,
        &s.outputs.trajectory_png,
        &s.outputs.map_png,
    ] {
        println!("wrote {}", path.display());
    }
    if let Some(r) = &s.recording {
        println!(
            "wrote {} ({:.1} MB, open it in Foxglove)",
            s.outputs
                .trajectory
                .with_file_name("recording.mcap")
                .display(),
            r.file_bytes as f64 / 1e6
        );
    }
}

/// `egomap run`.
pub fn run(args: RunArgs) -> Result<()> {
    if args.input.is_dir() {
        bail!(
            "{}: folders of frames are read by the pipeline's own `run`; this build reads MCAP files",
            args.input.display()
        );
    }
    let config = load_config(args.config.as_deref())?;
    let gt = ground_truth(&args.input, args.gt.as_deref(), args.gt_format)?;
    let mut options = RunOptions::new(&args.out);
    options.record = !args.no_recording;
    process(&args.input, args.topic, gt, &options, &config)
}

/// `egomap replay`.
pub fn replay(args: ReplayArgs) -> Result<()> {
    if let Some(rate) = args.rate
        && !(rate > 0.0 && rate.is_finite())
    {
        bail!("--rate must be a positive number, got {rate}");
    }
    if args.publish {
        #[cfg(feature = "zenoh")]
        return crate::publish::publish(&args);
        #[cfg(not(feature = "zenoh"))]
        bail!("--publish needs the zenoh feature");
    }
    let config = load_config(args.config.as_deref())?;
    let gt = ground_truth(&args.input, None, None)?;
    let mut options = RunOptions::new(&args.out);
    options.rate = if args.max_speed { None } else { args.rate };
    process(&args.input, args.topic.clone(), gt, &options, &config)
}

/// `egomap sim --format mcap --out FILE.mcap`.
pub fn sim_mcap(out: &Path, options: &egomap::sim::DatasetOptions) -> Result<()> {
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let started = std::time::Instant::now();
    let config = egomap::io::mcap::record::RecorderConfig::default();
    let s = egomap::app::write_sim_mcap(out, options, &config)?;
    println!(
        "wrote {} scans ({} points, {} odometry samples, ground truth on {}) to {} ({:.1} MB) in {:.1} s",
        s.frames,
        s.points,
        s.odom_samples,
        egomap::app::TOPIC_GT_POSE,
        out.display(),
        s.stats.file_bytes as f64 / 1e6,
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
