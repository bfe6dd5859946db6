//! `egomap run`: argument parsing and printing around the library's offline runner.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use anyhow::bail;

use crate::common::load_config;
use egomap::Config;
use egomap::app::{RunOptions, RunSummary, SourceOptions};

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
    /// Draw map.png (and with --slam map_global.png) from the cells between these heights only
    /// (m, world frame), e.g. `--map-slice 0.3 2.2` for the walls of a storey under its ceiling.
    #[arg(long, num_args = 2, value_names = ["Z_MIN", "Z_MAX"], allow_negative_numbers = true)]
    map_slice: Option<Vec<f64>>,
    /// Also run the allocentric layer (keyframes, loop closures, pose graph, `[slam]`): writes
    /// trajectory_slam.tum, map_global.png and a `slam` section in metrics.json.
    #[arg(long)]
    slam: bool,
    /// Insert scans at the odometry prior's poses, without registration (as `egomap serve
    /// --no-registration`).
    #[arg(long)]
    no_registration: bool,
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
