//! The raw input of a rotating 2D laser as the assembler takes it: scan lines with their echoes
//! and the rotator's angle readings (domain types; the wire forms convert into them at the edge).

/// The returns of one echo across a line: `ranges[j]` belongs to beam `j`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Echo {
    /// Range per beam (m): +∞ no return, −∞ or below the line's `range_min_m` too close, above
    /// `range_max_m` out of range, NaN or negative invalid.
    pub ranges: Vec<f32>,
    /// Intensity per beam (as many as `ranges`, or none: all 0).
    pub intensities: Vec<f32>,
}

/// One line (one mirror sweep) of a 2D laser: beam `j` points at
/// `angle_min_rad + j · angle_increment_rad` in the laser's x-y plane and is measured at
/// `stamp_secs + j · time_increment_secs`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LaserLine {
    /// Sequence number from the driver (monotonic; gaps are lost lines).
    pub seq: u64,
    /// Time of beam 0 (s).
    pub stamp_secs: f64,
    /// Angle of beam 0 in the laser plane (rad).
    pub angle_min_rad: f32,
    /// Angle between neighbouring beams (rad).
    pub angle_increment_rad: f32,
    /// Time between neighbouring beams (s).
    pub time_increment_secs: f32,
    /// Returns closer than this are dropped (m).
    pub range_min_m: f32,
    /// Returns farther than this are clearing rays (m).
    pub range_max_m: f32,
    /// The echoes (first = nearest), each with one range per beam.
    pub echoes: Vec<Echo>,
}

/// One reading of the rotator's angle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RotatorAngle {
    /// Time of the reading (s, the lines' clock).
    pub stamp_secs: f64,
    /// Angle about the rotator's axis (rad, any multiple of 2π).
    pub angle_rad: f64,
    /// Angular velocity (rad/s) when the actuator reports it.
    pub velocity_rad_s: Option<f64>,
}

/// One input of the assembler, in the order it arrived.
#[derive(Clone, Debug, PartialEq)]
pub enum LaserInput {
    /// A line.
    Line(LaserLine),
    /// A rotator reading.
    Angle(RotatorAngle),
}

/// Why a line or an angle reading was refused as it arrived.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum InputError {
    /// A number that must be finite is not.
    #[error("line {seq}: `{field}` is not finite")]
    NonFinite {
        /// The line's sequence number (0 for an angle reading).
        seq: u64,
        /// The field.
        field: &'static str,
    },
    /// A value outside its allowed range.
    #[error("line {seq}: `{field}` {reason}")]
    OutOfRange {
        /// The line's sequence number.
        seq: u64,
        /// The field.
        field: &'static str,
        /// What is allowed.
        reason: String,
    },
    /// Arrays whose lengths do not fit together.
    #[error("line {seq}: {what}")]
    Length {
        /// The line's sequence number.
        seq: u64,
        /// Which arrays and their lengths.
        what: String,
    },
}

impl LaserLine {
    /// Beams per echo (0 without echoes).
    pub fn beams(&self) -> usize {
        self.echoes.first().map_or(0, |e| e.ranges.len())
    }

    /// Time of the last beam (s).
    pub fn end_secs(&self) -> f64 {
        self.beam_secs(self.beams().saturating_sub(1))
    }

    /// Time of beam `j` (s).
    pub fn beam_secs(&self, j: usize) -> f64 {
        self.stamp_secs + j as f64 * f64::from(self.time_increment_secs)
    }

    /// Checks the line's own consistency: finite header, a non-zero angle step, a time step
    /// `>= 0`, `0 <= range_min < range_max`, 1..=`max_echoes` echoes of the same 1..=`max_beams`
    /// beams, intensities empty or one per beam. Single ranges are judged per beam later (a NaN
    /// range drops its beam, not the line).
    pub fn check(&self, max_beams: usize, max_echoes: usize) -> Result<(), InputError> {
        let seq = self.seq;
        let finite = |field, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(InputError::NonFinite { seq, field })
            }
        };
        finite("stamp_secs", self.stamp_secs)?;
        finite("angle_min", f64::from(self.angle_min_rad))?;
        finite("angle_increment", f64::from(self.angle_increment_rad))?;
        finite("time_increment", f64::from(self.time_increment_secs))?;
        finite("range_min", f64::from(self.range_min_m))?;
        finite("range_max", f64::from(self.range_max_m))?;
        let range = |field, reason: &str| InputError::OutOfRange {
            seq,
            field,
            reason: reason.to_owned(),
        };
        if self.angle_increment_rad == 0.0 {
            return Err(range("angle_increment", "must not be 0"));
        }
        if self.time_increment_secs < 0.0 {
            return Err(range("time_increment", "must be >= 0"));
        }
        if !(self.range_min_m >= 0.0 && self.range_min_m < self.range_max_m) {
            return Err(range("range_min", "must be >= 0 and below range_max"));
        }
        self.check_lengths(max_beams, max_echoes)
    }

    fn check_lengths(&self, max_beams: usize, max_echoes: usize) -> Result<(), InputError> {
        let seq = self.seq;
        let length = |what: String| Err(InputError::Length { seq, what });
        if self.echoes.is_empty() || self.echoes.len() > max_echoes {
            return length(format!(
                "{} echoes, expected 1..={max_echoes}",
                self.echoes.len()
            ));
        }
        let n = self.beams();
        if n == 0 || n > max_beams {
            return length(format!("{n} beams, expected 1..={max_beams}"));
        }
        for (e, echo) in self.echoes.iter().enumerate() {
            if echo.ranges.len() != n {
                return length(format!(
                    "echo {e} has {} ranges, echo 0 has {n}",
                    echo.ranges.len()
                ));
            }
            if !echo.intensities.is_empty() && echo.intensities.len() != n {
                return length(format!(
                    "echo {e} has {} intensities for {n} ranges (expected {n} or 0)",
                    echo.intensities.len()
                ));
            }
        }
        Ok(())
    }
}

impl RotatorAngle {
    /// Checks that the stamp, the angle and the velocity (when given) are finite.
    pub fn check(&self) -> Result<(), InputError> {
        let fields = [
            ("stamp_secs", self.stamp_secs),
            ("angle", self.angle_rad),
            ("velocity", self.velocity_rad_s.unwrap_or(0.0)),
        ];
        match fields.iter().find(|(_, v)| !v.is_finite()) {
            Some(&(field, _)) => Err(InputError::NonFinite { seq: 0, field }),
            None => Ok(()),
        }
    }
}
