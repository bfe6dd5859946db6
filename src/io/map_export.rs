//! The map written to a file for other tools: PLY (binary little-endian, with normals) or PCD
//! (binary; `intensity` holds the value, `ring` the level), chosen by the file's extension.
//!
//! What is written is a list of [`MapPoint`]s: the occupied cells that each level answers for
//! (the finest level that holds the cell, as queries answer), at their centres, with the normal
//! of the cell's surfel when it has one ([`map_points`]); or the cells or surfels of a
//! snapshot ([`snapshot_points`]).

use std::io::Write;
use std::path::Path;

use nalgebra::Vector3;

use crate::map::MultiResMap;
use crate::wire::proto;

/// One exported element: a cell centre or a surfel mean.
#[derive(Clone, Debug, PartialEq)]
pub struct MapPoint {
    /// Position (m, world frame).
    pub position: Vector3<f64>,
    /// Unit surface normal, when known (sign arbitrary).
    pub normal: Option<Vector3<f64>>,
    /// The map level (0 is the finest).
    pub level: u8,
    /// Log-odds of a cell; point count of a surfel.
    pub value: f32,
}

/// The file formats of [`write_map`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MapFormat {
    /// Stanford PLY, `binary_little_endian 1.0`.
    Ply,
    /// PCD v0.7, binary.
    Pcd,
}

impl MapFormat {
    /// The format of `path` by its extension (`.ply`, `.pcd`), `None` for any other.
    pub fn of_path(path: &Path) -> Option<Self> {
        match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "ply" => Some(Self::Ply),
            "pcd" => Some(Self::Pcd),
            _ => None,
        }
    }
}

/// The occupied cells each level answers for, with their surfels' normals, finest level first.
pub fn map_points(map: &MultiResMap) -> Vec<MapPoint> {
    let view = map.view();
    let mut points = Vec::new();
    for level in 0..map.num_levels() {
        let size = map.cell_size(level);
        for (key, log_odds) in view.occupied_on_level(level) {
            points.push(MapPoint {
                position: crate::math::grid::cell_centre(key, size),
                normal: map.surfel(level, key).map(|s| s.normal),
                level: level as u8,
                value: log_odds,
            });
        }
    }
    points
}

fn vec3(v: Option<&proto::Vec3>) -> Option<Vector3<f64>> {
    v.map(|v| Vector3::new(v.x, v.y, v.z))
}

/// A snapshot's occupied cells (`surfels` false) or its surfels with their normals.
pub fn snapshot_points(snapshot: &proto::MapSnapshot, surfels: bool) -> Vec<MapPoint> {
    let mut points = Vec::new();
    for level in &snapshot.levels {
        let l = level.level.min(u32::from(u8::MAX)) as u8;
        if surfels {
            for s in &level.surfels {
                if let Some(position) = vec3(s.mean.as_ref()) {
                    points.push(MapPoint {
                        position,
                        normal: vec3(s.normal.as_ref()),
                        level: l,
                        value: s.point_count as f32,
                    });
                }
            }
        } else {
            for c in &level.occupied {
                if let Some(position) = vec3(c.center.as_ref()) {
                    points.push(MapPoint {
                        position,
                        normal: None,
                        level: l,
                        value: c.log_odds,
                    });
                }
            }
        }
    }
    points
}

/// Writes `points` to `path` in `format`; `what` goes into the file's comment.
pub fn write_map(
    path: &Path,
    points: &[MapPoint],
    format: MapFormat,
    what: &str,
) -> std::io::Result<()> {
    let bytes = match format {
        MapFormat::Ply => ply_bytes(points, what),
        MapFormat::Pcd => pcd_bytes(points),
    };
    std::fs::write(path, bytes)
}

/// PLY: `x y z nx ny nz` float (normals 0 when unknown), `level` uchar, `value` float.
fn ply_bytes(points: &[MapPoint], what: &str) -> Vec<u8> {
    let mut out = Vec::with_capacity(64 * points.len() + 400);
    let comment: String = what.chars().filter(|c| *c != '\n' && *c != '\r').collect();
    let _ = write!(
        out,
        "ply\nformat binary_little_endian 1.0\ncomment egomap {}: {comment}\n\
         comment value: log-odds of a cell, point count of a surfel; normal 0 0 0: none\n\
         element vertex {}\n\
         property float x\nproperty float y\nproperty float z\n\
         property float nx\nproperty float ny\nproperty float nz\n\
         property uchar level\nproperty float value\nend_header\n",
        env!("CARGO_PKG_VERSION"),
        points.len()
    );
    for p in points {
        let n = p.normal.unwrap_or_else(Vector3::zeros);
        for v in p.position.iter().chain(n.iter()) {
            out.extend_from_slice(&(*v as f32).to_le_bytes());
        }
        out.push(p.level);
        out.extend_from_slice(&p.value.to_le_bytes());
    }
    out
}

/// PCD through the one PCD writer: `intensity` = value, `ring` = level (no normals).
fn pcd_bytes(points: &[MapPoint]) -> Vec<u8> {
    let cloud = crate::io::PointCloud {
        positions: points.iter().map(|p| p.position.cast::<f32>()).collect(),
        intensity: Some(points.iter().map(|p| p.value).collect()),
        time: None,
        ring: Some(points.iter().map(|p| u16::from(p.level)).collect()),
    };
    crate::io::pcd::to_pcd_bytes(&cloud, crate::io::pcd::Encoding::Binary)
}
