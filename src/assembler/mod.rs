//! The scan assembler of a rotating 2D laser (transport-free): 2D lines and the rotator's angle
//! in, one 3D scan per half (or full) rotation out, as the seed's `mrs_laser_map` assembles them.
//!
//! - every beam takes the rotator's angle at its own time, interpolated between readings;
//!   readings further apart than `max_angle_gap_secs` are a gap: the line is dropped and the gap
//!   reported ([`AssemblyError::AngleGap`]), never guessed over; a little past the newest
//!   reading the angle is extrapolated at its rate (counted);
//! - the calibration chain `base ← rotator(angle) ← laser` turns a range into a point of the
//!   base frame ([`AssemblerConfig`]);
//! - a line belongs to the half rotation its middle beam falls in (its angle's multiple of π, or
//!   of 2π with [`Closing::FullRotation`]); the scan is closed when a line of the next one is
//!   assembled (or at [`Assembler::finish`]);
//! - every point keeps its own time, its line (`ring`: the line's place in the scan, lost lines
//!   leave holes) and its beam index (`beam`); beams without a return are kept as clearing rays;
//! - echoes: first, last or all of them as points ([`EchoSelection`]).
//!
//! Lines wait for the readings that cover them (readings may arrive after the line), at most
//! `max_angle_wait_secs` of sensor time. Bad input (non-finite or inconsistent lines, time going
//! backwards, implausible jumps) is refused with an [`AssemblyError`] and counted; a NaN or
//! negative range drops its beam, counted.

mod angles;
mod chain;
mod config;
mod filters;
mod line;

use std::collections::VecDeque;
use std::f64::consts::{PI, TAU};

use glam::Vec3A;
use nalgebra::Vector3;

pub use config::{AssemblerConfig, Closing, EchoSelection, Mount};
pub use filters::{BodyPart, ShadowFilter};
pub use line::{Echo, InputError, LaserInput, LaserLine, RotatorAngle};

use angles::{AngleTrack, Lookup};
use chain::Chain;

use crate::config::ConfigError;
use crate::scan::{NoReturn, Scan, ScanPoint};

/// Lines waiting for their readings at most; beyond, the oldest is assembled as it can be.
const MAX_PENDING_LINES: usize = 256;
/// Problems kept for [`Assembler::take_issues`] at most (the oldest go; all are counted).
const MAX_ISSUES: usize = 64;

/// Why a line or reading was refused, or a line dropped while it was assembled.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum AssemblyError {
    /// The line or reading is malformed.
    #[error(transparent)]
    Input(#[from] InputError),
    /// A line not later than the previous one.
    #[error(
        "line {seq} at {stamp_secs:.6} s is not after the previous line ({previous_secs:.6} s)"
    )]
    LineOutOfOrder {
        /// Its sequence number.
        seq: u64,
        /// Its stamp (s).
        stamp_secs: f64,
        /// The previous line's stamp (s).
        previous_secs: f64,
    },
    /// A reading not later than the previous one.
    #[error(
        "rotator reading at {stamp_secs:.6} s is not after the previous one ({previous_secs:.6} s)"
    )]
    AngleOutOfOrder {
        /// Its stamp (s).
        stamp_secs: f64,
        /// The previous reading's stamp (s).
        previous_secs: f64,
    },
    /// A line or reading far after the previous one, not (yet) confirmed by the next.
    #[error(
        "{what} at {stamp_secs:.3} s is {:.3} s after the previous one (window {window_secs} s)",
        stamp_secs - previous_secs
    )]
    ImplausibleStamp {
        /// `line` or `rotator reading`.
        what: &'static str,
        /// Its stamp (s).
        stamp_secs: f64,
        /// The previous one's stamp (s).
        previous_secs: f64,
        /// The window (s).
        window_secs: f64,
    },
    /// Lines fell into a gap of the angle stream and were dropped.
    #[error("no rotator angle between {from_secs:.3} s and {to_secs:.3} s: line {seq} dropped")]
    AngleGap {
        /// The first line dropped in it.
        seq: u64,
        /// The reading before the gap (s).
        from_secs: f64,
        /// The reading after it (s).
        to_secs: f64,
    },
    /// The angle stream stopped: lines after its last reading were dropped.
    #[error(
        "the rotator angle stopped at {last_secs:.3} s: line {seq} at {line_secs:.3} s dropped"
    )]
    AngleStopped {
        /// The first line dropped.
        seq: u64,
        /// The newest reading (s).
        last_secs: f64,
        /// That line's stamp (s).
        line_secs: f64,
    },
}

