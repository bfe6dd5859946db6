//! `egomap record`: a running server's key space into MCAP.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Result;
use egomap::app::record_server;
use egomap::io::mcap::record::Recorder;

use crate::common::{ZenohArgs, ZenohDefault, runtime, stop_signal};

/// `egomap record`.
#[derive(clap::Args)]
pub struct RecordArgs {
    /// The MCAP file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Robot id: records `egomap/<robot>/...`.
    #[arg(long, default_value = "robot")]
    pub robot: String,
    /// Key prefix instead of `egomap/<robot>`.
    #[arg(long)]
    pub prefix: Option<String>,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// Seconds between two `map/snapshot` queries; 0: none.
    #[arg(long, default_value_t = 5.0)]
    pub snapshot_period: f64,
    /// With each snapshot also `global/map` at this voxel (m), recorded as a Foxglove
    /// `PointCloud` on `/foxglove/global/map` (the server must run `--slam`).
    #[arg(long)]
    pub global_map_voxel: Option<f64>,
    /// Stop after this many seconds (default: at Ctrl-C).
    #[arg(long)]
    pub seconds: Option<f64>,
}

/// `egomap record`.
pub fn run(args: RecordArgs) -> Result<()> {
    let prefix = args
        .prefix
        .unwrap_or_else(|| format!("egomap/{}", args.robot));
    let config = egomap::io::mcap::record::RecorderConfig::default();
    let recorder = Recorder::create(&args.out, &config)?;
    let queries = egomap::app::RecordQueries {
        snapshot_period_secs: (args.snapshot_period > 0.0).then_some(args.snapshot_period),
        global_map_voxel_m: args.global_map_voxel,
    };
    runtime()?.block_on(async {
        let session = args.zenoh.open(ZenohDefault::Client).await?;
        eprintln!(
            "egomap record: {prefix}/** into {} (Ctrl-C to stop)",
            args.out.display()
        );
        let seconds = args.seconds;
        let shutdown = async move {
            match seconds {
                Some(s) => tokio::time::sleep(Duration::from_secs_f64(s)).await,
                None => stop_signal().await,
            }
        };
        let report = record_server(&session, &prefix, recorder, queries, shutdown).await?;
        let _ = session.close().await;
        let messages: Vec<_> = report
            .stats
            .messages
            .iter()
            .map(|(t, n)| format!("{t} {n}"))
            .collect();
        println!(
            "wrote {} ({:.1} MB): {}; {} dropped, {} malformed, {} snapshots ({} failed)",
            args.out.display(),
            report.stats.file_bytes as f64 / 1e6,
            messages.join(", "),
            report.stats.dropped,
            report.malformed,
            report.snapshots,
            report.snapshot_failures
        );
        Ok(())
    })
}
