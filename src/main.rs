//! The `egomap` command line: parses arguments and calls the library.

use clap::{Parser, Subcommand};

#[cfg(feature = "zenoh")]
mod server_cli;
#[cfg(feature = "zenoh")]
mod server_output;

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
    }
    Ok(())
}