/// What the assembler counted since it was made.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct AssemblerStats {
    /// Lines given to [`Assembler::push_line`].
    pub lines_received: u64,
    /// Lines that became part of a scan.
    pub lines_assembled: u64,
    /// Lines dropped for any reason (the counters below).
    pub lines_dropped: u64,
    /// Lines refused as malformed.
    pub lines_malformed: u64,
    /// Lines refused because time went backwards or jumped.
    pub lines_out_of_order: u64,
    /// Lines dropped in a gap (or after the end) of the angle stream.
    pub lines_in_gap: u64,
    /// Lines dropped because they came before the first reading.
    pub lines_before_angle: u64,
    /// Lines that took an extrapolated angle for some beams.
    pub lines_extrapolated: u64,
    /// Beams dropped for a NaN or negative range.
    pub beams_invalid: u64,
    /// Returns dropped by the self filter.
    pub returns_self_filtered: u64,
    /// Returns dropped by the shadow filter.
    pub returns_shadow_filtered: u64,
    /// Readings given to [`Assembler::push_angle`].
    pub angles_received: u64,
    /// Readings refused (malformed, backwards, implausible).
    pub angles_dropped: u64,
    /// Distinct gaps and stops of the angle stream that cost lines.
    pub angle_gaps: u64,
    /// Scans closed.
    pub scans: u64,
}

/// The scan being filled.
#[derive(Debug)]
struct OpenScan {
    /// Half (or full) rotation number.
    index: i64,
    scan: Scan,
    last_seq: u64,
    ring: u16,
}

/// Independent rotation chains of a [`TurnSegment`].
const LANES: usize = 4;

/// Beams of a line between two rotator readings, up to `end` (exclusive): the rotator turns by
/// a constant step from beam to beam, so its (cos, sin) is rotated incrementally instead of
/// calling sin_cos per beam. Four interleaved rotations by four steps each: independent
/// chains, so that the multiplications of neighbouring beams overlap instead of waiting on
/// each other.
#[derive(Clone, Copy, Debug)]
struct TurnSegment {
    end: usize,
    /// (cos, sin) of the next beam of each chain.
    lanes: [(f64, f64); LANES],
    /// (cos, sin) of `LANES` steps.
    step: (f64, f64),
}

/// Lines and readings in, scans out; see the module documentation.
#[derive(Debug)]
pub struct Assembler {
    config: AssemblerConfig,
    chain: Chain,
    angles: AngleTrack,
    pending: VecDeque<LaserLine>,
    open: Option<OpenScan>,
    closed: VecDeque<Scan>,
    issues: VecDeque<AssemblyError>,
    stats: AssemblerStats,
    next_scan_seq: u64,
    last_line_secs: Option<f64>,
    line_refused_ahead: Option<f64>,
    angle_refused_ahead: Option<f64>,
    /// The reading time of the last gap or stop reported (one report per gap).
    reported_gap_secs: Option<f64>,
    /// The rotator's turn over the line being assembled.
    segments: Vec<TurnSegment>,
    /// Per echo, the beams the shadow filter drops (reused between lines).
    shadowed: Vec<Vec<bool>>,
    /// Points and clearing rays of the last closed scan: the next one reserves as many.
    last_scan_sizes: (usize, usize),
}

