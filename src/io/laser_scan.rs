//! ROS 2's 2D-laser messages in CDR, as the assembler takes them: `sensor_msgs/msg/LaserScan`
//! and `sensor_msgs/msg/MultiEchoLaserScan` into a [`LaserLine`], the rotator's joint of a
//! `sensor_msgs/msg/JointState` into a [`RotatorAngle`].
//!
//! ROS 2 dropped the header's `seq`; a lost line must still leave a hole in the scan's rings,
//! so [`LineSequencer`] numbers lines by their stamps and the line period (`scan_time`).
//! ROS's conventions match the assembler's: the header stamp is the first beam's time, +∞ is no
//! return, a range above `range_max` is out of range (both clearing rays), below `range_min`
//! too close. A beam of a MultiEchoLaserScan with fewer echoes than the most of the line has no
//! return in the missing ones (+∞).

use crate::assembler::{Echo, LaserLine, RotatorAngle};
use crate::io::cdr::{CdrError, CdrReader};

/// Echoes a beam may have (the UTM-30LX gives up to 3).
pub const MAX_ECHOES: usize = 8;

/// Why a laser message was refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum LaserMsgError {
    /// The CDR encoding is broken.
    #[error(transparent)]
    Cdr(#[from] CdrError),
    /// A header value that must be finite is not.
    #[error("`{0}` is not finite")]
    NonFinite(&'static str),
    /// Arrays whose lengths do not fit together.
    #[error("{0}")]
    Length(String),
    /// The configured joint is in the message without a position.
    #[error("joint `{0}` has no finite position")]
    NoPosition(String),
}

/// A received scan line with the frame it was measured in and the line period.
#[derive(Clone, Debug, PartialEq)]
pub struct ReceivedLine {
    /// `header.frame_id`.
    pub frame_id: String,
    /// `scan_time`: the time between lines (s; 0 when the driver does not say).
    pub scan_time_secs: f32,
    /// The line (`seq` 0: see [`LineSequencer`]).
    pub line: LaserLine,
}

/// The common header of both scan messages, up to the ranges.
fn line_header(r: &mut CdrReader<'_>) -> Result<(String, f32, LaserLine), LaserMsgError> {
    let stamp_secs = r.time_secs("header.stamp")?;
    let frame_id = r.string("header.frame_id")?;
    let mut value = |what| -> Result<f32, LaserMsgError> {
        let v = r.f32(what)?;
        v.is_finite()
            .then_some(v)
            .ok_or(LaserMsgError::NonFinite(what))
    };
    let angle_min_rad = value("angle_min")?;
    let _angle_max = value("angle_max")?;
    let angle_increment_rad = value("angle_increment")?;
    let time_increment_secs = value("time_increment")?;
    let scan_time_secs = value("scan_time")?;
    let range_min_m = value("range_min")?;
    let range_max_m = value("range_max")?;
    let line = LaserLine {
        seq: 0,
        stamp_secs,
        angle_min_rad,
        angle_increment_rad,
        time_increment_secs,
        range_min_m,
        range_max_m,
        echoes: Vec::new(),
    };
    Ok((frame_id, scan_time_secs, line))
}

/// Decodes a `sensor_msgs/msg/LaserScan` (one echo; intensities one per range or none).
pub fn decode_laser_scan(bytes: &[u8]) -> Result<ReceivedLine, LaserMsgError> {
    let mut r = CdrReader::new(bytes)?;
    let (frame_id, scan_time_secs, mut line) = line_header(&mut r)?;
    let ranges = r.f32_sequence("ranges")?;
    let intensities = r.f32_sequence("intensities")?;
    if !intensities.is_empty() && intensities.len() != ranges.len() {
        return Err(LaserMsgError::Length(format!(
            "{} intensities for {} ranges (expected as many or none)",
            intensities.len(),
            ranges.len()
        )));
    }
    line.echoes = vec![Echo {
        ranges,
        intensities,
    }];
    Ok(ReceivedLine {
        frame_id,
        scan_time_secs,
        line,
    })
}

/// A `sensor_msgs/msg/LaserEcho[]`: per beam its echoes.
fn laser_echoes(r: &mut CdrReader<'_>, what: &'static str) -> Result<Vec<Vec<f32>>, CdrError> {
    let n = r.count(4, what)?;
    (0..n).map(|_| r.f32_sequence(what)).collect()
}

/// Per-beam echoes transposed into per-echo arrays, `missing` where a beam has fewer.
fn by_echo(beams: &[Vec<f32>], echoes: usize, missing: f32) -> Vec<Vec<f32>> {
    (0..echoes)
        .map(|e| {
            beams
                .iter()
                .map(|b| b.get(e).copied().unwrap_or(missing))
                .collect()
        })
        .collect()
}

/// Decodes a `sensor_msgs/msg/MultiEchoLaserScan` (per beam up to [`MAX_ECHOES`] echoes,
/// nearest first; intensities per beam as many as its ranges, or none at all).
pub fn decode_multi_echo_laser_scan(bytes: &[u8]) -> Result<ReceivedLine, LaserMsgError> {
    let mut r = CdrReader::new(bytes)?;
    let (frame_id, scan_time_secs, mut line) = line_header(&mut r)?;
    let ranges = laser_echoes(&mut r, "ranges")?;
    let intensities = laser_echoes(&mut r, "intensities")?;
    let echoes = ranges.iter().map(Vec::len).max().unwrap_or(0).max(1);
    if echoes > MAX_ECHOES {
        return Err(LaserMsgError::Length(format!(
            "a beam has {echoes} echoes, at most {MAX_ECHOES} are taken"
        )));
    }
    let matches = intensities.is_empty()
        || (intensities.len() == ranges.len()
            && intensities
                .iter()
                .zip(&ranges)
                .all(|(i, r)| i.len() == r.len()));
    if !matches {
        return Err(LaserMsgError::Length(format!(
            "intensities of {} beams do not match the ranges of {} beams echo for echo",
            intensities.len(),
            ranges.len()
        )));
    }
    let range_by_echo = by_echo(&ranges, echoes, f32::INFINITY);
    let mut intensity_by_echo = by_echo(&intensities, echoes, 0.0);
    if intensities.is_empty() {
        intensity_by_echo = vec![Vec::new(); echoes];
    }
    line.echoes = range_by_echo
        .into_iter()
        .zip(intensity_by_echo)
        .map(|(ranges, intensities)| Echo {
            ranges,
            intensities,
        })
        .collect();
    Ok(ReceivedLine {
        frame_id,
        scan_time_secs,
        line,
    })
}

/// The reading of joint `joint` in a `sensor_msgs/msg/JointState` (its position, and its
/// velocity when the message has velocities); `None` when the message does not name it.
pub fn rotator_from_joint_state(
    bytes: &[u8],
    joint: &str,
) -> Result<Option<RotatorAngle>, LaserMsgError> {
    let mut r = CdrReader::new(bytes)?;
    let stamp_secs = r.time_secs("header.stamp")?;
    let _frame_id = r.string("header.frame_id")?;
    let n = r.count(4, "name")?;
    let names = (0..n)
        .map(|_| r.string("name"))
        .collect::<Result<Vec<_>, _>>()?;
    let position = r.f64_sequence("position")?;
    let velocity = r.f64_sequence("velocity")?;
    let _effort = r.f64_sequence("effort")?;
    if !stamp_secs.is_finite() {
        return Err(LaserMsgError::NonFinite("header.stamp"));
    }
    let Some(i) = names.iter().position(|n| n == joint) else {
        return Ok(None);
    };
    let angle_rad = position
        .get(i)
        .copied()
        .filter(|p| p.is_finite())
        .ok_or_else(|| LaserMsgError::NoPosition(joint.to_owned()))?;
    Ok(Some(RotatorAngle {
        stamp_secs,
        angle_rad,
        velocity_rad_s: velocity.get(i).copied().filter(|v| v.is_finite()),
    }))
}

/// Numbers lines without a sequence number by their stamps: line `k` of a driver whose period
/// is `scan_time` is `round((stamp - first) / scan_time)`, so that a lost line leaves a hole;
/// without a period (0), consecutive numbers.
#[derive(Clone, Debug, Default)]
pub struct LineSequencer {
    first: Option<(f64, u64)>,
    last: Option<u64>,
}

impl LineSequencer {
    /// The sequence number of `line` (never below the last one + 1).
    pub fn number(&mut self, stamp_secs: f64, scan_time_secs: f32) -> u64 {
        let next = self.last.map_or(0, |l| l + 1);
        let period = f64::from(scan_time_secs);
        let seq = match self.first {
            Some((first, base)) if period > 0.0 && stamp_secs.is_finite() => {
                let k = ((stamp_secs - first) / period).round();
                if (0.0..1e15).contains(&k) {
                    (base + k as u64).max(next)
                } else {
                    next
                }
            }
            _ => next,
        };
        if self.first.is_none() || period <= 0.0 {
            self.first = Some((stamp_secs, seq));
        }
        self.last = Some(seq);
        seq
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lost_line_leaves_a_hole_in_the_numbers() {
        let mut s = LineSequencer::default();
        let numbers: Vec<u64> = [0.0, 0.025, 0.075, 0.1]
            .iter()
            .map(|&t| s.number(100.0 + t, 0.025))
            .collect();
        assert_eq!(numbers, [0, 1, 3, 4]);
        let mut s = LineSequencer::default();
        let numbers: Vec<u64> = [0.0, 0.5, 0.7].iter().map(|&t| s.number(t, 0.0)).collect();
        assert_eq!(numbers, [0, 1, 2]);
    }
}
