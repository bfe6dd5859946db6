//! The `egomap` command line: parses arguments and calls the library.

use anyhow::Context;
use clap::{Parser, Subcommand};
use std::path::PathBuf;

#[cfg(feature = "mcap")]
mod record_cli;
#[cfg(all(feature = "zenoh", feature = "mcap"))]
mod record_zenoh_cli;
#[cfg(feature = "zenoh")]
mod server_cli;
#[cfg(feature = "zenoh")]
mod server_output;

mod run_cmd;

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
    /// Runs the Zenoh map server: scans in, poses, map and obstacle queries out.
    #[cfg(feature = "zenoh")]
    Serve(server_cli::ServeArgs),
    /// Asks a running server (nearest, occupancy, box, ray, path, snapshot, status).
    #[cfg(feature = "zenoh")]
    Query(server_cli::QueryArgs),
    /// Writes a simulated dataset: PCD frames with per-point time, gt.tum and odom.tum.
    Sim(SimArgs),
    /// Offline odometry over a folder of frames (PCD/KITTI, or an `egomap sim` dataset).
    Run(run_cmd::RunArgs),
    /// Pairwise registration: prints T_target_source (p_target = T · p_source).
    Align(run_cmd::AlignArgs),
    /// A simulated MAV flight mapped live by the server on loopback: progress, summary, pictures.
    #[cfg(all(feature = "zenoh", feature = "mcap"))]
    Demo(record_zenoh_cli::DemoArgs),
    /// Records a server's key space (scans, poses, deltas, status, snapshots) into MCAP.
    #[cfg(all(feature = "zenoh", feature = "mcap"))]
    Record(record_zenoh_cli::RecordArgs),
    /// Replays a recording through the pipeline (offline, optionally paced) or over Zenoh.
    #[cfg(feature = "mcap")]
    Replay(record_cli::ReplayArgs),
    /// Compares an estimated trajectory with ground truth: ATE, RPE, KITTI drift.
    Eval(EvalArgs),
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
    /// Output format: pcd (a folder) or mcap (`--out` is then the file).
    #[arg(long, default_value = "pcd")]
    format: String,
    /// Add two people walking through the storey (indoor and mixed worlds).
    #[arg(long)]
    walking_people: bool,
}

fn sim(args: SimArgs) -> anyhow::Result<()> {
    let mcap = args.format == "mcap";
    let options = egomap::sim::DatasetOptions {
        seconds: args.seconds,
        seed: args.seed,
        world: args.world,
        scanner: args.scanner.parse()?,
        platform: args.platform.parse()?,
        format: if mcap {
            egomap::sim::DatasetFormat::Pcd
        } else {
            args.format.parse()?
        },
        walking_people: args.walking_people,
    };
    #[cfg(feature = "mcap")]
    if mcap {
        return record_cli::sim_mcap(&args.out, &options);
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

#[derive(clap::Args)]
struct EvalArgs {
    /// The estimated trajectory.
    est: PathBuf,
    /// The ground truth.
    gt: PathBuf,
    /// Format of the estimate: kitti, tum or balm (default: detected from the content).
    #[arg(long)]
    est_format: Option<egomap::io::poses::PoseFormat>,
    /// Format of the ground truth: kitti, tum or balm (default: detected from the content).
    #[arg(long)]
    gt_format: Option<egomap::io::poses::PoseFormat>,
    /// A KITTI `times.txt` giving the ground-truth poses their times.
    #[arg(long)]
    gt_times: Option<PathBuf>,
    /// Turn KITTI cam0 ground truth into velodyne poses (`P_i · Tr`): a `calib.txt`, or `00`
    /// for sequence 00's calibration.
    #[arg(long)]
    kitti_calib: Option<String>,
    /// Largest time difference (s) for pairing poses by time.
    #[arg(long, default_value_t = 0.02)]
    max_dt: f64,
    /// Write the metrics as JSON (the `metrics.json` ground-truth keys).
    #[arg(long)]
    json: Option<PathBuf>,
    /// Draw `trajectory.png` here.
    #[arg(long)]
    png: Option<PathBuf>,
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Config { path } => {
            let config = egomap::Config::from_path(&path)?;
            print!("{}", toml::to_string_pretty(&config)?);
        }
        #[cfg(feature = "zenoh")]
        Command::Serve(args) => server_cli::serve(args)?,
        #[cfg(feature = "zenoh")]
        Command::Query(args) => server_cli::query(args)?,
        Command::Sim(args) => sim(args)?,
        Command::Run(args) => run_cmd::run(args)?,
        Command::Align(args) => run_cmd::align(args)?,
        Command::Eval(args) => eval(&args)?,
        #[cfg(all(feature = "zenoh", feature = "mcap"))]
        Command::Demo(args) => record_zenoh_cli::demo(args)?,
        #[cfg(all(feature = "zenoh", feature = "mcap"))]
        Command::Record(args) => record_zenoh_cli::record(args)?,
        #[cfg(feature = "mcap")]
        Command::Replay(args) => record_cli::replay(args)?,
    }
    Ok(())
}

fn read_trajectory(
    path: &std::path::Path,
    format: Option<egomap::io::poses::PoseFormat>,
) -> anyhow::Result<Vec<egomap::trajectory::StampedPose>> {
    use egomap::io::poses::{PoseFormat, read_poses};
    let format = match format {
        Some(f) => f,
        None => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read {} as a text trajectory", path.display()))?;
            PoseFormat::detect(&text)
                .with_context(|| format!("{}: cannot tell the format, pass it", path.display()))?
        }
    };
    Ok(read_poses(path, format)?)
}

