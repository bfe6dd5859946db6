//! `egomap sim`: a simulated dataset with ground truth and a drifting odometry prior.

use crate::choices::{PlatformArg, ScannerArg, SimFormatArg, WorldArg, name};

#[derive(clap::Args)]
pub struct SimArgs {
    /// Output folder (created if missing).
    #[arg(long)]
    out: std::path::PathBuf,
    /// Simulated seconds.
    #[arg(long, default_value_t = 30.0)]
    seconds: f64,
    /// Seed of path variation, noise and odometry drift.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// World.
    #[arg(long, value_enum, default_value_t = WorldArg::Indoor)]
    world: WorldArg,
    /// Scanner.
    #[arg(long, value_enum, default_value_t = ScannerArg::Rotating2d)]
    scanner: ScannerArg,
    /// Platform: mav (any world) or car (outdoor).
    #[arg(long, value_enum, default_value_t = PlatformArg::Mav)]
    platform: PlatformArg,
    /// Output format: pcd (a folder) or mcap (`--out` is then the file).
    #[arg(long, value_enum, default_value_t = SimFormatArg::Pcd)]
    format: SimFormatArg,
    /// Add two people walking through the storey (indoor and mixed worlds).
    #[arg(long)]
    walking_people: bool,
}

pub fn run(args: SimArgs) -> anyhow::Result<()> {
    let mcap = args.format == SimFormatArg::Mcap;
    let options = egomap::sim::DatasetOptions {
        seconds: args.seconds,
        seed: args.seed,
        world: name(&args.world),
        scanner: name(&args.scanner).parse()?,
        platform: name(&args.platform).parse()?,
        format: egomap::sim::DatasetFormat::Pcd,
        walking_people: args.walking_people,
    };
    #[cfg(feature = "mcap")]
    if mcap {
        return crate::record_cli::sim_mcap(&args.out, &options);
    }
    #[cfg(not(feature = "mcap"))]
    if mcap {
        anyhow::bail!("--format mcap needs the mcap feature");
    }
    let started = std::time::Instant::now();
    let summary = egomap::sim::write_dataset(&args.out, &options)?;
    println!(
        "wrote {} scans ({} points, {} odometry samples) to {} in {:.1} s",
        summary.frames,
        summary.points,
        summary.odom_samples,
        summary.out.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
