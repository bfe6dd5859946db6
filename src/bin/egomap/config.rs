//! `egomap config`: checks a configuration file and prints it with every default filled in.

use std::path::PathBuf;

use crate::common::{DEFAULT_CONFIG_TOML, load_config};

/// Arguments of `egomap config`.
#[derive(clap::Args)]
pub struct ConfigArgs {
    /// The TOML file to check; absent: `$EGOMAP_CONFIG`, else the built-in defaults.
    path: Option<PathBuf>,
    /// Print the full default configuration with a comment and a reason for every key (the
    /// shipped `config/egomap.toml`, built into the binary): a starting point for your own.
    #[arg(long, conflicts_with = "path")]
    defaults: bool,
}

/// `egomap config`.
pub fn run(args: &ConfigArgs) -> anyhow::Result<()> {
    if args.defaults {
        print!("{DEFAULT_CONFIG_TOML}");
        return Ok(());
    }
    let config = load_config(args.path.as_deref())?;
    print!("{}", toml::to_string_pretty(&config)?);
    Ok(())
}