impl Assembler {
    /// An assembler of `config` (validated).
    pub fn new(config: AssemblerConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        Ok(Self {
            chain: Chain::new(
                &config.base_from_rotator.pose(),
                &config.rotator_from_laser.pose(),
            ),
            angles: AngleTrack::new(config.max_angle_gap_secs, config.max_extrapolation_secs),
            config,
            pending: VecDeque::new(),
            open: None,
            closed: VecDeque::new(),
            issues: VecDeque::new(),
            stats: AssemblerStats::default(),
            next_scan_seq: 0,
            last_line_secs: None,
            line_refused_ahead: None,
            angle_refused_ahead: None,
            reported_gap_secs: None,
            segments: Vec::new(),
            shadowed: Vec::new(),
            last_scan_sizes: (0, 0),
        })
    }

    /// The counters.
    pub fn stats(&self) -> &AssemblerStats {
        &self.stats
    }

    /// The configuration.
    pub fn config(&self) -> &AssemblerConfig {
        &self.config
    }

    /// Takes a reading of the rotator; refused (and counted) when malformed, not after the
    /// previous one, or implausibly far after it.
    pub fn push_angle(&mut self, sample: RotatorAngle) -> Result<(), AssemblyError> {
        self.stats.angles_received += 1;
        let result = self.accept_angle(&sample);
        if result.is_err() {
            self.stats.angles_dropped += 1;
        } else {
            self.angles.push(&sample);
            self.drain(false);
        }
        result
    }

    fn accept_angle(&mut self, sample: &RotatorAngle) -> Result<(), AssemblyError> {
        sample.check()?;
        let Some(previous_secs) = self.angles.newest_secs() else {
            return Ok(());
        };
        let stamp_secs = sample.stamp_secs;
        if stamp_secs <= previous_secs {
            return Err(AssemblyError::AngleOutOfOrder {
                stamp_secs,
                previous_secs,
            });
        }
        plausible(
            "rotator reading",
            stamp_secs,
            previous_secs,
            self.config.stamp_window_secs,
            &mut self.angle_refused_ahead,
        )
    }

    /// Takes a line; refused (and counted) when malformed, not after the previous line, or
    /// implausibly far after it. It is assembled once the readings cover it.
    pub fn push_line(&mut self, line: LaserLine) -> Result<(), AssemblyError> {
        self.stats.lines_received += 1;
        if let Err(e) = self.accept_line(&line) {
            self.stats.lines_dropped += 1;
            match e {
                AssemblyError::Input(_) => self.stats.lines_malformed += 1,
                _ => self.stats.lines_out_of_order += 1,
            }
            return Err(e);
        }
        self.last_line_secs = Some(line.stamp_secs);
        self.pending.push_back(line);
        self.drain(false);
        Ok(())
    }

    fn accept_line(&mut self, line: &LaserLine) -> Result<(), AssemblyError> {
        line.check(self.config.max_beams_per_line, self.config.max_echoes)?;
        let Some(previous_secs) = self.last_line_secs else {
            return Ok(());
        };
        if line.stamp_secs <= previous_secs {
            return Err(AssemblyError::LineOutOfOrder {
                seq: line.seq,
                stamp_secs: line.stamp_secs,
                previous_secs,
            });
        }
        plausible(
            "line",
            line.stamp_secs,
            previous_secs,
            self.config.stamp_window_secs,
            &mut self.line_refused_ahead,
        )
    }

    /// Takes a line or a reading ([`Self::push_line`], [`Self::push_angle`]).
    pub fn push(&mut self, input: LaserInput) -> Result<(), AssemblyError> {
        match input {
            LaserInput::Line(line) => self.push_line(line),
            LaserInput::Angle(angle) => self.push_angle(angle),
        }
    }

    /// The next closed scan, oldest first.
    pub fn pop_scan(&mut self) -> Option<Scan> {
        self.closed.pop_front()
    }

