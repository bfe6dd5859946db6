//! `egomap replay FILE.mcap`: offline through the runner of `egomap run` (paced), or published
//! over Zenoh to a server with `--publish` (`publish.rs`).

use std::path::PathBuf;

use anyhow::{Result, bail};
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
    /// Publish the scans (and odometry and IMU samples) over Zenoh to a server instead of
    /// processing them here.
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
    crate::run::run_and_print(&config, &args.input, &source, &options)
}
