//! The rotating 2D laser's raw output: the lines of each scan (ranges per beam, as a Hokuyo
//! driver publishes them) and the rotator's angle readings at their own rate with jitter. The
//! lines are made from the same beam measurements as [`Simulation::scan_at`], so assembling
//! them with [`assembler_config`] gives back the simulator's own 3D scans.

use std::f64::consts::{PI, TAU};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::SimError;
use super::scanner::{BeamPattern, Rotating2dPattern, ScannerModel};
use super::simulation::{Measured, Simulation};
use crate::assembler::{
    AssemblerConfig, Echo, LaserInput, LaserLine, Mount, RotatorAngle, ShadowFilter,
};

/// How the rotator's readings are produced.
#[derive(Clone, Debug, PartialEq)]
pub struct RotatorOptions {
    /// Readings per second (100).
    pub rate_hz: f64,
    /// Each reading is taken up to this late after its slot (s, uniform in `[0, jitter)`, as a
    /// control loop's scheduling delays it; the stamp is the true time of the reading).
    pub jitter_secs: f64,
    /// Intervals `[from, to)` (s) without readings: a lost stretch of the angle stream.
    pub outages: Vec<(f64, f64)>,
}

impl Default for RotatorOptions {
    /// 100 Hz with 1 ms of jitter, no outage.
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            jitter_secs: 0.001,
            outages: Vec::new(),
        }
    }
}

/// The rotating pattern of `model`, or why it has none.
fn rotating(model: &ScannerModel) -> Result<&Rotating2dPattern, SimError> {
    match &model.pattern {
        BeamPattern::Rotating2d(p) => Ok(p),
        BeamPattern::Spinning(_) => Err(SimError::InvalidOption {
            option: "output",
            reason: format!("lines need the rotating2d scanner, not {}", model.kind),
        }),
    }
}

/// The assembler settings that match the simulator's rotating scanner: the rotator turns about
/// the sensor's x axis, the laser plane is tilted by the pattern's `tilt_rad` about its y axis.
pub fn assembler_config(model: &ScannerModel) -> Result<AssemblerConfig, SimError> {
    let p = rotating(model)?;
    Ok(AssemblerConfig {
        rotator_from_laser: Mount {
            translation_m: [0.0; 3],
            rpy_deg: [0.0, p.tilt_rad.to_degrees(), 0.0],
        },
        // A simulated scanner without mixed pixels has no jump-edge artefacts to remove.
        shadow_filter: ShadowFilter {
            enabled: model.mixed_pixel_probability > 0.0,
            ..ShadowFilter::default()
        },
        ..AssemblerConfig::default()
    })
}

impl Simulation {
    /// The lines of the scan that [`Simulation::scan_at`] gives for `stamp` and `seq`: the same
    /// beams with the same noise, as ranges (+∞ without a return, −∞ too close). Line `i` has
    /// sequence number `seq · lines_per_scan + i`.
    pub fn lines_at(&self, stamp: f64, seq: u64) -> Result<Vec<LaserLine>, SimError> {
        let model = self.scanner();
        let p = rotating(model)?;
        let line_secs = 1.0 / p.line_rate_hz;
        let fov = p.beams_per_line as f64 * p.beam_step_rad;
        let template = LaserLine {
            seq: 0,
            stamp_secs: 0.0,
            angle_min_rad: (-fov / 2.0 + 0.5 * p.beam_step_rad) as f32,
            angle_increment_rad: p.beam_step_rad as f32,
            time_increment_secs: (line_secs * p.beam_step_rad / TAU) as f32,
            range_min_m: model.min_range_m as f32,
            range_max_m: model.max_range_m as f32,
            echoes: Vec::new(),
        };
        let mut lines: Vec<LaserLine> = Vec::with_capacity(p.lines_per_scan);
        self.measure_scan(stamp, seq, |beam, _, measured| {
            let ring = usize::from(beam.ring);
            if lines.len() <= ring {
                let n = p.beams_per_line;
                lines.push(LaserLine {
                    seq: seq * p.lines_per_scan as u64 + ring as u64,
                    stamp_secs: stamp + ring as f64 * line_secs,
                    echoes: vec![Echo {
                        ranges: Vec::with_capacity(n),
                        intensities: Vec::with_capacity(n),
                    }],
                    ..template.clone()
                });
            }
            let Some(echo) = lines.last_mut().and_then(|l| l.echoes.first_mut()) else {
                return;
            };
            let (range, intensity) = match measured {
                Measured::Return { range, intensity } => (range as f32, intensity),
                Measured::NoReturn => (f32::INFINITY, 0.0),
                Measured::TooClose => (f32::NEG_INFINITY, 0.0),
            };
            echo.ranges.push(range);
            echo.intensities.push(intensity);
        });
        Ok(lines)
    }

    /// The rotator's readings in `[from, to)` (s): the true angle of the unit at each reading's
    /// time, wrapped into [−π, π) as an encoder reports it, without a velocity.
    pub fn rotator_readings(
        &self,
        from: f64,
        to: f64,
        options: &RotatorOptions,
    ) -> Result<Vec<RotatorAngle>, SimError> {
        let p = rotating(self.scanner())?;
        if !(options.rate_hz > 0.0 && options.jitter_secs >= 0.0) {
            return Err(SimError::InvalidOption {
                option: "rotator",
                reason: "the rate must be > 0 and the jitter >= 0".into(),
            });
        }
        let period = 1.0 / options.rate_hz;
        let first = (from * options.rate_hz).floor().max(0.0) as u64;
        let last = (to * options.rate_hz).ceil().max(0.0) as u64;
        let mut out = Vec::new();
        for k in first..=last {
            let mut rng = ChaCha8Rng::seed_from_u64(self.seed() ^ 0x5EED_A9_61E);
            rng.set_stream(k);
            let delay = options.jitter_secs * rng.random::<f64>();
            let t = k as f64 * period + delay.min(0.999 * period);
            let lost = options.outages.iter().any(|&(a, b)| t >= a && t < b);
            if t < from || t >= to || lost {
                continue;
            }
            let angle = TAU * p.rotation_hz * t;
            out.push(RotatorAngle {
                stamp_secs: t,
                angle_rad: (angle + PI).rem_euclid(TAU) - PI,
                velocity_rad_s: None,
            });
        }
        Ok(out)
    }

    /// What the sensor publishes during scan `seq` (starting at `stamp`): its lines, each at
    /// its last beam's time, and the readings in `[stamp, stamp + scan period)`, merged in
    /// time order, each with its publication time (s).
    pub fn laser_inputs(
        &self,
        stamp: f64,
        seq: u64,
        rotator: &RotatorOptions,
    ) -> Result<Vec<(f64, LaserInput)>, SimError> {
        let period = self.scanner().scan_period_secs();
        let mut inputs: Vec<(f64, LaserInput)> = self
            .lines_at(stamp, seq)?
            .into_iter()
            .map(|line| (line.end_secs(), LaserInput::Line(line)))
            .collect();
        let readings = self.rotator_readings(stamp, stamp + period, rotator)?;
        inputs.extend(
            readings
                .into_iter()
                .map(|a| (a.stamp_secs, LaserInput::Angle(a))),
        );
        inputs.sort_by(|a, b| a.0.total_cmp(&b.0));
        Ok(inputs)
    }
}