    /// The problems found while assembling (gaps and stops of the angle stream), oldest first.
    pub fn take_issues(&mut self) -> Vec<AssemblyError> {
        self.issues.drain(..).collect()
    }

    /// The end of the input: assembles every waiting line as the readings allow and closes the
    /// open scan.
    pub fn finish(&mut self) {
        self.drain(true);
        self.close();
    }

    /// Assembles the waiting lines that the readings cover, that waited long enough, or all of
    /// them when `all`.
    fn drain(&mut self, all: bool) {
        while let Some(line) = self.pending.front() {
            let end = line.end_secs();
            let covered = self.angles.newest_secs().is_some_and(|t| t >= end);
            let newest_line = self.last_line_secs.unwrap_or(end);
            let waited_out = newest_line - end > self.config.max_angle_wait_secs;
            let overfull = self.pending.len() > MAX_PENDING_LINES;
            if !(all || covered || waited_out || overfull) {
                break;
            }
            if let Some(line) = self.pending.pop_front() {
                self.assemble(&line);
            }
        }
    }

    fn assemble(&mut self, line: &LaserLine) {
        let n = line.beams();
        let middle = match self.angles.at(line.beam_secs(n / 2)) {
            Lookup::Interpolated { angle_rad, .. } | Lookup::Extrapolated { angle_rad, .. } => {
                angle_rad
            }
            other => return self.drop_line(line, other),
        };
        match self.plan_turns(line) {
            Ok(extrapolated) => self.stats.lines_extrapolated += u64::from(extrapolated),
            Err(lookup) => return self.drop_line(line, lookup),
        }
        let period = match self.config.closing {
            Closing::HalfRotation => PI,
            Closing::FullRotation => TAU,
        };
        let index = (middle / period).floor() as i64;
        let too_long = self
            .open
            .as_ref()
            .is_some_and(|o| line.stamp_secs - o.scan.stamp_secs > self.config.max_scan_secs);
        if self.open.as_ref().is_some_and(|o| o.index != index) || too_long {
            self.close();
        }
        self.add_points(line, index);
        self.stats.lines_assembled += 1;
        self.angles.prune_before(line.stamp_secs);
    }

    /// The rotator's turn over `line` into `self.segments`; `Ok(true)` when some beams were
    /// extrapolated, the failed lookup when some beam has no angle.
    fn plan_turns(&mut self, line: &LaserLine) -> Result<bool, Lookup> {
        let n = line.beams();
        let dt = f64::from(line.time_increment_secs);
        self.segments.clear();
        let mut extrapolated = false;
        let mut j = 0;
        while j < n {
            let t = line.beam_secs(j);
            let (angle, rate) = match self.angles.at(t) {
                Lookup::Interpolated {
                    angle_rad,
                    rate_rad_s,
                } => (angle_rad, rate_rad_s),
                Lookup::Extrapolated {
                    angle_rad,
                    rate_rad_s,
                } => {
                    extrapolated = true;
                    (angle_rad, rate_rad_s)
                }
                other => return Err(other),
            };
            let until = match self.angles.next_after(t) {
                // Past the newest reading: continue only as far as extrapolation may go.
                f64::INFINITY => {
                    self.angles.newest_secs().unwrap_or(t) + self.config.max_extrapolation_secs
                }
                next => next,
            };
            // The beams before `until`: counted once, not tested beam by beam (the estimate
            // from the division is corrected to the exact `beam_secs(end) >= until`).
            let mut end = if dt > 0.0 {
                (((until - line.stamp_secs) / dt).ceil().clamp(0.0, n as f64) as usize).max(j + 1)
            } else {
                n
            };
            while end > j + 1 && line.beam_secs(end - 1) >= until {
                end -= 1;
            }
            while end < n && line.beam_secs(end) < until {
                end += 1;
            }
            let step = rate * dt;
            let (s_step, c_step) = (LANES as f64 * step).sin_cos();
            self.segments.push(TurnSegment {
                end,
                lanes: [0.0, 1.0, 2.0, 3.0].map(|k: f64| {
                    let (s, c) = (angle + k * step).sin_cos();
                    (c, s)
                }),
                step: (c_step, s_step),
            });
            j = end;
        }
        let newest = self.angles.newest_secs().unwrap_or(f64::INFINITY);
        Ok(extrapolated || line.end_secs() > newest)
    }

