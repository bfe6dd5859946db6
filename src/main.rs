//! The `egomap` command line: parses arguments and calls the library.

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "egomap",
    version,
    about = "Egocentric multi-resolution lidar map server"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Checks a configuration file and prints it with every default filled in.
    Config {
        /// The TOML file to check.
        path: std::path::PathBuf,
    },
    /// Writes a simulated dataset: PCD frames with per-point time, gt.tum and odom.tum.
    Sim(SimArgs),
}

#[derive(clap::Args)]
struct SimArgs {
    /// Output folder (created if missing).
    #[arg(long)]
    out: std::path::PathBuf,
    /// Simulated seconds.
    #[arg(long, default_value_t = 30.0)]
    seconds: f64,
    /// Seed of path variation, noise and odometry drift.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// World: indoor, outdoor or mixed.
    #[arg(long, default_value = "indoor")]
    world: String,
    /// Scanner: rotating2d, vlp16 or os1-64.
    #[arg(long, default_value = "rotating2d")]
    scanner: String,
    /// Platform: mav (any world) or car (outdoor).
    #[arg(long, default_value = "mav")]
    platform: String,
    /// Output format (pcd; mcap is not implemented yet).
    #[arg(long, default_value = "pcd")]
    format: String,
    /// Add two people walking through the storey (indoor and mixed worlds).
    #[arg(long)]
    walking_people: bool,
}

fn sim(args: SimArgs) -> anyhow::Result<()> {
    let options = egomap::sim::DatasetOptions {
        seconds: args.seconds,
        seed: args.seed,
        world: args.world,
        scanner: args.scanner.parse()?,
        platform: args.platform.parse()?,
        format: args.format.parse()?,
        walking_people: args.walking_people,
    };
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

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Config { path } => {
            let config = egomap::Config::from_path(&path)?;
            print!("{}", toml::to_string_pretty(&config)?);
        }
        Command::Sim(args) => sim(args)?,
    }
    Ok(())
}
