//! The `egomap` command line: one file per verb; each parses its arguments, calls the library
//! (`egomap::app`, `egomap::server`) and prints what it returns.

use clap::{Parser, Subcommand};

mod align;
mod choices;
mod common;
mod config;
#[cfg(all(feature = "zenoh", feature = "mcap"))]
mod demo;
mod eval;
#[cfg(all(feature = "zenoh", feature = "mcap"))]
mod publish;
#[cfg(feature = "zenoh")]
mod query;
#[cfg(feature = "zenoh")]
mod query_output;
#[cfg(all(feature = "zenoh", feature = "mcap"))]
mod record;
#[cfg(feature = "mcap")]
mod replay;
mod run;
#[cfg(feature = "zenoh")]
mod serve;
mod sim;
#[cfg(feature = "zenoh")]
mod view;

#[derive(Parser)]
#[command(
    name = "egomap",
    version,
    about = "Egocentric multi-resolution lidar map server"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    #[command(flatten)]
    verbosity: common::Verbosity,
}

#[derive(Subcommand)]
enum Command {
    /// Checks a configuration file and prints it with every default filled in (no file: the
    /// defaults).
    Config(config::ConfigArgs),
    /// Runs the Zenoh map server: scans in, poses, map and obstacle queries out.
    #[cfg(feature = "zenoh")]
    Serve(serve::ServeArgs),
    /// One Foxglove view of many robots: follows every server under `egomap/*` over Zenoh.
    #[cfg(feature = "zenoh")]
    View(view::ViewArgs),
    /// Asks a running server (nearest, occupancy, box, ray, path, snapshot, status, reset, clear).
    #[cfg(feature = "zenoh")]
    Query(query::QueryArgs),
    /// Writes a simulated dataset: PCD frames with per-point time, gt.tum and odom.tum.
    Sim(sim::SimArgs),
    /// Offline odometry over a folder of frames (PCD/KITTI, or an `egomap sim` dataset).
    Run(run::RunArgs),
    /// Pairwise registration: prints T_target_source (p_target = T · p_source).
    Align(align::AlignArgs),
    /// A simulated MAV flight mapped live by the server on loopback: progress, summary, pictures.
    #[cfg(all(feature = "zenoh", feature = "mcap"))]
    Demo(demo::DemoArgs),
    /// Records a server's key space (scans, poses, deltas, status, snapshots) into MCAP.
    #[cfg(all(feature = "zenoh", feature = "mcap"))]
    Record(record::RecordArgs),
    /// Replays a recording through the pipeline (offline, optionally paced) or over Zenoh.
    #[cfg(feature = "mcap")]
    Replay(replay::ReplayArgs),
    /// Compares an estimated trajectory with ground truth: ATE, RPE, KITTI drift.
    Eval(eval::EvalArgs),
    /// Prints a shell completion script (e.g. `egomap completions bash > ~/.local/share/bash-completion/completions/egomap`).
    Completions {
        /// The shell.
        #[arg(value_enum)]
        shell: clap_complete::Shell,
    },
}

/// Runs the verb; an error is printed as its chain of causes, one line each, and exits with 1.
/// (Returning it from `main` would print anyhow's backtrace under `RUST_BACKTRACE=1`: a user's
/// mistake needs no stack, and symbolising one reads the binary's debug info, tens of MiB, the
/// very memory a damaged input may have left short.)
fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    common::init_logging(cli.verbosity);
    match run(cli.command) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("Error: {error}");
            for cause in error.chain().skip(1) {
                eprintln!("  caused by: {cause}");
            }
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Completions { shell } => {
            let mut command = <Cli as clap::CommandFactory>::command();
            clap_complete::generate(shell, &mut command, "egomap", &mut std::io::stdout());
            Ok(())
        }
        Command::Config(args) => config::run(&args),
        #[cfg(feature = "zenoh")]
        Command::Serve(args) => serve::run(args),
        #[cfg(feature = "zenoh")]
        Command::Query(args) => query::run(args),
        #[cfg(feature = "zenoh")]
        Command::View(args) => view::run(args),
        Command::Sim(args) => sim::run(args),
        Command::Run(args) => run::run(args),
        Command::Align(args) => align::align(args),
        Command::Eval(args) => eval::run(&args),
        #[cfg(all(feature = "zenoh", feature = "mcap"))]
        Command::Demo(args) => demo::run(args),
        #[cfg(all(feature = "zenoh", feature = "mcap"))]
        Command::Record(args) => record::run(args),
        #[cfg(feature = "mcap")]
        Command::Replay(args) => replay::replay(args),
    }
}
