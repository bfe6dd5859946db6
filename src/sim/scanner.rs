//! Scanner models: the continuously rotating 2D laser of the MAV papers and spinning
//! multi-beam lidars, as a table of beams (time offset, direction, ring) per scan.

use std::f64::consts::{PI, TAU};
use std::fmt;
use std::str::FromStr;

use nalgebra::{Rotation3, Vector3};

use super::SimError;

/// The built-in scanner kinds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScannerKind {
    /// A Hokuyo UTM-30LX-like 2D laser rotated continuously about the vehicle's forward axis.
    Rotating2d,
    /// A Velodyne VLP-16-like spinning lidar: 16 rings over ±15°, 1800 columns, 10 Hz.
    Vlp16,
    /// An Ouster OS1-64-like spinning lidar: 64 rings over ±16.6°, 1024 columns, 10 Hz.
    Os1_64,
}

impl ScannerKind {
    /// The names [`ScannerKind::from_str`] accepts.
    pub const NAMES: [&'static str; 3] = ["rotating2d", "vlp16", "os1-64"];
}

impl FromStr for ScannerKind {
    type Err = SimError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "rotating2d" => Ok(Self::Rotating2d),
            "vlp16" => Ok(Self::Vlp16),
            "os1-64" => Ok(Self::Os1_64),
            other => Err(SimError::UnknownScanner(other.to_owned())),
        }
    }
}

impl fmt::Display for ScannerKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let name = match self {
            Self::Rotating2d => "rotating2d",
            Self::Vlp16 => "vlp16",
            Self::Os1_64 => "os1-64",
        };
        f.write_str(name)
    }
}

/// A 2D laser (mirror spinning in its own x-y plane) on a unit rotating about the sensor's x
/// axis. Beam `j` of a line points at `−fov/2 + j·step` in the laser plane; the laser plane
/// is tilted by `tilt_rad` about the laser's y axis, then turned by the unit's angle about x.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rotating2dPattern {
    /// Beams per line (1080: 270° at 0.25°).
    pub beams_per_line: usize,
    /// Angle between neighbouring beams (rad).
    pub beam_step_rad: f64,
    /// Lines (mirror turns) per second (40).
    pub line_rate_hz: f64,
    /// Lines in one 3D scan (20: half a rotation of the unit).
    pub lines_per_scan: usize,
    /// Turns of the rotating unit per second (1).
    pub rotation_hz: f64,
    /// Tilt of the scan plane away from containing the rotation axis (rad; 0 = contains it).
    pub tilt_rad: f64,
}

/// A spinning multi-beam lidar: `rings` beams fanned between the elevation limits, fired
/// together at each of `columns` azimuths per turn about the sensor z axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpinningPattern {
    /// Beams per column.
    pub rings: usize,
    /// Elevation of ring 0 (the lowest) (rad).
    pub elevation_min_rad: f64,
    /// Elevation of the highest ring (rad).
    pub elevation_max_rad: f64,
    /// Columns (azimuth steps) per turn.
    pub columns: usize,
    /// Turns per second; one scan per turn.
    pub spin_hz: f64,
}

/// How the beams of one scan are laid out in time and direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BeamPattern {
    /// The rotating 2D laser.
    Rotating2d(Rotating2dPattern),
    /// A spinning multi-beam lidar.
    Spinning(SpinningPattern),
}

/// A scanner: beam pattern and measurement model. All fields may be changed before building a
/// [`super::Simulation`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScannerModel {
    /// Which kind the defaults came from.
    pub kind: ScannerKind,
    /// Beam directions and times.
    pub pattern: BeamPattern,
    /// Returns closer than this are discarded (m).
    pub min_range_m: f64,
    /// Beyond this there is no return (m).
    pub max_range_m: f64,
    /// Standard deviation of the Gaussian range noise (m).
    pub range_noise_sigma_m: f64,
    /// Probability that a beam that would hit returns nothing.
    pub dropout_probability: f64,
    /// Probability that a beam at a depth edge returns a range between the two surfaces
    /// (mixed pixel); 0 turns the effect off.
    pub mixed_pixel_probability: f64,
    /// Beam footprint used to detect depth edges for mixed pixels (rad).
    pub beam_divergence_rad: f64,
}

impl ScannerModel {
    /// The defaults of a kind: UTM-30LX (0.1-30 m, σ 1.5 cm), VLP-16 (0.5-100 m, σ 2.5 cm),
    /// OS1-64 (0.3-120 m, σ 2 cm); 0.5 % random dropouts; no mixed pixels.
    pub fn new(kind: ScannerKind) -> Self {
        let deg = PI / 180.0;
        let spinning = |rings, half_fov_deg: f64, columns| {
            BeamPattern::Spinning(SpinningPattern {
                rings,
                elevation_min_rad: -half_fov_deg * deg,
                elevation_max_rad: half_fov_deg * deg,
                columns,
                spin_hz: 10.0,
            })
        };
        let (pattern, min_range_m, max_range_m, range_noise_sigma_m) = match kind {
            ScannerKind::Rotating2d => {
                let pattern = BeamPattern::Rotating2d(Rotating2dPattern {
                    beams_per_line: 1080,
                    beam_step_rad: 0.25 * deg,
                    line_rate_hz: 40.0,
                    lines_per_scan: 20,
                    rotation_hz: 1.0,
                    tilt_rad: 0.0,
                });
                (pattern, 0.1, 30.0, 0.015)
            }
            ScannerKind::Vlp16 => (spinning(16, 15.0, 1800), 0.5, 100.0, 0.025),
            ScannerKind::Os1_64 => (spinning(64, 16.6, 1024), 0.3, 120.0, 0.02),
        };
        Self {
            kind,
            pattern,
            min_range_m,
            max_range_m,
            range_noise_sigma_m,
            dropout_probability: 0.005,
            mixed_pixel_probability: 0.0,
            beam_divergence_rad: 0.003,
        }
    }

