//! The rotator's angle over time: readings unwrapped into one continuous angle, interpolated
//! linearly between neighbouring readings, extrapolated a little past the newest one, and a gap
//! (readings too far apart) reported instead of guessed over.

use std::collections::VecDeque;
use std::f64::consts::{PI, TAU};

use super::line::RotatorAngle;

/// Readings kept at most (40 s at 100 Hz): older ones go first.
const MAX_READINGS: usize = 4096;

/// One reading, its angle unwrapped.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Reading {
    pub(super) stamp_secs: f64,
    pub(super) angle_rad: f64,
    pub(super) velocity_rad_s: Option<f64>,
}

/// The angle at a time, or why there is none.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Lookup {
    /// Between two readings at most `max_gap` apart: the angle and its rate (rad/s) there.
    Interpolated { angle_rad: f64, rate_rad_s: f64 },
    /// After the newest reading by at most `max_extrapolation`, continued at its rate.
    Extrapolated { angle_rad: f64, rate_rad_s: f64 },
    /// Between two readings too far apart (s).
    Gap { from_secs: f64, to_secs: f64 },
    /// Past the newest reading by more than `max_extrapolation` (s).
    Stopped { last_secs: f64 },
    /// Before the oldest reading kept (none yet, or pruned).
    Before,
}

/// The readings in time order, unwrapped.
#[derive(Clone, Debug)]
pub(super) struct AngleTrack {
    readings: VecDeque<Reading>,
    last_raw_rad: f64,
    max_gap_secs: f64,
    max_extrapolation_secs: f64,
}

/// `a` wrapped into [−π, π).
fn wrap_pi(a: f64) -> f64 {
    (a + PI).rem_euclid(TAU) - PI
}

impl AngleTrack {
    pub(super) fn new(max_gap_secs: f64, max_extrapolation_secs: f64) -> Self {
        Self {
            readings: VecDeque::new(),
            last_raw_rad: 0.0,
            max_gap_secs,
            max_extrapolation_secs,
        }
    }

    /// The newest reading's time.
    pub(super) fn newest_secs(&self) -> Option<f64> {
        self.readings.back().map(|r| r.stamp_secs)
    }

    /// Appends a reading later than the newest (the caller checks the order): its angle is the
    /// newest one's plus the step wrapped into [−π, π) (the rotator turns less than half a turn
    /// between readings).
    pub(super) fn push(&mut self, sample: &RotatorAngle) {
        let angle_rad = match self.readings.back() {
            Some(last) => last.angle_rad + wrap_pi(sample.angle_rad - self.last_raw_rad),
            None => sample.angle_rad,
        };
        self.last_raw_rad = sample.angle_rad;
        self.readings.push_back(Reading {
            stamp_secs: sample.stamp_secs,
            angle_rad,
            velocity_rad_s: sample.velocity_rad_s,
        });
        if self.readings.len() > MAX_READINGS {
            self.readings.pop_front();
        }
    }

    /// Forgets readings no longer needed for times at or after `secs` (one before it stays).
    pub(super) fn prune_before(&mut self, secs: f64) {
        while self.readings.len() > 2 && self.readings[1].stamp_secs <= secs {
            self.readings.pop_front();
        }
    }

    /// The time of the first reading after `secs` (+∞ past the newest).
    pub(super) fn next_after(&self, secs: f64) -> f64 {
        let after = self.readings.partition_point(|r| r.stamp_secs <= secs);
        self.readings
            .get(after)
            .map_or(f64::INFINITY, |r| r.stamp_secs)
    }

    /// The angle at `secs`.
    pub(super) fn at(&self, secs: f64) -> Lookup {
        let Some(last) = self.readings.back() else {
            return Lookup::Before;
        };
        if secs >= last.stamp_secs {
            return self.extrapolate(last, secs);
        }
        // The first reading after `secs`; readings are in time order.
        let after = self.readings.partition_point(|r| r.stamp_secs <= secs);
        if after == 0 {
            return Lookup::Before;
        }
        let (a, b) = (&self.readings[after - 1], &self.readings[after]);
        let span = b.stamp_secs - a.stamp_secs;
        if span > self.max_gap_secs {
            return Lookup::Gap {
                from_secs: a.stamp_secs,
                to_secs: b.stamp_secs,
            };
        }
        let rate_rad_s = (b.angle_rad - a.angle_rad) / span;
        Lookup::Interpolated {
            angle_rad: a.angle_rad + rate_rad_s * (secs - a.stamp_secs),
            rate_rad_s,
        }
    }

    fn extrapolate(&self, last: &Reading, secs: f64) -> Lookup {
        let ahead = secs - last.stamp_secs;
        if ahead == 0.0 {
            let rate_rad_s = self.rate_at_newest().unwrap_or(0.0);
            return Lookup::Interpolated {
                angle_rad: last.angle_rad,
                rate_rad_s,
            };
        }
        match self.rate_at_newest() {
            Some(rate_rad_s) if ahead <= self.max_extrapolation_secs => Lookup::Extrapolated {
                angle_rad: last.angle_rad + rate_rad_s * ahead,
                rate_rad_s,
            },
            _ => Lookup::Stopped {
                last_secs: last.stamp_secs,
            },
        }
    }

    /// The newest reading's velocity, else the slope of the last two readings when they are no
    /// gap apart.
    fn rate_at_newest(&self) -> Option<f64> {
        let n = self.readings.len();
        let last = self.readings.back()?;
        if let Some(v) = last.velocity_rad_s {
            return Some(v);
        }
        let before = self.readings.get(n.checked_sub(2)?)?;
        let span = last.stamp_secs - before.stamp_secs;
        (span > 0.0 && span <= self.max_gap_secs)
            .then(|| (last.angle_rad - before.angle_rad) / span)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reading(t: f64, a: f64) -> RotatorAngle {
        RotatorAngle {
            stamp_secs: t,
            angle_rad: a,
            velocity_rad_s: None,
        }
    }

    #[test]
    fn wrapped_readings_unwrap_into_one_continuous_angle() {
        let mut track = AngleTrack::new(0.025, 0.01);
        for k in 0..300 {
            let t = k as f64 * 0.01;
            track.push(&reading(t, wrap_pi(TAU * t)));
        }
        match track.at(2.345) {
            Lookup::Interpolated {
                angle_rad,
                rate_rad_s,
            } => {
                assert!((angle_rad - TAU * 2.345).abs() < 1e-9, "{angle_rad}");
                assert!((rate_rad_s - TAU).abs() < 1e-9);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_gap_is_reported_and_a_short_extrapolation_allowed() {
        let mut track = AngleTrack::new(0.025, 0.01);
        for t in [0.0, 0.01, 0.02, 0.06, 0.07] {
            track.push(&reading(t, t));
        }
        assert_eq!(
            track.at(0.03),
            Lookup::Gap {
                from_secs: 0.02,
                to_secs: 0.06
            }
        );
        assert!(matches!(track.at(0.075), Lookup::Extrapolated { .. }));
        assert_eq!(track.at(0.09), Lookup::Stopped { last_secs: 0.07 });
        assert_eq!(track.at(-0.01), Lookup::Before);
    }
}
