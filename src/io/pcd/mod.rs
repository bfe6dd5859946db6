//! PCD files (PCL): `ascii`, `binary` and `binary_compressed` data, any field set, types and
//! counts. `x y z` are required; `intensity` (or `i`), a time field and `ring` are read when
//! present, every other field is skipped.
//!
//! Time fields (`t`, `time`, `timestamp`, `offset_time`): integer types are nanoseconds (Ouster
//! `t`, Livox `offset_time`), float types are seconds (Velodyne `time`, Hesai `timestamp`).
//! They are made relative to the earliest finite point time, so a scan starts at 0 even when the
//! file holds absolute or negative times.

mod header;
pub mod lzf;
mod write;

pub use header::{Encoding, Field, Header, Kind};
pub use write::{to_pcd_bytes, write_pcd};

use crate::io::{FormatError, IoError, MEMORY, PointCloud, read_file};
use nalgebra::Vector3;
use std::borrow::Cow;
use std::path::Path;

/// Names accepted for the per-point time, in order of preference.
pub const TIME_FIELDS: [&str; 4] = ["t", "time", "timestamp", "offset_time"];
/// Names accepted for the intensity, in order of preference.
pub const INTENSITY_FIELDS: [&str; 2] = ["intensity", "i"];

/// Reads a PCD file.
pub fn read_pcd(path: &Path) -> Result<PointCloud, IoError> {
    parse_pcd(&read_file(path)?).map_err(|e| e.with_path(path))
}

/// Parses a PCD file held in memory (errors name the path `<memory>`).
pub fn parse_pcd(bytes: &[u8]) -> Result<PointCloud, IoError> {
    decode(bytes).map_err(|reason| reason.at(MEMORY))
}

fn decode(bytes: &[u8]) -> Result<PointCloud, FormatError> {
    let header = Header::parse(bytes)?;
    let body = Body::new(&header, bytes)?;
    let [x, y, z] = ["x", "y", "z"].map(|name| body.required(&header, name));
    let positions = x?
        .iter()
        .zip(y?)
        .zip(z?)
        .map(|((&x, y), z)| Vector3::new(x as f32, y as f32, z as f32))
        .collect();
    let intensity = first_present(&header, &INTENSITY_FIELDS).map(|name| {
        body.column(&header, name)
            .iter()
            .map(|&v| v as f32)
            .collect()
    });
    let time = first_present(&header, &TIME_FIELDS).map(|name| times(&header, &body, name));
    let ring = header
        .find("ring")
        .map(|_| rings(&body.column(&header, "ring")))
        .transpose()?;
    Ok(PointCloud {
        positions,
        intensity,
        time,
        ring,
    })
}

fn first_present<'n>(header: &Header, names: &[&'n str]) -> Option<&'n str> {
    names.iter().copied().find(|n| header.find(n).is_some())
}

/// Seconds from the earliest finite point time.
fn times(header: &Header, body: &Body, name: &str) -> Vec<f32> {
    let Some((field, _, _)) = header.find(name) else {
        return Vec::new();
    };
    let scale = if field.kind == Kind::Float { 1.0 } else { 1e-9 };
    let values = body.column(header, name);
    let start = values
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(f64::INFINITY, f64::min);
    values
        .iter()
        .map(|&v| ((v - start) * scale) as f32)
        .collect()
}

fn rings(values: &[f64]) -> Result<Vec<u16>, FormatError> {
    values
        .iter()
        .map(|&v| {
            if v.fract() == 0.0 && (0.0..=u16::MAX as f64).contains(&v) {
                Ok(v as u16)
            } else {
                Err(FormatError::BadField {
                    field: "ring".into(),
                    reason: format!("{v} is not a ring number in 0..=65535"),
                })
            }
        })
        .collect()
}

/// The point data, decoded far enough to read any field as a column of `f64`.
enum Body<'a> {
    /// Ascii: `values_per_point` numbers per point, row after row.
    Text(Vec<f64>),
    /// Binary records point after point, or decompressed data field after field (`by_field`).
    Bytes { data: Cow<'a, [u8]>, by_field: bool },
}

impl<'a> Body<'a> {
    fn new(header: &Header, bytes: &'a [u8]) -> Result<Self, FormatError> {
        let data = &bytes[header.data_start..];
        let first_line = bytes[..header.data_start]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1;
        let needed = header.points * header.point_size();
        match header.encoding {
            Encoding::Ascii => Ok(Body::Text(ascii_values(header, data, first_line)?)),
            Encoding::Binary => {
                check_binary_len(data, needed)?;
                Ok(Body::Bytes {
                    data: Cow::Borrowed(&data[..needed]),
                    by_field: false,
                })
            }
            Encoding::BinaryCompressed => Ok(Body::Bytes {
                data: Cow::Owned(decompress(data, needed)?),
                by_field: true,
            }),
        }
    }

    fn required(&self, header: &Header, name: &str) -> Result<Vec<f64>, FormatError> {
        match header.find(name) {
            Some((field, _, _)) if field.count == 1 => Ok(self.column(header, name)),
            Some(_) => Err(FormatError::BadField {
                field: name.into(),
                reason: "must have COUNT 1".into(),
            }),
            None => Err(FormatError::BadField {
                field: name.into(),
                reason: "missing (x y z are required)".into(),
            }),
        }
    }