fn eval(args: &EvalArgs) -> anyhow::Result<()> {
    use egomap::io::poses;
    let est = read_trajectory(&args.est, args.est_format)?;
    let mut gt = read_trajectory(&args.gt, args.gt_format)?;
    if let Some(times) = &args.gt_times {
        poses::attach_kitti_times(&mut gt, times)?;
    }
    if let Some(calib) = &args.kitti_calib {
        let cam0_from_velo = match calib.as_str() {
            "00" => poses::kitti00_cam0_from_velo(),
            file => poses::parse_kitti_calib(&std::fs::read_to_string(file)?)
                .with_context(|| format!("{file}: bad calibration"))?,
        };
        gt = poses::kitti_velodyne_poses(&gt, &cam0_from_velo);
    }
    let matched = egomap::eval::match_poses(&est, &gt, args.max_dt)?;
    let accuracy = egomap::eval::Accuracy::of(&matched);
    print_accuracy(&accuracy, est.len(), gt.len());
    if let Some(out) = &args.json {
        std::fs::write(out, serde_json::to_string_pretty(&accuracy)? + "\n")
            .with_context(|| format!("cannot write {}", out.display()))?;
    }
    if let Some(out) = &args.png {
        egomap::plot::trajectory_png(out, &est, Some(&gt))?;
    }
    Ok(())
}

fn print_accuracy(a: &egomap::eval::Accuracy, est: usize, gt: usize) {
    let value =
        |v: Option<f64>, unit: &str| v.map_or("n/a".to_string(), |v| format!("{v:.4} {unit}"));
    println!(
        "matched poses      {} (of {est} estimated, {gt} ground truth)",
        a.matched_poses
    );
    println!("ATE RMSE           {}", value(a.ate_rmse_m, "m"));
    println!(
        "RPE per step       trans median {}, rmse {}, max {}",
        value(a.rpe_trans_median_m, "m"),
        value(a.rpe_trans_rmse_m, "m"),
        value(a.rpe_trans_max_m, "m")
    );
    println!(
        "                   rot median {}, rmse {}",
        value(a.rpe_rot_median_deg, "deg"),
        value(a.rpe_rot_rmse_deg, "deg")
    );
    match (a.drift_percent, a.drift_rot_deg_per_100m) {
        (Some(t), Some(r)) => println!("KITTI drift        {t:.3} %, {r:.4} deg/100 m"),
        _ => println!("KITTI drift        n/a (path shorter than 100 m)"),
    }
}
