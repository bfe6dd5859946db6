//! KITTI-style raw `.bin` frames: packed little-endian `f32` records, `x y z intensity`
//! (16 bytes, the KITTI Velodyne layout) or `x y z` (12 bytes, used by gtsam_points and the
//! Newer College extracts), and raw `f32` per-point time files.

use super::{FormatError, IoError, MEMORY, PointCloud, read_file};
use nalgebra::Vector3;
use std::path::Path;

/// The record layout of a `.bin` file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BinLayout {
    /// `x y z intensity`, 16 bytes a point.
    Xyzi,
    /// `x y z`, 12 bytes a point.
    Xyz,
    /// Chosen from the data, see [`detect_layout`].
    Auto,
}

/// Reads a `.bin` frame, choosing the layout with [`detect_layout`].
pub fn read_bin(path: &Path) -> Result<PointCloud, IoError> {
    read_bin_as(path, BinLayout::Auto)
}

/// Reads a `.bin` frame with a given layout.
pub fn read_bin_as(path: &Path, layout: BinLayout) -> Result<PointCloud, IoError> {
    parse_bin(&read_file(path)?, layout).map_err(|e| e.with_path(path))
}

/// Parses `.bin` data held in memory.
pub fn parse_bin(bytes: &[u8], layout: BinLayout) -> Result<PointCloud, IoError> {
    let layout = match layout {
        BinLayout::Auto => detect_layout(bytes),
        fixed => Ok(fixed),
    }
    .map_err(|reason| reason.at(MEMORY))?;
    let stride = if layout == BinLayout::Xyzi { 16 } else { 12 };
    if !bytes.len().is_multiple_of(stride) {
        return Err(FormatError::BadSize(format!(
            "{} bytes is not a whole number of {stride}-byte points",
            bytes.len()
        ))
        .at(MEMORY));
    }
    let floats: Vec<f32> = f32s(bytes);
    let per_point = stride / 4;
    let positions = floats
        .chunks_exact(per_point)
        .map(|p| Vector3::new(p[0], p[1], p[2]))
        .collect();
    let intensity =
        (layout == BinLayout::Xyzi).then(|| floats.chunks_exact(4).map(|p| p[3]).collect());
    Ok(PointCloud {
        positions,
        intensity,
        ..PointCloud::default()
    })
}

/// The layout of `.bin` data. A size divisible by only one of 16 and 12 decides it. A size
/// divisible by both (any multiple of 48 bytes) is ambiguous: it is read as `x y z intensity`
/// only if every fourth float is a plausible intensity (finite, in `[0, 65535]`); a real
/// `x y z` cloud read that way puts coordinates there, and a sensor-frame cloud always has
/// negative ones. Pass an explicit layout when the producer is known.
pub fn detect_layout(bytes: &[u8]) -> Result<BinLayout, FormatError> {
    match (
        bytes.len().is_multiple_of(16),
        bytes.len().is_multiple_of(12),
    ) {
        (true, false) => Ok(BinLayout::Xyzi),
        (false, true) => Ok(BinLayout::Xyz),
        (true, true) => {
            let floats = f32s(bytes);
            let plausible = floats
                .chunks_exact(4)
                .all(|p| p[3].is_finite() && (0.0..=65535.0).contains(&p[3]));
            Ok(if plausible {
                BinLayout::Xyzi
            } else {
                BinLayout::Xyz
            })
        }
        (false, false) => Err(FormatError::BadSize(format!(
            "{} bytes is neither a whole number of 16-byte (x y z i) nor 12-byte (x y z) points",
            bytes.len()
        ))),
    }
}

/// Reads a raw `f32` time file (seconds from the scan start, one per point) that must hold
/// exactly `points` values.
pub fn read_times(path: &Path, points: usize) -> Result<Vec<f32>, IoError> {
    let bytes = read_file(path)?;
    if bytes.len() != 4 * points {
        return Err(FormatError::BadSize(format!(
            "{} bytes of times, {points} points need {}",
            bytes.len(),
            4 * points
        ))
        .at(path));
    }
    Ok(f32s(&bytes))
}

/// Reads a 12- or 16-byte frame and its time file (Newer College style `raw_i.bin` +
/// `times_i.bin`) into one cloud.
pub fn read_bin_with_times(path: &Path, times: &Path) -> Result<PointCloud, IoError> {
    let mut cloud = read_bin(path)?;
    cloud.time = Some(read_times(times, cloud.len())?);
    Ok(cloud)
}

fn f32s(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}
