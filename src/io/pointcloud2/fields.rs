//! Point fields: layout checks, typed reads, time units, and the conversion to a [`Scan`].

use nalgebra::Vector3;

use super::{PointCloud2, PointCloud2Error, ScanConversion};
use crate::{Scan, ScanPoint};

/// `sensor_msgs/msg/PointField` datatype codes.
const INT8: u8 = 1;
const UINT8: u8 = 2;
const INT16: u8 = 3;
const UINT16: u8 = 4;
const INT32: u8 = 5;
const UINT32: u8 = 6;
const FLOAT32: u8 = 7;
const FLOAT64: u8 = 8;

/// Names of the per-point time field, in order of preference.
const TIME_FIELDS: [&str; 3] = ["t", "time", "timestamp"];
/// Names of the scan-line field, in order of preference.
const RING_FIELDS: [&str; 3] = ["ring", "line", "channel"];
/// A scan whose point times span more than this (s) has its time unit misread.
const MAX_SCAN_SPAN_SECS: f64 = 60.0;

/// One `sensor_msgs/msg/PointField`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PointField {
    /// Field name (`x`, `intensity`, `t`, ...).
    pub name: String,
    /// Byte offset within a point.
    pub offset: u32,
    /// Datatype code (1 INT8 … 8 FLOAT64).
    pub datatype: u8,
    /// Number of elements.
    pub count: u32,
}

/// Bytes of one element of a datatype, `None` for an unknown code.
pub fn datatype_size(datatype: u8) -> Option<u32> {
    match datatype {
        INT8 | UINT8 => Some(1),
        INT16 | UINT16 => Some(2),
        INT32 | UINT32 | FLOAT32 => Some(4),
        FLOAT64 => Some(8),
        _ => None,
    }
}

/// How the values of the per-point time field are read.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TimeEncoding {
    /// Decided from the datatype: integers are ns relative to the header stamp (Ouster `t`),
    /// float32 s relative (Velodyne, LIO-SAM `time`), float64 s or ns absolute when the values
    /// lie near the header stamp (Hesai, Robosense, Livox `timestamp`) and s relative otherwise.
    #[default]
    Auto,
    /// Seconds since the header stamp.
    RelativeSecs,
    /// Nanoseconds since the header stamp.
    RelativeNanos,
    /// Seconds since the epoch.
    AbsoluteSecs,
    /// Nanoseconds since the epoch.
    AbsoluteNanos,
}

pub(super) fn check_layout(cloud: &PointCloud2) -> Result<(), PointCloud2Error> {
    for f in &cloud.fields {
        let size = datatype_size(f.datatype).ok_or_else(|| PointCloud2Error::UnknownDatatype {
            name: f.name.clone(),
            datatype: f.datatype,
        })?;
        let bytes = u64::from(size) * u64::from(f.count.max(1));
        if u64::from(f.offset) + bytes > u64::from(cloud.point_step) {
            return Err(PointCloud2Error::FieldOutOfBounds {
                name: f.name.clone(),
                offset: f.offset,
                bytes,
                point_step: cloud.point_step,
            });
        }
    }
    let min_row = u64::from(cloud.width) * u64::from(cloud.point_step);
    if u64::from(cloud.row_step) < min_row {
        return Err(PointCloud2Error::Layout(format!(
            "row_step {} < width {} x point_step {}",
            cloud.row_step, cloud.width, cloud.point_step
        )));
    }
    let expected = u64::from(cloud.row_step) * u64::from(cloud.height);
    if cloud.data.len() as u64 != expected {
        return Err(PointCloud2Error::Layout(format!(
            "data has {} bytes, row_step {} x height {} = {expected}",
            cloud.data.len(),
            cloud.row_step,
            cloud.height
        )));
    }
    Ok(())
}

/// Where and how to read one scalar of every point.
#[derive(Clone, Copy, Debug)]
struct Column {
    offset: usize,
    datatype: u8,
    big_endian: bool,
}

