//! `egomap view`: one Foxglove view of every robot's map server that the Zenoh session reaches.

use anyhow::Result;
use egomap::server::monitor::{MonitorOptions, run as monitor};

use crate::common::{ZenohArgs, ZenohDefault, runtime, stop_signal};

/// Arguments of `egomap view`.
#[derive(clap::Args)]
pub struct ViewArgs {
    #[command(flatten)]
    zenoh: ZenohArgs,
    /// Serve the Foxglove WebSocket view (`foxglove.sdk.v1`) on ADDR (loopback by default: give
    /// an address explicitly to be reachable from elsewhere).
    #[arg(long, value_name = "ADDR", default_value = "127.0.0.1:8765")]
    foxglove: std::net::SocketAddr,
    /// The first chunk of the servers' key prefixes: robots under `ROOT/<robot>`.
    #[arg(long, default_value = "egomap")]
    root: String,
    /// How long a robot may take to answer a snapshot request (s) before it counts as failed
    /// and is asked again; the view follows the other robots meanwhile.
    #[arg(long, value_name = "SECS", default_value_t = 10.0, value_parser = positive_secs)]
    snapshot_timeout: f64,
    /// The least time between two `global/map` requests to one robot served with `--slam` (s):
    /// each costs its SLAM thread a build of the global map.
    #[arg(long, value_name = "SECS", default_value_t = 2.0, value_parser = positive_secs)]
    global_map_period: f64,
}

/// A finite duration > 0 in seconds.
fn positive_secs(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(secs) if secs.is_finite() && secs > 0.0 && secs <= 86_400.0 => Ok(secs),
        _ => Err(format!("{text:?} is not a duration in (0, 86400] seconds")),
    }
}

/// `egomap view`.
pub fn run(args: ViewArgs) -> Result<()> {
    let zenoh_config = args.zenoh.config(ZenohDefault::Client)?;
    let options = MonitorOptions {
        addr: args.foxglove,
        root: args.root,
        snapshot_timeout: std::time::Duration::from_secs_f64(args.snapshot_timeout),
        global_map_period: std::time::Duration::from_secs_f64(args.global_map_period),
        ..MonitorOptions::default()
    };
    runtime()?.block_on(async {
        let session = zenoh::open(zenoh_config)
            .await
            .map_err(|e| anyhow::anyhow!("cannot open the Zenoh session: {e}"))?;
        eprintln!(
            "egomap view: robots under {}/*, Foxglove on ws://{} (Ctrl-C to stop)",
            options.root, options.addr
        );
        let report = monitor(&session, options, stop_signal()).await;
        session.close().await.map_err(|e| anyhow::anyhow!("{e}"))?;
        let status = report?.status;
        for r in &status.robots {
            eprintln!(
                "egomap view: {} ({}): snapshots {} (failed {}), deltas applied {}, stale {}, gaps {}, malformed {}, poses {}, global trajectories {} ({} keyframes), global maps {} (failed {})",
                r.robot,
                if r.alive { "alive" } else { "gone" },
                r.snapshots,
                r.snapshot_failures,
                r.deltas_applied,
                r.deltas_stale,
                r.gaps,
                r.malformed,
                r.poses,
                r.global_trajectories,
                r.global_keyframes,
                r.global_maps,
                r.global_map_failures
            );
        }
        eprintln!(
            "egomap view: stopped; {} messages dropped (queue full)",
            status.events_dropped
        );
        Ok(())
    })
}