    fn drop_line(&mut self, line: &LaserLine, lookup: Lookup) {
        self.stats.lines_dropped += 1;
        let issue = match lookup {
            Lookup::Gap { from_secs, to_secs } => {
                self.stats.lines_in_gap += 1;
                (self.reported_gap_secs != Some(from_secs)).then(|| {
                    self.reported_gap_secs = Some(from_secs);
                    AssemblyError::AngleGap {
                        seq: line.seq,
                        from_secs,
                        to_secs,
                    }
                })
            }
            Lookup::Stopped { last_secs } => {
                self.stats.lines_in_gap += 1;
                (self.reported_gap_secs != Some(last_secs)).then(|| {
                    self.reported_gap_secs = Some(last_secs);
                    AssemblyError::AngleStopped {
                        seq: line.seq,
                        last_secs,
                        line_secs: line.stamp_secs,
                    }
                })
            }
            Lookup::Before | Lookup::Interpolated { .. } | Lookup::Extrapolated { .. } => {
                self.stats.lines_before_angle += 1;
                None
            }
        };
        if let Some(issue) = issue {
            self.stats.angle_gaps += 1;
            tracing::warn!("{issue}");
            if self.issues.len() == MAX_ISSUES {
                self.issues.pop_front();
            }
            self.issues.push_back(issue);
        }
    }

