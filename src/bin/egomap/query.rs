//! `egomap query`: a client for every query and control command of a running server.

use std::time::Duration;

use anyhow::{Result, bail};
use clap::{Args, Subcommand};
use egomap::server::client::Client;
use egomap::wire::proto;

use crate::common::{ZenohArgs, ZenohDefault, runtime};

/// Arguments of `egomap query`.
#[derive(Args)]
pub struct QueryArgs {
    /// What to ask.
    #[command(subcommand)]
    what: QueryKind,
    /// Key prefix of the server.
    #[arg(long, default_value = "egomap/robot", global = true)]
    prefix: String,
    #[command(flatten)]
    zenoh: ZenohArgs,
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
        /// Write the map to this file instead of printing it: `.ply` (x y z, normals, level,
        /// value) or `.pcd` (x y z, intensity = value, ring = level).
        #[arg(long)]
        out: Option<std::path::PathBuf>,
        /// With --out: the surfels (means and normals; value = points) instead of the occupied
        /// cells (centres; value = log-odds).
        #[arg(long, requires = "out")]
        surfels: bool,
    },
    /// The global map of `serve --slam`: every keyframe at its optimised pose, fused into one
    /// point per voxel (summary; --json for the counts; --out to write it).
    GlobalMap {
        /// Voxel edge (m); absent: the server's default (0.2 m).
        #[arg(long)]
        voxel: Option<f64>,
        /// Only inside this box: min_x min_y min_z max_x max_y max_z (m, world frame).
        #[arg(long = "box", num_args = 6, allow_negative_numbers = true)]
        corners: Option<Vec<f64>>,
        /// Write the points to this file: `.ply` or `.pcd` (level 0, value 0).
        #[arg(long)]
        out: Option<std::path::PathBuf>,
    },
    /// The server status.
    Status,
    /// Empties the map and starts a new trajectory (`control/reset`).
    Reset,
    /// Empties the map's cells inside a box (`control/clear`).
    Clear {
        /// min_x min_y min_z max_x max_y max_z (m).
        #[arg(num_args = 6, allow_negative_numbers = true)]
        corners: Vec<f64>,
    },
}

/// `egomap query`.
pub fn run(args: QueryArgs) -> Result<()> {
    runtime()?.block_on(async {
        let session = args.zenoh.open(ZenohDefault::Client).await?;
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
    use crate::query_output as out;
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
        QueryKind::Snapshot {
            level,
            out: Some(path),
            surfels,
        } => export(client, *level, path, *surfels).await?,
        QueryKind::Snapshot { level, .. } => {
            let request = proto::MapSnapshotRequest {
                level: *level,
                ..Default::default()
            };
            out::snapshot(&client.snapshot(&request).await?, json)
        }
        QueryKind::GlobalMap {
            voxel,
            corners,
            out: path,
        } => {
            let r#box = match corners {
                Some(c) => Some(proto::Box3 {
                    min: Some(vec3(xyz(&c[..3])?)),
                    max: Some(vec3(xyz(&c[3..])?)),
                }),
                None => None,
            };
            let request = proto::GlobalMapRequest {
                voxel_m: voxel.unwrap_or(0.0),
                r#box,
            };
            // The file name is checked before the server is asked.
            let format = path.as_deref().map(map_format).transpose()?;
            let map = client.global_map(&request).await?;
            match (path, format) {
                (Some(path), Some(format)) => write_global_map(&map, path, format)?,
                _ => out::global_map(&map, json),
            }
        }
        QueryKind::Status => out::status(&client.status().await?, json),
        QueryKind::Reset => out::control(&client.reset().await?, json),
        QueryKind::Clear { corners } => {
            let reply = client
                .clear(xyz(&corners[..3])?, xyz(&corners[3..])?)
                .await?;
            out::control(&reply, json)
        }
    })
}

/// `query snapshot --out FILE`: the snapshot's cells or surfels written to FILE.
async fn export(
    client: &Client,
    level: Option<u32>,
    path: &std::path::Path,
    surfels: bool,
) -> Result<String> {
    use egomap::io::map_export::{snapshot_points, write_map};
    let format = map_format(path)?;
    let content = if surfels {
        proto::SnapshotContent::Surfels
    } else {
        proto::SnapshotContent::OccupiedCells
    };
    let request = proto::MapSnapshotRequest {
        level,
        content: content as u32,
        ..Default::default()
    };
    let snapshot = client.snapshot(&request).await?;
    let points = snapshot_points(&snapshot, surfels);
    let what = if surfels { "surfels" } else { "occupied cells" };
    write_map(path, &points, format, what)
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(format!(
        "{} {what} written to {}",
        points.len(),
        path.display()
    ))
}

/// The map file format of `path` by its extension.
fn map_format(path: &std::path::Path) -> Result<egomap::io::map_export::MapFormat> {
    match egomap::io::map_export::MapFormat::of_path(path) {
        Some(format) => Ok(format),
        None => bail!("{}: the file name must end in .ply or .pcd", path.display()),
    }
}

/// `query global-map --out FILE`: the fused points written to FILE.
fn write_global_map(
    map: &proto::GlobalMap,
    path: &std::path::Path,
    format: egomap::io::map_export::MapFormat,
) -> Result<String> {
    use egomap::io::map_export::{MapPoint, write_map};
    let points: Vec<MapPoint> = map
        .points_xyz
        .chunks_exact(3)
        .map(|p| MapPoint {
            position: nalgebra::Vector3::new(p[0], p[1], p[2]).cast(),
            normal: None,
            level: 0,
            value: 0.0,
        })
        .collect();
    let what = "global map points";
    write_map(path, &points, format, what)
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(format!(
        "{} {what} ({} keyframes, {} m voxels) written to {}",
        points.len(),
        map.keyframes,
        map.voxel_m,
        path.display()
    ))
}

fn vec3([x, y, z]: [f64; 3]) -> proto::Vec3 {
    proto::Vec3 { x, y, z }
}

fn xyz(values: &[f64]) -> Result<[f64; 3]> {
    match values {
        [x, y, z] => Ok([*x, *y, *z]),
        _ => bail!("expected 3 numbers, got {}", values.len()),
    }
}
