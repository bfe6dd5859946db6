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
    /// Write no IMU (by default a MEMS-like 200 Hz IMU goes into `imu.csv`, or the MCAP file's
    /// `/egomap/imu` channel).
    #[arg(long)]
    no_imu: bool,
    /// What an MCAP file holds: assembled 3D scans, or the rotating 2D laser's raw lines and
    /// the rotator's angle readings (`egomap run` assembles them).
    #[arg(long, default_value = "scans", value_parser = ["scans", "lines"])]
    output: String,
    /// With `--output lines`: rotator readings per second.
    #[arg(long, default_value_t = 100.0)]
    angle_rate_hz: f64,
    /// With `--output lines`: each reading up to this late after its slot (ms).
    #[arg(long, default_value_t = 1.0)]
    angle_jitter_ms: f64,
    /// With `--output lines`: one echo per beam only (no second echo at edges).
    #[arg(long)]
    no_second_echoes: bool,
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
        imu: !args.no_imu,
    };
    let lines = (args.output == "lines").then(|| egomap::sim::LaserOptions {
        angle_rate_hz: args.angle_rate_hz,
        angle_jitter_secs: args.angle_jitter_ms * 1e-3,
        angle_outages: Vec::new(),
        second_echoes: !args.no_second_echoes,
    });
    if lines.is_some() && !mcap {
        anyhow::bail!("--output lines needs --format mcap");
    }
    #[cfg(feature = "mcap")]
    if mcap {
        return sim_mcap(&args.out, &options, lines.as_ref());
    }
    #[cfg(not(feature = "mcap"))]
    if mcap {
        anyhow::bail!("--format mcap needs the mcap feature");
    }
    let started = std::time::Instant::now();
    let summary = egomap::sim::write_dataset(&args.out, &options)?;
    println!(
        "wrote {} scans ({} points, {} odometry samples, {} IMU samples) to {} in {:.1} s",
        summary.frames,
        summary.points,
        summary.odom_samples,
        summary.imu_samples,
        summary.out.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// `egomap sim --format mcap --out FILE.mcap`.
#[cfg(feature = "mcap")]
fn sim_mcap(
    out: &std::path::Path,
    options: &egomap::sim::DatasetOptions,
    lines: Option<&egomap::sim::LaserOptions>,
) -> anyhow::Result<()> {
    use anyhow::Context as _;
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
        "{what} {} scans ({} points, {} odometry samples, {} IMU samples, ground truth on {}) to {} ({:.1} MB) in {:.1} s",
        s.frames,
        s.points,
        s.odom_samples,
        s.imu_samples,
        egomap::app::TOPIC_GT_POSE,
        out.display(),
        s.stats.file_bytes as f64 / 1e6,
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
