//! `egomap demo`: the main job on a built-in default, a simulated MAV flight mapped live.

use std::path::PathBuf;

use anyhow::{Result, bail};

use crate::common::load_config;

/// `egomap demo`.
#[derive(clap::Args)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Seconds of flight.
    #[arg(long, default_value_t = 40.0)]
    pub seconds: f64,
    /// Seed of the simulation.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Configuration file (default: the built-in MAV defaults).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Send the simulator's assembled 3D scans instead of its raw 2D lines and rotator angles.
    #[arg(long)]
    pub scans: bool,
}

/// `egomap demo`.
pub fn run(args: DemoArgs) -> Result<()> {
    if !(args.seconds > 1.0 && args.seconds <= 600.0) {
        bail!("--seconds must be in (1, 600], got {}", args.seconds);
    }
    let options = egomap::app::demo::DemoOptions {
        out_dir: args.out,
        seconds: args.seconds,
        seed: args.seed,
        config: load_config(args.config.as_deref())?,
        input: if args.scans {
            egomap::app::demo::DemoInput::Scans
        } else {
            egomap::app::demo::DemoInput::Lines
        },
        ..Default::default()
    };
    eprintln!(
        "egomap demo: {:.0} s MAV flight, rotating 2D scanner ({}), {} world; server on loopback",
        options.seconds,
        match options.input {
            egomap::app::demo::DemoInput::Lines => "2D lines and rotator angles",
            egomap::app::demo::DemoInput::Scans => "assembled 3D scans",
        },
        options.world
    );
    let summary = egomap::app::demo::run_demo(&options)?;
    print!("{}", egomap::app::demo::report(&summary));
    Ok(())
}