impl Column {
    fn of(cloud: &PointCloud2, field: &PointField) -> Self {
        Self {
            offset: field.offset as usize,
            datatype: field.datatype,
            big_endian: cloud.is_bigendian,
        }
    }

    /// The value in `point` (a slice of `point_step` bytes; the layout check keeps it in bounds).
    fn read(&self, point: &[u8]) -> f64 {
        let size = datatype_size(self.datatype).unwrap_or(1) as usize;
        let mut b = [0u8; 8];
        b[..size].copy_from_slice(&point[self.offset..self.offset + size]);
        if self.big_endian {
            b[..size].reverse();
        }
        match self.datatype {
            INT8 => f64::from(b[0] as i8),
            UINT8 => f64::from(b[0]),
            INT16 => f64::from(i16::from_le_bytes([b[0], b[1]])),
            UINT16 => f64::from(u16::from_le_bytes([b[0], b[1]])),
            INT32 => f64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            UINT32 => f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            FLOAT32 => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            _ => f64::from_le_bytes(b),
        }
    }
}

fn float_column(cloud: &PointCloud2, name: &'static str) -> Result<Column, PointCloud2Error> {
    let f = cloud
        .field(name)
        .ok_or(PointCloud2Error::MissingField(name))?;
    if f.datatype != FLOAT32 && f.datatype != FLOAT64 {
        return Err(PointCloud2Error::FieldType {
            name: f.name.clone(),
            datatype: f.datatype,
            expected: "FLOAT32 (7) or FLOAT64 (8)",
        });
    }
    Ok(Column::of(cloud, f))
}

fn first_column(cloud: &PointCloud2, names: &[&str]) -> Option<(String, Column)> {
    let f = names.iter().find_map(|n| cloud.field(n))?;
    Some((f.name.clone(), Column::of(cloud, f)))
}

/// Every point's bytes, row by row.
fn points(cloud: &PointCloud2) -> impl Iterator<Item = &[u8]> {
    let (step, row_step) = (cloud.point_step as usize, cloud.row_step as usize);
    (0..cloud.height as usize).flat_map(move |row| {
        (0..cloud.width as usize).map(move |col| {
            let start = row * row_step + col * step;
            &cloud.data[start..start + step]
        })
    })
}

/// The encoding of the time column, `Auto` resolved from its datatype and first value.
fn resolve_time(encoding: TimeEncoding, column: &Column, first: f64, stamp: f64) -> TimeEncoding {
    if encoding != TimeEncoding::Auto {
        return encoding;
    }
    const NEAR_SECS: f64 = 1e5;
    match column.datatype {
        FLOAT32 => TimeEncoding::RelativeSecs,
        FLOAT64 if stamp > NEAR_SECS && (first - stamp).abs() < NEAR_SECS => {
            TimeEncoding::AbsoluteSecs
        }
        FLOAT64 if stamp > NEAR_SECS && (first * 1e-9 - stamp).abs() < NEAR_SECS => {
            TimeEncoding::AbsoluteNanos
        }
        FLOAT64 if first > 1e15 => TimeEncoding::AbsoluteNanos,
        FLOAT64 if first > NEAR_SECS => TimeEncoding::AbsoluteSecs,
        FLOAT64 => TimeEncoding::RelativeSecs,
        _ => TimeEncoding::RelativeNanos,
    }
}

/// Seconds from the header stamp to a raw time value (kept relative: a UNIX time in f64 only
/// resolves 0.2 µs).
fn secs_since_stamp(encoding: TimeEncoding, value: f64, stamp: f64) -> f64 {
    match encoding {
        TimeEncoding::RelativeSecs | TimeEncoding::Auto => value,
        TimeEncoding::RelativeNanos => value * 1e-9,
        TimeEncoding::AbsoluteSecs => value - stamp,
        TimeEncoding::AbsoluteNanos => value * 1e-9 - stamp,
    }
}

