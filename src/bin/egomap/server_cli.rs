//! `egomap serve` and `egomap query`: argument parsing and output; the work is in the library.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use egomap::server::client::Client;
use egomap::wire::proto;

/// Arguments of `egomap serve`.
#[derive(Args)]
pub struct ServeArgs {
    /// The egomap configuration (TOML); absent: the built-in defaults.
    #[arg(long)]
    config: Option<PathBuf>,
    /// The Zenoh session configuration (JSON5).
    #[arg(long, default_value = "config/zenoh/peer.json5")]
    zenoh: PathBuf,
    /// Replace the Zenoh listen endpoints (e.g. `tcp/127.0.0.1:0`, `unixsock-stream//tmp/e.sock`).
    #[arg(long)]
    listen: Vec<String>,
    /// Replace the Zenoh connect endpoints.
    #[arg(long)]
    connect: Vec<String>,
    /// Override `server.robot`.
    #[arg(long)]
    robot: Option<String>,
    /// Insert scans at the odometry's poses instead of registering them (external localisation).
    #[arg(long)]
    no_registration: bool,
}

/// Arguments of `egomap query`.
#[derive(Args)]
pub struct QueryArgs {
    /// What to ask.
    #[command(subcommand)]
    what: QueryKind,
    /// Key prefix of the server.
    #[arg(long, default_value = "egomap/robot", global = true)]
    prefix: String,
    /// The Zenoh session configuration (JSON5).
    #[arg(long, default_value = "config/zenoh/query.json5", global = true)]
    zenoh: PathBuf,
    /// Replace the Zenoh connect endpoints.
    #[arg(long, global = true)]
    connect: Vec<String>,
    /// Print the reply as JSON.
    #[arg(long, global = true)]
    json: bool,
    /// Seconds to wait for the server and its reply.
    #[arg(long, default_value_t = 5.0, global = true)]
    timeout: f64,
}

/// The queries.
#[derive(Subcommand)]
enum QueryKind {
    /// Nearest obstacle to a point.
    Nearest {
        /// x y z (m, world frame).
        #[arg(num_args = 3, allow_negative_numbers = true)]
        point: Vec<f64>,
        /// Search radius (m); absent: the server's limit.
        #[arg(long)]
        radius: Option<f64>,
    },
    /// Occupancy of the cell at a point.
    Occupancy {
        /// x y z (m, world frame).
        #[arg(num_args = 3, allow_negative_numbers = true)]
        point: Vec<f64>,
        /// Level; absent: the finest containing the point.
        #[arg(long)]
        level: Option<u32>,
    },
    /// Occupied cells in a box.
    Box {
        /// min_x min_y min_z max_x max_y max_z (m).
        #[arg(num_args = 6, allow_negative_numbers = true)]
        corners: Vec<f64>,
        /// Level; absent: the finest.
        #[arg(long)]
        level: Option<u32>,
    },
    /// First obstacle along a ray.
    Ray {
        /// ox oy oz dx dy dz.
        #[arg(num_args = 6, allow_negative_numbers = true)]
        ray: Vec<f64>,
        /// Maximum range (m).
        #[arg(long, default_value_t = 20.0)]
        max_range: f64,
        /// Treat unknown cells as obstacles.
        #[arg(long)]
        unknown_occupied: bool,
    },
    /// First collision along waypoints.
    Path {
        /// x y z of each waypoint, flattened.
        #[arg(num_args = 3.., allow_negative_numbers = true)]
        waypoints: Vec<f64>,
        /// Robot radius (m).
        #[arg(long, default_value_t = 0.5)]
        radius: f64,
        /// Treat unknown cells and the outside of the map as obstacles.
        #[arg(long)]
        unknown_occupied: bool,
    },
    /// A map snapshot (summary; --json for the counts).
    Snapshot {
        /// A single level.
        #[arg(long)]
        level: Option<u32>,
    },
    /// The server status.
    Status,
}

/// Opens a Zenoh session from a JSON5 file, with endpoint overrides.
pub async fn open_session(
    path: &Path,
    listen: &[String],
    connect: &[String],
) -> Result<zenoh::Session> {
    zenoh::open(session_config(path, listen, connect)?)
        .await
        .map_err(|e| anyhow::anyhow!("cannot open the Zenoh session: {e}"))
}

/// The Zenoh config of a JSON5 file, with endpoint overrides.
pub fn session_config(path: &Path, listen: &[String], connect: &[String]) -> Result<zenoh::Config> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut config =
        zenoh::Config::from_json5(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    if !listen.is_empty() {
        config
            .insert_json5("listen/endpoints", &serde_json::to_string(listen)?)
            .map_err(|e| anyhow::anyhow!("--listen: {e}"))?;
    }
    if !connect.is_empty() {
        config
            .insert_json5("connect/endpoints", &serde_json::to_string(connect)?)
            .map_err(|e| anyhow::anyhow!("--connect: {e}"))?;
    }
    Ok(config)
}