    /// The first element of field `name` for every point (empty if there is no such field).
    fn column(&self, header: &Header, name: &str) -> Vec<f64> {
        let Some((field, offset, column)) = header.find(name) else {
            return Vec::new();
        };
        let n = header.points;
        match self {
            Body::Text(values) => {
                let per_point = header.values_per_point();
                (0..n).map(|i| values[i * per_point + column]).collect()
            }
            Body::Bytes { data, by_field } => {
                let (base, stride) = if *by_field {
                    (n * offset, field.size * field.count)
                } else {
                    (offset, header.point_size())
                };
                (0..n)
                    .map(|i| scalar(&data[base + i * stride..][..field.size], field.kind))
                    .collect()
            }
        }
    }
}

/// One little-endian scalar of `kind` and `bytes.len()` bytes (1, 2, 4 or 8), as `f64`.
fn scalar(bytes: &[u8], kind: Kind) -> f64 {
    fn fixed<const N: usize>(bytes: &[u8]) -> [u8; N] {
        bytes.try_into().expect("the header checked the size")
    }
    match (kind, bytes.len()) {
        (Kind::Float, 4) => f32::from_le_bytes(fixed(bytes)) as f64,
        (Kind::Float, _) => f64::from_le_bytes(fixed(bytes)),
        (Kind::Uint, 1) => bytes[0] as f64,
        (Kind::Uint, 2) => u16::from_le_bytes(fixed(bytes)) as f64,
        (Kind::Uint, 4) => u32::from_le_bytes(fixed(bytes)) as f64,
        (Kind::Uint, _) => u64::from_le_bytes(fixed(bytes)) as f64,
        (Kind::Int, 1) => bytes[0] as i8 as f64,
        (Kind::Int, 2) => i16::from_le_bytes(fixed(bytes)) as f64,
        (Kind::Int, 4) => i32::from_le_bytes(fixed(bytes)) as f64,
        (Kind::Int, _) => i64::from_le_bytes(fixed(bytes)) as f64,
    }
}

fn check_binary_len(data: &[u8], needed: usize) -> Result<(), FormatError> {
    if data.len() < needed {
        return Err(FormatError::Truncated {
            what: "data bytes for the declared points".into(),
            needed,
            have: data.len(),
        });
    }
    let extra = &data[needed..];
    if !extra.iter().all(u8::is_ascii_whitespace) {
        return Err(FormatError::Inconsistent(format!(
            "{} bytes of data after the {needed} the declared points fill",
            extra.len()
        )));
    }
    Ok(())
}

fn decompress(data: &[u8], needed: usize) -> Result<Vec<u8>, FormatError> {
    let word = |k: usize| {
        data.get(4 * k..4 * k + 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
            .ok_or_else(|| FormatError::Truncated {
                what: "bytes for the binary_compressed size words".into(),
                needed: 8,
                have: data.len(),
            })
    };
    let (packed, raw) = (word(0)?, word(1)?);
    if raw != needed {
        return Err(FormatError::Inconsistent(format!(
            "binary_compressed holds {raw} bytes, the declared points need {needed}"
        )));
    }
    let stream = data
        .get(8..8 + packed)
        .ok_or_else(|| FormatError::Truncated {
            what: "bytes for the binary_compressed stream".into(),
            needed: 8 + packed,
            have: data.len(),
        })?;
    // An LZF chunk of 3 bytes yields at most 264: a larger claim is a lie, not worth allocating.
    if raw > 100 * packed.max(1) {
        return Err(FormatError::Inconsistent(format!(
            "{packed} compressed bytes cannot hold {raw}"
        )));
    }
    lzf::decompress(stream, raw).map_err(|e| FormatError::Inconsistent(e.to_string()))
}

fn ascii_values(header: &Header, data: &[u8], first_line: usize) -> Result<Vec<f64>, FormatError> {
    let text = std::str::from_utf8(data).map_err(|e| FormatError::BadLine {
        line: first_line,
        reason: format!("ascii data is not text ({e})"),
    })?;
    let per_point = header.values_per_point();
    let mut values = Vec::with_capacity(per_point * header.points.min(data.len() / 2));
    let mut rows = 0;
    for (k, line) in text.lines().enumerate() {
        let bad = |reason: String| FormatError::BadLine {
            line: first_line + k,
            reason,
        };
        let before = values.len();
        for token in line.split_whitespace() {
            values.push(
                token
                    .parse::<f64>()
                    .map_err(|_| bad(format!("`{token}` is not a number")))?,
            );
        }
        match values.len() - before {
            0 => continue,
            got if got != per_point => {
                return Err(bad(format!("{got} values, the fields need {per_point}")));
            }
            _ => rows += 1,
        }
        if rows > header.points {
            return Err(FormatError::Inconsistent(format!(
                "more point lines than POINTS {}",
                header.points
            )));
        }
    }
    if rows < header.points {
        return Err(FormatError::Truncated {
            what: "ascii point lines".into(),
            needed: header.points,
            have: rows,
        });
    }
    Ok(values)
}
