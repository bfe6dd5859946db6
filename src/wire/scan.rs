//! Scans: the columnar wire layout (`points_xyz`, `time_offsets_secs`, ...) to and from
//! [`Scan`]'s points.

use nalgebra::Vector3;
use prost::Message;

use super::WireError;
use super::proto;
use crate::{NoReturn, Scan, ScanPoint};

/// The default limit of points (and of no-return beams) in one scan: 2²⁰, eight times an
/// OS1-128 at 2048 columns.
pub const DEFAULT_MAX_POINTS: usize = 1 << 20;

/// Limits a received scan must respect.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ScanLimits {
    /// Most points (and most no-return beams) accepted in one scan.
    pub max_points: usize,
}

impl Default for ScanLimits {
    fn default() -> Self {
        Self {
            max_points: DEFAULT_MAX_POINTS,
        }
    }
}

/// The wire form of a scan whose points are in the frame `frame_id`.
pub fn scan_to_proto(scan: &Scan, frame_id: &str) -> proto::Scan {
    let n = scan.points.len();
    let mut msg = proto::Scan {
        seq: scan.seq,
        stamp_secs: scan.stamp_secs,
        frame_id: frame_id.to_owned(),
        points_xyz: Vec::with_capacity(3 * n),
        time_offsets_secs: Vec::with_capacity(n),
        intensities: Vec::with_capacity(n),
        rings: Vec::with_capacity(n),
        beams: Vec::new(),
        no_return_directions_xyz: Vec::with_capacity(3 * scan.no_returns.len()),
        no_return_time_offsets_secs: Vec::with_capacity(scan.no_returns.len()),
    };
    for p in &scan.points {
        msg.points_xyz.extend_from_slice(p.position.as_slice());
        msg.time_offsets_secs.push(p.time_offset_secs);
        msg.intensities.push(p.intensity);
        msg.rings.push(u32::from(p.ring));
    }
    if scan.points.iter().any(|p| p.beam != 0) {
        msg.beams = scan.points.iter().map(|p| u32::from(p.beam)).collect();
    }
    for b in &scan.no_returns {
        msg.no_return_directions_xyz
            .extend_from_slice(b.direction.as_slice());
        msg.no_return_time_offsets_secs.push(b.time_offset_secs);
    }
    msg
}

impl From<&Scan> for proto::Scan {
    /// The wire form with an empty `frame_id` (the sensor frame).
    fn from(scan: &Scan) -> Self {
        scan_to_proto(scan, "")
    }
}

impl TryFrom<proto::Scan> for Scan {
    type Error = WireError;

    /// Validates with the [`ScanLimits::default`]; see [`scan_from_proto`].
    fn try_from(msg: proto::Scan) -> Result<Self, WireError> {
        scan_from_proto(&msg, &ScanLimits::default())
    }
}

/// Most bytes a wire scan within `limits` can take: per point 12 (xyz) + 4 (time) + 4
/// (intensity) + 5 (ring varint) + 5 (beam varint), per no-return beam 12 + 4, and 64 KiB for the frame id, the
/// stamps and the field headers. A larger payload is refused before it is decoded.
pub fn max_scan_bytes(limits: &ScanLimits) -> usize {
    limits
        .max_points
        .saturating_mul(30 + 16)
        .saturating_add(64 << 10)
}

/// Decodes and validates a wire scan; an empty payload (an all-defaults message, no points) and
/// one over [`max_scan_bytes`] are refused (the latter before decoding).
pub fn decode_scan(payload: &[u8], limits: &ScanLimits) -> Result<Scan, WireError> {
    let max = max_scan_bytes(limits);
    if payload.len() > max {
        return Err(WireError::TooLarge {
            field: "scan",
            bytes: payload.len(),
            max,
        });
    }
    if payload.is_empty() {
        return Err(WireError::Empty);
    }
    let msg = proto::Scan::decode(payload)?;
    scan_from_proto(&msg, limits)
}

