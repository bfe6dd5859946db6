//! `egomap serve`: the Zenoh map server (with the ROS 2 input and recording of its config).

use std::path::PathBuf;

use anyhow::Result;
use egomap::app::serve::{ServeOptions, serve};
use egomap::server::Exposure;

use crate::common::{ZenohArgs, ZenohDefault, load_config, runtime, stop_signal};

/// Arguments of `egomap serve`.
#[derive(clap::Args)]
pub struct ServeArgs {
    /// The egomap configuration (TOML); absent: the built-in defaults.
    #[arg(long)]
    config: Option<PathBuf>,
    #[command(flatten)]
    zenoh: ZenohArgs,
    /// Override `server.robot`.
    #[arg(long)]
    robot: Option<String>,
    /// Insert scans at the odometry's poses instead of registering them (external localisation).
    #[arg(long)]
    no_registration: bool,
    /// Serve a Foxglove live view (WebSocket, `foxglove.sdk.v1`) on ADDR; without ADDR on
    /// 127.0.0.1:8765 (loopback: give an address explicitly to be reachable from elsewhere).
    #[arg(long, value_name = "ADDR", num_args = 0..=1,
          default_missing_value = "127.0.0.1:8765")]
    foxglove: Option<std::net::SocketAddr>,
    /// Run the allocentric layer (keyframes, loop closures, pose graph) on its own thread:
    /// publishes `global/trajectory` and `global/keyframes`, answers `global/map` (as
    /// `[slam] enabled = true`).
    #[arg(long)]
    slam: bool,
}

/// `egomap serve`.
pub fn run(args: ServeArgs) -> Result<()> {
    let mut config = load_config(args.config.as_deref())?;
    if let Some(robot) = args.robot {
        config.server.robot = robot;
    }
    config.validate()?;
    let default = if config.ros2.is_active() {
        ZenohDefault::Ros2
    } else {
        ZenohDefault::Server
    };
    let zenoh_config = args.zenoh.config(default)?;
    let options = ServeOptions {
        no_registration: args.no_registration,
        slam: args.slam,
        exposure: Exposure::of_zenoh_config(&zenoh_config),
        foxglove: args
            .foxglove
            .map(|addr| egomap::server::foxglove::LiveViewOptions {
                addr,
                ..Default::default()
            }),
    };
    // Before the runtime and the session: their threads inherit the slice.
    egomap::server::priority::network_priority(config.server.network_slice_ms);
    runtime()?.block_on(async {
        let session = zenoh::open(zenoh_config)
            .await
            .map_err(|e| anyhow::anyhow!("cannot open the Zenoh session: {e}"))?;
        eprintln!(
            "egomap serve: {} (Ctrl-C to stop)",
            config.server.key_prefix()
        );
        let shutdown = stop_signal();
        let report = serve(&session, &config, &options, shutdown).await;
        session.close().await.map_err(|e| anyhow::anyhow!("{e}"))?;
        let report = report?;
        if let Some(r) = report.ros2 {
            eprintln!(
                "egomap serve: ROS 2 messages forwarded {}, rejected {}, published {}",
                r.forwarded, r.malformed, r.published
            );
        }
        #[cfg(feature = "mcap")]
        if let Some(r) = &report.recording {
            eprintln!(
                "egomap serve: recording {:.1} MB, {} dropped, {} malformed, {} snapshots",
                r.stats.file_bytes as f64 / 1e6,
                r.stats.dropped,
                r.malformed,
                r.snapshots
            );
        }
        let s = report.server.status;
        eprintln!(
            "egomap serve: stopped; scans received {} processed {} dropped {} malformed {}, queries {}",
            s.scans_received, s.scans_processed, s.scans_dropped, s.messages_malformed, s.queries_answered
        );
        if options.slam || config.slam.enabled {
            eprintln!(
                "egomap serve: slam {} keyframes ({} dropped at the channel, {} rejected), {} edges, loops {} accepted {} rejected, {} optimisations",
                s.slam_keyframes, s.slam_keyframes_dropped, s.slam_keyframes_rejected, s.slam_edges,
                s.slam_loops_accepted, s.slam_loops_rejected, s.slam_optimisations
            );
        }
        Ok(())
    })
}
