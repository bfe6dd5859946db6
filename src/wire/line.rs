//! Lines and rotator readings of a rotating 2D laser: `egomap.v1.LaserLine` and
//! `egomap.v1.RotatorAngle` to and from the assembler's [`LaserLine`] and [`RotatorAngle`].
//! Decoding checks the sizes against the limits before anything else; the assembler checks the
//! contents (finite header, consistent lengths, time order).

use prost::Message;

use super::{WireError, proto};
use crate::assembler::{Echo, LaserLine, RotatorAngle};

/// Most bytes a line may take: 64 echoes of 65,536 beams with intensities, 4 bytes each, and
/// 64 KiB of header. A larger payload is refused before it is decoded.
pub const MAX_LINE_BYTES: usize = 64 * 65_536 * 8 + (64 << 10);

/// The wire form of a line.
pub fn line_to_proto(line: &LaserLine, frame_id: &str) -> proto::LaserLine {
    proto::LaserLine {
        seq: line.seq,
        stamp_secs: line.stamp_secs,
        frame_id: frame_id.to_owned(),
        angle_min: line.angle_min_rad,
        angle_increment: line.angle_increment_rad,
        time_increment: line.time_increment_secs,
        range_min: line.range_min_m,
        range_max: line.range_max_m,
        echoes: line
            .echoes
            .iter()
            .map(|e| proto::LaserEcho {
                ranges: e.ranges.clone(),
                intensities: e.intensities.clone(),
            })
            .collect(),
    }
}

impl From<proto::LaserLine> for LaserLine {
    /// Moves the arrays; the assembler checks them.
    fn from(msg: proto::LaserLine) -> Self {
        Self {
            seq: msg.seq,
            stamp_secs: msg.stamp_secs,
            angle_min_rad: msg.angle_min,
            angle_increment_rad: msg.angle_increment,
            time_increment_secs: msg.time_increment,
            range_min_m: msg.range_min,
            range_max_m: msg.range_max,
            echoes: msg
                .echoes
                .into_iter()
                .map(|e| Echo {
                    ranges: e.ranges,
                    intensities: e.intensities,
                })
                .collect(),
        }
    }
}

impl From<&RotatorAngle> for proto::RotatorAngle {
    fn from(a: &RotatorAngle) -> Self {
        Self {
            stamp_secs: a.stamp_secs,
            angle: a.angle_rad,
            velocity: a.velocity_rad_s,
            joint: String::new(),
        }
    }
}

impl From<proto::RotatorAngle> for RotatorAngle {
    fn from(msg: proto::RotatorAngle) -> Self {
        Self {
            stamp_secs: msg.stamp_secs,
            angle_rad: msg.angle,
            velocity_rad_s: msg.velocity,
        }
    }
}

/// Decodes a line; an empty payload and one over [`MAX_LINE_BYTES`] are refused (the latter
/// before decoding).
pub fn decode_line(payload: &[u8]) -> Result<LaserLine, WireError> {
    if payload.len() > MAX_LINE_BYTES {
        return Err(WireError::TooLarge {
            field: "line",
            bytes: payload.len(),
            max: MAX_LINE_BYTES,
        });
    }
    if payload.is_empty() {
        return Err(WireError::Empty);
    }
    Ok(proto::LaserLine::decode(payload)?.into())
}

/// Decodes a rotator reading; an empty payload (no field set) is refused.
pub fn decode_rotator(payload: &[u8]) -> Result<RotatorAngle, WireError> {
    if payload.is_empty() {
        return Err(WireError::Empty);
    }
    Ok(proto::RotatorAngle::decode(payload)?.into())
}
