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
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Config { path } => {
            let config = egomap::Config::from_path(&path)?;
            print!("{}", toml::to_string_pretty(&config)?);
        }
    }
    Ok(())
}