    /// Appends the points and clearing rays of `line` (its turns in `self.turns`) to the open
    /// scan of rotation `index`, opening it if needed.
    fn add_points(&mut self, line: &LaserLine, index: i64) {
        // A quarter more than the last scan: a scan a little larger than the last would
        // otherwise grow (double, copy, and touch fresh pages) once near its end.
        let (points, no_returns) = self.last_scan_sizes;
        let (points, no_returns) = (points + points / 4, no_returns + no_returns / 4);
        let open = self.open.get_or_insert_with(|| OpenScan {
            index,
            scan: Scan {
                seq: self.next_scan_seq,
                stamp_secs: line.stamp_secs,
                points: Vec::with_capacity(points),
                no_returns: Vec::with_capacity(no_returns),
            },
            last_seq: line.seq,
            ring: 0,
        });
        if open.scan.points.is_empty() && open.scan.no_returns.is_empty() {
            open.last_seq = line.seq;
        } else {
            let step = line
                .seq
                .saturating_sub(open.last_seq)
                .clamp(1, u64::from(u16::MAX));
            open.ring = open.ring.saturating_add(step as u16);
            open.last_seq = line.seq;
        }
        let selection = self.config.echoes;
        let line_offset = line.stamp_secs - open.scan.stamp_secs;
        let dt = f64::from(line.time_increment_secs);
        let (min, max) = (line.range_min_m, line.range_max_m);
        let increment = f64::from(line.angle_increment_rad);
        self.shadowed.resize_with(line.echoes.len(), Vec::new);
        for (echo, marks) in line.echoes.iter().zip(&mut self.shadowed) {
            self.config
                .shadow_filter
                .mark(&echo.ranges, (min, max), increment, marks);
        }
        self.chain.cache_directions(line);
        let (chain, stats, body) = (&self.chain, &mut self.stats, &self.config.self_filter);
        let ring = open.ring;
        let scan = &mut open.scan;
        // Room for every beam's points up front: the pushes below never grow the vector.
        let per_beam = match selection {
            EchoSelection::All => line.echoes.len(),
            EchoSelection::First | EchoSelection::Last => 1,
        };
        scan.points.reserve(line.beams() * per_beam);
        let (segments, shadowed, directions) = (&self.segments, &self.shadowed, chain.directions());
        let mut time_secs = line_offset - dt;
        let mut beam = |j: usize, turn: (f32, f32)| {
            let Some(direction) = directions.get(j) else {
                return;
            };
            // Beam `j`'s time since the scan's stamp, accumulated (`j as f64 * dt` per beam
            // costs a conversion; the sum drifts by ulps over a line).
            time_secs += dt;
            let time_offset_secs = time_secs as f32;
            let (w, o) = chain.beam(direction, turn);
            let mut push = |position: Vec3A, intensity: f32| {
                scan.points.push(ScanPoint {
                    position: Vector3::new(position.x, position.y, position.z),
                    time_offset_secs,
                    intensity,
                    ring,
                    beam: j as u16,
                });
            };
            let mut returned = false;
            let mut clear = false;
            let mut last: Option<(Vec3A, f32)> = None;
            for (echo, shadowed) in line.echoes.iter().zip(shadowed) {
                let r = echo.ranges[j];
                // In range: finite, `min <= r <= max` (false for NaN).
                if !(r >= min && r <= max) {
                    if r > max {
                        clear = true;
                    } else if r.is_nan() || (r.is_finite() && r < 0.0) {
                        stats.beams_invalid += 1;
                    }
                    continue;
                }
                if shadowed[j] {
                    stats.returns_shadow_filtered += 1;
                    continue;
                }
                let position = w * r + o;
                let in_body = |part: &BodyPart| {
                    part.contains(&Vector3::new(position.x, position.y, position.z).cast())
                };
                if !body.is_empty() && body.iter().any(in_body) {
                    stats.returns_self_filtered += 1;
                    continue;
                }
                let intensity = echo.intensities.get(j).copied().unwrap_or(0.0);
                if selection == EchoSelection::Last {
                    last = Some((position, intensity));
                    continue;
                }
                push(position, intensity);
                returned = true;
                if selection == EchoSelection::First {
                    break;
                }
            }
            if let Some((position, intensity)) = last {
                push(position, intensity);
                returned = true;
            }
            if clear && !returned {
                scan.no_returns.push(NoReturn {
                    direction: Vector3::new(w.x, w.y, w.z),
                    time_offset_secs,
                });
            }
        };
        let mut j = 0;
        for segment in segments {
            let mut lanes = segment.lanes;
            let (c_step, s_step) = segment.step;
            let mut lane = 0;
            while j < segment.end {
                let (c, s) = lanes[lane];
                lanes[lane] = (c * c_step - s * s_step, s * c_step + c * s_step);
                lane = (lane + 1) % LANES;
                beam(j, (c as f32, s as f32));
                j += 1;
            }
        }
    }

    /// Closes the open scan (if any) into the output.
    fn close(&mut self) {
        if let Some(mut open) = self.open.take() {
            open.scan.rebase_on_first_return();
            self.last_scan_sizes = (open.scan.points.len(), open.scan.no_returns.len());
            self.closed.push_back(open.scan);
            self.next_scan_seq += 1;
            self.stats.scans += 1;
        }
    }
}

/// The stamp window: a stamp more than `window` after `previous` is refused, unless an earlier
/// refused stamp lies before it (then the clock did jump, and it is taken).
fn plausible(
    what: &'static str,
    stamp_secs: f64,
    previous_secs: f64,
    window_secs: f64,
    refused_ahead: &mut Option<f64>,
) -> Result<(), AssemblyError> {
    if stamp_secs - previous_secs <= window_secs || refused_ahead.is_some_and(|r| stamp_secs > r) {
        *refused_ahead = None;
        return Ok(());
    }
    *refused_ahead = Some(stamp_secs);
    Err(AssemblyError::ImplausibleStamp {
        what,
        stamp_secs,
        previous_secs,
        window_secs,
    })
}