/// A point before its time becomes an offset.
struct RawPoint {
    position: Vector3<f32>,
    /// Seconds since the header stamp.
    time_secs: f64,
    intensity: f32,
    ring: u16,
}

pub(super) fn to_scan(
    cloud: &PointCloud2,
    seq: u64,
    conversion: &ScanConversion,
) -> Result<Scan, PointCloud2Error> {
    if cloud.len() > conversion.max_points as u64 {
        return Err(PointCloud2Error::TooManyPoints {
            count: cloud.len(),
            max: conversion.max_points,
        });
    }
    cloud.check_layout()?;
    let xyz = [
        float_column(cloud, "x")?,
        float_column(cloud, "y")?,
        float_column(cloud, "z")?,
    ];
    let time = first_column(cloud, &TIME_FIELDS);
    let intensity = first_column(cloud, &["intensity"]).map(|(_, c)| c);
    let ring = first_column(cloud, &RING_FIELDS);
    let stamp = cloud.stamp_secs;
    let encoding = match (&time, points(cloud).next()) {
        (Some((_, c)), Some(p)) => resolve_time(conversion.time, c, c.read(p), stamp),
        _ => TimeEncoding::RelativeSecs,
    };
    let mut raw = Vec::with_capacity(cloud.len() as usize);
    for (i, p) in points(cloud).enumerate() {
        let position = Vector3::new(xyz[0].read(p), xyz[1].read(p), xyz[2].read(p)).cast::<f32>();
        if !position.iter().all(|c| c.is_finite()) || position == Vector3::zeros() {
            continue;
        }
        let time_secs = time
            .as_ref()
            .map_or(0.0, |(_, c)| secs_since_stamp(encoding, c.read(p), stamp));
        let ring = match &ring {
            Some((name, c)) => ring_value(name, c.read(p), i)?,
            None => 0,
        };
        raw.push(RawPoint {
            position,
            time_secs,
            intensity: intensity.map_or(0.0, |c| c.read(p) as f32),
            ring,
        });
    }
    let name = time.as_ref().map_or("", |(n, _)| n.as_str());
    let first = earliest(&raw, name)?;
    let points = raw
        .into_iter()
        .map(|r| ScanPoint {
            position: r.position,
            time_offset_secs: (r.time_secs - first) as f32,
            intensity: r.intensity,
            ring: r.ring,
            beam: 0,
        })
        .collect();
    Ok(Scan {
        seq,
        stamp_secs: stamp + first,
        points,
        no_returns: Vec::new(),
    })
}

fn ring_value(name: &str, value: f64, index: usize) -> Result<u16, PointCloud2Error> {
    if value.is_finite() && (0.0..=f64::from(u16::MAX)).contains(&value.round()) {
        Ok(value.round() as u16)
    } else {
        Err(PointCloud2Error::Layout(format!(
            "`{name}` of point {index} is {value}, outside 0..=65535"
        )))
    }
}

/// The earliest point time since the header stamp (0 for no points), after checking the span.
fn earliest(raw: &[RawPoint], name: &str) -> Result<f64, PointCloud2Error> {
    let bad = |reason: String| PointCloud2Error::BadTime {
        name: name.to_owned(),
        reason,
    };
    if let Some(p) = raw.iter().find(|p| !p.time_secs.is_finite()) {
        return Err(bad(format!("non-finite time {}", p.time_secs)));
    }
    let first = raw
        .iter()
        .map(|p| p.time_secs)
        .fold(f64::INFINITY, f64::min);
    let last = raw
        .iter()
        .map(|p| p.time_secs)
        .fold(f64::NEG_INFINITY, f64::max);
    if raw.is_empty() {
        return Ok(0.0);
    }
    if last - first > MAX_SCAN_SPAN_SECS {
        return Err(bad(format!(
            "point times span {:.3e} s in one scan: wrong unit? set the time encoding",
            last - first
        )));
    }
    Ok(first)
}