/// The domain scan of a wire scan. Rejects non-finite values, negative time offsets, rings over
/// 65535, array lengths that do not fit together, and more points than `limits` allow.
pub fn scan_from_proto(msg: &proto::Scan, limits: &ScanLimits) -> Result<Scan, WireError> {
    if !msg.stamp_secs.is_finite() {
        return Err(WireError::NonFinite {
            field: "stamp_secs",
            index: 0,
        });
    }
    let n = triples("points_xyz", &msg.points_xyz, limits.max_points)?;
    let times = optional_column("time_offsets_secs", &msg.time_offsets_secs, n)?;
    let intensities = optional_column("intensities", &msg.intensities, n)?;
    let rings = optional_column("rings", &msg.rings, n)?;
    let beams = optional_column("beams", &msg.beams, n)?;
    check_times("time_offsets_secs", times)?;
    check_finite("intensities", intensities)?;
    if let Some(index) = rings.iter().position(|&r| r > u32::from(u16::MAX)) {
        return Err(WireError::OutOfRange {
            field: "rings",
            index,
            reason: "ring must be < 65536",
        });
    }
    if let Some(index) = beams.iter().position(|&b| b > u32::from(u16::MAX)) {
        return Err(WireError::OutOfRange {
            field: "beams",
            index,
            reason: "beam must be < 65536",
        });
    }
    let m = triples(
        "no_return_directions_xyz",
        &msg.no_return_directions_xyz,
        limits.max_points,
    )?;
    let nr_times = optional_column(
        "no_return_time_offsets_secs",
        &msg.no_return_time_offsets_secs,
        m,
    )?;
    check_times("no_return_time_offsets_secs", nr_times)?;
    let points = (0..n)
        .map(|i| ScanPoint {
            position: vector(&msg.points_xyz, i),
            time_offset_secs: times.get(i).copied().unwrap_or(0.0),
            intensity: intensities.get(i).copied().unwrap_or(0.0),
            ring: rings.get(i).map_or(0, |&r| r as u16),
            beam: beams.get(i).map_or(0, |&b| b as u16),
        })
        .collect();
    let no_returns = (0..m)
        .map(|i| NoReturn {
            direction: vector(&msg.no_return_directions_xyz, i),
            time_offset_secs: nr_times.get(i).copied().unwrap_or(0.0),
        })
        .collect();
    Ok(Scan {
        seq: msg.seq,
        stamp_secs: msg.stamp_secs,
        points,
        no_returns,
    })
}

/// The i-th triple of a packed xyz array.
fn vector(xyz: &[f32], i: usize) -> Vector3<f32> {
    Vector3::new(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2])
}

/// The number of finite triples in a packed xyz array, at most `max`.
fn triples(field: &'static str, xyz: &[f32], max: usize) -> Result<usize, WireError> {
    if !xyz.len().is_multiple_of(3) {
        return Err(WireError::Length {
            field,
            len: xyz.len(),
            expected: "a multiple of 3".into(),
        });
    }
    let count = xyz.len() / 3;
    if count > max {
        return Err(WireError::TooMany { field, count, max });
    }
    check_finite(field, xyz)?;
    Ok(count)
}

/// A per-point column: empty or exactly `n` values.
fn optional_column<'a, T>(
    field: &'static str,
    values: &'a [T],
    n: usize,
) -> Result<&'a [T], WireError> {
    if values.is_empty() || values.len() == n {
        Ok(values)
    } else {
        Err(WireError::Length {
            field,
            len: values.len(),
            expected: format!("{n} (one per point) or 0"),
        })
    }
}

fn check_finite(field: &'static str, values: &[f32]) -> Result<(), WireError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(WireError::NonFinite { field, index }),
        None => Ok(()),
    }
}

fn check_times(field: &'static str, times: &[f32]) -> Result<(), WireError> {
    check_finite(field, times)?;
    match times.iter().position(|&t| t < 0.0) {
        Some(index) => Err(WireError::OutOfRange {
            field,
            index,
            reason: "time offsets must be >= 0",
        }),
        None => Ok(()),
    }
}