/// `egomap serve`.
pub fn serve(args: ServeArgs) -> Result<()> {
    let mut config = match &args.config {
        Some(path) => egomap::Config::from_path(path)?,
        None => egomap::Config::default(),
    };
    if let Some(robot) = args.robot {
        config.server.robot = robot;
    }
    config.validate()?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async {
        let zenoh_config = session_config(&args.zenoh, &args.listen, &args.connect)?;
        let exposure = egomap::server::Exposure::of_zenoh_config(&zenoh_config);
        let session = zenoh::open(zenoh_config)
            .await
            .map_err(|e| anyhow::anyhow!("cannot open the Zenoh session: {e}"))?;
        let bridge = egomap::server::ros2::start(&session, &config.ros2, &config.server.key_prefix())
            .await
            .map_err(|e| anyhow::anyhow!("ROS 2 input: {e}"))?;
        #[cfg(feature = "mcap")]
        let recording = crate::record_zenoh_cli::start_recording(&session, &config)?;
        eprintln!("egomap serve: {} (Ctrl-C to stop)", config.server.key_prefix());
        let shutdown = async {
            let _ = tokio::signal::ctrl_c().await;
        };
        let server = config.server.clone();
        #[allow(unused_mut)]
        let mut hooks = egomap::server::ServerOptions {
            exposure,
            ..Default::default()
        };
        #[cfg(feature = "mcap")]
        {
            hooks.recorder_dropped = recording.as_ref().map(|r| r.2.clone());
        }
        let report = if args.no_registration {
            let mapper = egomap::server::OdometryMapper::new(config.map.clone())?;
            egomap::server::run(session.clone(), server, mapper, shutdown, hooks).await?
        } else {
            let mapper = egomap::server::PipelineMapper::new(&config)?;
            egomap::server::run(session.clone(), server, mapper, shutdown, hooks).await?
        };
        if let Some(b) = bridge {
            eprintln!("egomap serve: ROS 2 clouds forwarded {}, rejected {}", b.forwarded.load(std::sync::atomic::Ordering::Relaxed), b.malformed.load(std::sync::atomic::Ordering::Relaxed));
        }
        #[cfg(feature = "mcap")]
        crate::record_zenoh_cli::stop_recording(recording).await?;
        let s = report.status;
        eprintln!(
            "egomap serve: stopped; scans received {} processed {} dropped {} malformed {}, queries {}",
            s.scans_received, s.scans_processed, s.scans_dropped, s.messages_malformed, s.queries_answered
        );
        session.close().await.map_err(|e| anyhow::anyhow!("{e}"))?;
        Ok(())
    })
}

/// `egomap query`.
pub fn query(args: QueryArgs) -> Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async {
        let session = open_session(&args.zenoh, &[], &args.connect).await?;
        let timeout = Duration::from_secs_f64(args.timeout);
        let client = Client::new(&session, &args.prefix, timeout).await?;
        client.wait_for_server(timeout).await?;
        let text = ask(&client, &args.what, args.json).await;
        session.close().await.map_err(|e| anyhow::anyhow!("{e}"))?;
        println!("{}", text?);
        Ok(())
    })
}

async fn ask(client: &Client, what: &QueryKind, json: bool) -> Result<String> {
    use crate::server_output as out;
    Ok(match what {
        QueryKind::Nearest { point, radius } => {
            out::nearest(&client.nearest(xyz(point)?, *radius).await?, json)
        }
        QueryKind::Occupancy { point, level } => {
            out::occupancy(&client.occupancy(xyz(point)?, *level).await?, json)
        }
        QueryKind::Box { corners, level } => {
            let reply = client
                .boxed(xyz(&corners[..3])?, xyz(&corners[3..])?, *level)
                .await?;
            out::boxed(&reply, json)
        }
        QueryKind::Ray {
            ray,
            max_range,
            unknown_occupied,
        } => {
            let reply = client
                .ray(
                    xyz(&ray[..3])?,
                    xyz(&ray[3..])?,
                    *max_range,
                    *unknown_occupied,
                )
                .await?;
            out::ray(&reply, json)
        }
        QueryKind::Path {
            waypoints,
            radius,
            unknown_occupied,
        } => {
            if waypoints.len() % 3 != 0 {
                bail!("waypoints need 3 numbers each, got {}", waypoints.len());
            }
            let request = proto::PathRequest {
                waypoints_xyz: waypoints.clone(),
                radius_m: *radius,
                unknown: if *unknown_occupied {
                    proto::UnknownPolicy::Occupied as i32
                } else {
                    proto::UnknownPolicy::Free as i32
                },
            };
            out::path(&client.path(&request).await?, json)
        }
        QueryKind::Snapshot { level } => {
            let request = proto::MapSnapshotRequest {
                level: *level,
                ..Default::default()
            };
            out::snapshot(&client.snapshot(&request).await?, json)
        }
        QueryKind::Status => out::status(&client.status().await?, json),
    })
}

fn xyz(values: &[f64]) -> Result<[f64; 3]> {
    match values {
        [x, y, z] => Ok([*x, *y, *z]),
        _ => bail!("expected 3 numbers, got {}", values.len()),
    }
}
