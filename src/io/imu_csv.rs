//! IMU samples as text (`imu.csv` of an `egomap sim` dataset): a header line
//! `stamp_s,wx,wy,wz,ax,ay,az`, then one sample a line, comma-separated: the stamp (s), the
//! angular velocity (rad/s) and the specific force (m/s²) in the IMU frame. Numbers are written
//! in the shortest form that reads back to the same `f64`, so a file round-trips exactly.

use std::fmt::Write as _;
use std::path::Path;

use super::poses::{data_lines, expect_len, numbers};
use super::{FormatError, IoError, parse_text_file};
use crate::scan::ImuSample;

/// The header line.
pub const IMU_CSV_HEADER: &str = "stamp_s,wx,wy,wz,ax,ay,az";

/// The text of `samples`, header first, every line ended.
pub fn format_imu_csv(samples: &[ImuSample]) -> String {
    let mut text = String::with_capacity(64 * (samples.len() + 1));
    text.push_str(IMU_CSV_HEADER);
    text.push('\n');
    for s in samples {
        let (w, a) = (&s.angular_velocity, &s.linear_acceleration);
        let _ = writeln!(
            text,
            "{},{},{},{},{},{},{}",
            s.stamp_secs, w.x, w.y, w.z, a.x, a.y, a.z
        );
    }
    text
}

/// Parses the text of an IMU file. Refuses a missing header, a line that is not seven finite
/// numbers (naming its line), and a last line without its line end (a cut file).
pub fn parse_imu_csv(text: &str) -> Result<Vec<ImuSample>, FormatError> {
    let mut lines = data_lines(text);
    match lines.next() {
        Some((_, header)) if header.replace(' ', "") == IMU_CSV_HEADER => {}
        other => {
            return Err(FormatError::BadLine {
                line: other.map_or(1, |(n, _)| n),
                reason: format!("expected the header `{IMU_CSV_HEADER}`"),
            });
        }
    }
    if !text.ends_with('\n') {
        return Err(FormatError::BadLine {
            line: text.lines().count(),
            reason: "truncated: the last line has no line end".into(),
        });
    }
    lines
        .map(|(n, line)| {
            let v = numbers(n, line, Some(','))?;
            expect_len(n, &v, 7)?;
            Ok(ImuSample {
                stamp_secs: v[0],
                angular_velocity: nalgebra::Vector3::new(v[1], v[2], v[3]),
                linear_acceleration: nalgebra::Vector3::new(v[4], v[5], v[6]),
            })
        })
        .collect()
}

/// Reads an IMU file (see [`parse_imu_csv`]).
pub fn read_imu_csv(path: &Path) -> Result<Vec<ImuSample>, IoError> {
    parse_text_file(path, parse_imu_csv)
}