    /// Seconds between scan starts: half a rotation (rotating 2D), one turn (spinning).
    pub fn scan_period_secs(&self) -> f64 {
        match &self.pattern {
            BeamPattern::Rotating2d(p) => p.lines_per_scan as f64 / p.line_rate_hz,
            BeamPattern::Spinning(p) => 1.0 / p.spin_hz,
        }
    }

    /// Beams per scan (returns plus no-returns before dropouts and range limits).
    pub fn beams_per_scan(&self) -> usize {
        match &self.pattern {
            BeamPattern::Rotating2d(p) => p.beams_per_line * p.lines_per_scan,
            BeamPattern::Spinning(p) => p.rings * p.columns,
        }
    }
}

impl From<ScannerKind> for ScannerModel {
    fn from(kind: ScannerKind) -> Self {
        Self::new(kind)
    }
}

/// One beam of a scan: when it fires, where it points (sensor frame), which ring.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Beam {
    pub time_offset_secs: f64,
    pub direction: Vector3<f64>,
    pub ring: u16,
    /// Beam within its line (rotating 2D) or column (spinning).
    pub index: u16,
}

/// The beams of a scan starting at time 0, in acquisition order. A scan starting at `stamp`
/// has the same beams turned by [`scan_rotation`].
pub(crate) fn beam_table(model: &ScannerModel) -> Vec<Beam> {
    match &model.pattern {
        BeamPattern::Rotating2d(p) => rotating_beams(p),
        BeamPattern::Spinning(p) => spinning_beams(p),
    }
}

/// The rotating unit's angle is `2π · rotation_hz · t` at absolute time `t`, so consecutive
/// scans continue the rotation: a scan at `stamp` is the table turned by this (the identity
/// for spinning lidars, whose scans start at the same azimuth).
pub(crate) fn scan_rotation(model: &ScannerModel, stamp_secs: f64) -> Rotation3<f64> {
    match &model.pattern {
        BeamPattern::Rotating2d(p) => {
            let angle = (TAU * p.rotation_hz * stamp_secs).rem_euclid(TAU);
            Rotation3::from_axis_angle(&Vector3::x_axis(), angle)
        }
        BeamPattern::Spinning(_) => Rotation3::identity(),
    }
}

fn rotating_beams(p: &Rotating2dPattern) -> Vec<Beam> {
    let line_secs = 1.0 / p.line_rate_hz;
    // The mirror sweeps a full turn per line; the beams fill `beams_per_line` steps of it.
    let beam_secs = line_secs * p.beam_step_rad / TAU;
    let fov = p.beams_per_line as f64 * p.beam_step_rad;
    let tilt = Rotation3::from_axis_angle(&Vector3::y_axis(), p.tilt_rad);
    let mut out = Vec::with_capacity(p.beams_per_line * p.lines_per_scan);
    for line in 0..p.lines_per_scan {
        for j in 0..p.beams_per_line {
            let t = line as f64 * line_secs + j as f64 * beam_secs;
            let unit = Rotation3::from_axis_angle(&Vector3::x_axis(), TAU * p.rotation_hz * t);
            let theta = -fov / 2.0 + (j as f64 + 0.5) * p.beam_step_rad;
            let in_laser = Vector3::new(theta.cos(), theta.sin(), 0.0);
            out.push(Beam {
                time_offset_secs: t,
                direction: unit * (tilt * in_laser),
                ring: line as u16,
                index: j as u16,
            });
        }
    }
    out
}

fn spinning_beams(p: &SpinningPattern) -> Vec<Beam> {
    let column_secs = 1.0 / (p.spin_hz * p.columns as f64);
    let ring_step = if p.rings > 1 {
        (p.elevation_max_rad - p.elevation_min_rad) / (p.rings - 1) as f64
    } else {
        0.0
    };
    let elevations: Vec<(f64, f64)> = (0..p.rings)
        .map(|r| {
            let e = p.elevation_min_rad + r as f64 * ring_step;
            (e.cos(), e.sin())
        })
        .collect();
    let mut out = Vec::with_capacity(p.rings * p.columns);
    for c in 0..p.columns {
        // Start behind the sensor (azimuth −π) and turn counter-clockwise seen from above.
        let azimuth = -PI + TAU * c as f64 / p.columns as f64;
        let (sa, ca) = azimuth.sin_cos();
        for (ring, &(ce, se)) in elevations.iter().enumerate() {
            out.push(Beam {
                time_offset_secs: c as f64 * column_secs,
                direction: Vector3::new(ce * ca, ce * sa, se),
                ring: ring as u16,
                index: c as u16,
            });
        }
    }
    out
}
