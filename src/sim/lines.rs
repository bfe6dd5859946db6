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

/// How the raw output of the rotating laser is produced.
#[derive(Clone, Debug, PartialEq)]
pub struct LaserOptions {
    /// Rotator readings per second (100).
    pub angle_rate_hz: f64,
    /// Each reading is taken up to this late after its slot (s, uniform in `[0, jitter)`, as a
    /// control loop's scheduling delays it; the stamp is the true time of the reading).
    pub angle_jitter_secs: f64,
    /// Intervals `[from, to)` (s) without readings: a lost stretch of the angle stream.
    pub angle_outages: Vec<(f64, f64)>,
    /// A second echo where the beam's footprint grazes an edge (a thin pole, a cable, a
    /// branch) and its rest hits a surface more than 10 cm behind: the first echo is what the
    /// 3D scan has, the second the surface behind (+∞ where there is none).
    pub second_echoes: bool,
}

impl Default for LaserOptions {
    /// Readings at 100 Hz with 1 ms of jitter, no outage, second echoes.
    fn default() -> Self {
        Self {
            angle_rate_hz: 100.0,
            angle_jitter_secs: 0.001,
            angle_outages: Vec::new(),
            second_echoes: true,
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
    /// beams with the same noise, as ranges (+∞ without a return, −∞ too close), and with
    /// `options.second_echoes` a second echo per beam. Line `i` has
    /// sequence number `seq · lines_per_scan + i`.
    pub fn lines_at(
        &self,
        stamp: f64,
        seq: u64,
        options: &LaserOptions,
    ) -> Result<Vec<LaserLine>, SimError> {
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
        let echoes = 1 + usize::from(options.second_echoes);
        self.measure_scan(stamp, seq, |beam, in_sensor, pose, measured| {
            let ring = usize::from(beam.ring);
            if lines.len() <= ring {
                let n = p.beams_per_line;
                let echo = Echo {
                    ranges: Vec::with_capacity(n),
                    intensities: Vec::with_capacity(n),
                };
                lines.push(LaserLine {
                    seq: seq * p.lines_per_scan as u64 + ring as u64,
                    stamp_secs: stamp + ring as f64 * line_secs,
                    echoes: vec![echo; echoes],
                    ..template.clone()
                });
            }
            let Some(line) = lines.last_mut() else {
                return;
            };
            let (range, intensity) = match measured {
                Measured::Return { range, intensity } => (range as f32, intensity),
                Measured::NoReturn => (f32::INFINITY, 0.0),
                Measured::TooClose => (f32::NEG_INFINITY, 0.0),
            };
            line.echoes[0].ranges.push(range);
            line.echoes[0].intensities.push(intensity);
            if let Some(second) = line.echoes.get_mut(1) {
                let behind = match measured {
                    Measured::Return { range, .. } => {
                        let time = stamp + beam.time_offset_secs;
                        self.echo_behind(pose, in_sensor, range, time)
                    }
                    _ => None,
                };
                second
                    .ranges
                    .push(behind.map_or(f32::INFINITY, |r| r as f32));
                second
                    .intensities
                    .push(if behind.is_some() { intensity } else { 0.0 });
            }
        });
        Ok(lines)
    }

    /// The rotator's readings in `[from, to)` (s): the true angle of the unit at each reading's
    /// time, wrapped into [−π, π) as an encoder reports it, without a velocity.
    pub fn rotator_readings(
        &self,
        from: f64,
        to: f64,
        options: &LaserOptions,
    ) -> Result<Vec<RotatorAngle>, SimError> {
        let p = rotating(self.scanner())?;
        if !(options.angle_rate_hz > 0.0 && options.angle_jitter_secs >= 0.0) {
            return Err(SimError::InvalidOption {
                option: "rotator",
                reason: "the rate must be > 0 and the jitter >= 0".into(),
            });
        }
        let period = 1.0 / options.angle_rate_hz;
        let first = (from * options.angle_rate_hz).floor() as i64;
        let last = (to * options.angle_rate_hz).ceil() as i64;
        let mut out = Vec::new();
        for k in first..=last {
            let mut rng = ChaCha8Rng::seed_from_u64(self.seed() ^ 0x0005_EEDA_961E);
            rng.set_stream(k as u64);
            let delay = options.angle_jitter_secs * rng.random::<f64>();
            let t = k as f64 * period + delay.min(0.999 * period);
            let lost = options.angle_outages.iter().any(|&(a, b)| t >= a && t < b);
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
    /// its last beam's time, and the readings in `[stamp, stamp + scan period)` shifted one
    /// reading period earlier (so that the first line of a stream has a reading before it),
    /// merged in time order, each with its publication time (s).
    pub fn laser_inputs(
        &self,
        stamp: f64,
        seq: u64,
        laser: &LaserOptions,
    ) -> Result<Vec<(f64, LaserInput)>, SimError> {
        let period = self.scanner().scan_period_secs();
        let mut inputs: Vec<(f64, LaserInput)> = self
            .lines_at(stamp, seq, laser)?
            .into_iter()
            .map(|line| (line.end_secs(), LaserInput::Line(line)))
            .collect();
        let early = 1.0 / laser.angle_rate_hz;
        let readings = self.rotator_readings(stamp - early, stamp + period - early, laser)?;
        inputs.extend(
            readings
                .into_iter()
                .map(|a| (a.stamp_secs, LaserInput::Angle(a))),
        );
        inputs.sort_by(|a, b| a.0.total_cmp(&b.0));
        Ok(inputs)
    }

    /// The readings after the last scan of a stream whose next scan would start at `stamp`:
    /// those [`Self::laser_inputs`] would give that scan before its start, and as many after
    /// it, so that the last line is covered.
    pub fn laser_tail(
        &self,
        stamp: f64,
        laser: &LaserOptions,
    ) -> Result<Vec<(f64, LaserInput)>, SimError> {
        let early = 1.0 / laser.angle_rate_hz;
        let readings = self.rotator_readings(stamp - early, stamp + early, laser)?;
        Ok(readings
            .into_iter()
            .map(|a| (a.stamp_secs, LaserInput::Angle(a)))
            .collect())
    }
}
