//! `egomap replay` (offline: the runner of `egomap run`, paced) and `egomap sim --format mcap`:
//! arguments and output.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use egomap::app::{RunOptions, SourceOptions};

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
    /// The Zenoh session (with `--publish`): `--zenoh FILE`, `--connect`, `--listen`.
    #[command(flatten)]
    pub zenoh: crate::common::ZenohArgs,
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
    let config = crate::common::load_config(args.config.as_deref())?;
    let source = SourceOptions {
        scan_topic: args.topic.clone(),
        ..SourceOptions::default()
    };
    let mut options = RunOptions::new(&args.out);
    options.rate = if args.max_speed { None } else { args.rate };
    crate::run_cmd::run_and_print(&config, &args.input, &source, &options)
}

/// `egomap sim --format mcap --out FILE.mcap`.
pub fn sim_mcap(
    out: &Path,
    options: &egomap::sim::DatasetOptions,
    lines: Option<&egomap::sim::LaserOptions>,
) -> Result<()> {
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let started = std::time::Instant::now();
    let config = egomap::io::mcap::record::RecorderConfig::default();
    let s = match lines {
        Some(rotator) => egomap::app::write_sim_lines_mcap(out, options, rotator, &config)?,
        None => egomap::app::write_sim_mcap(out, options, &config)?,
    };
    let what = if lines.is_some() {
        "wrote the lines and rotator angles of"
    } else {
        "wrote"
    };
    println!(
        "{what} {} scans ({} points, {} odometry samples, ground truth on {}) to {} ({:.1} MB) in {:.1} s",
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
