//! `egomap config`: checks a configuration file and prints it with every default filled in.

use std::path::PathBuf;

use crate::common::load_config;

/// Arguments of `egomap config`.
#[derive(clap::Args)]
pub struct ConfigArgs {
    /// The TOML file to check; absent: print the built-in defaults.
    path: Option<PathBuf>,
}

/// `egomap config`.
pub fn run(args: &ConfigArgs) -> anyhow::Result<()> {
    let config = load_config(args.path.as_deref())?;
    print!("{}", toml::to_string_pretty(&config)?);
    Ok(())
}
