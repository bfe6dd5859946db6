//! The plausibility window for stamps: a scan or odometry stamp far from the previous stamp is
//! refused (typed, counted) instead of becoming the reference every later stamp is judged by.
//!
//! A scan is judged against the last accepted scan (the first scan against the odometry that
//! comes with it), an odometry sample against its scan's stamp. A real jump of the clock (a
//! sensor restart, a long dropout) is told from one bad stamp by the next scan: when it is
//! later still than the refused one, the jump is taken (one scan is lost to it).

use super::ProcessError;
use crate::scan::OdomSample;

/// A step between accepted scans this many times the previous step is still plausible (so a
/// sequence of sparse keyframes, once its step is known, is not refused every other frame).
const STEP_GROWTH: f64 = 1.5;

/// The window and the one refused-ahead stamp that a later scan may confirm.
#[derive(Clone, Debug, Default)]
pub(super) struct StampWindow {
    window_secs: Option<f64>,
    refused_ahead: Option<f64>,
}

/// What the window says about a scan stamp that is after the last accepted one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Verdict {
    /// Within the window.
    Plausible,
    /// Beyond it, but after the refused scan before it: the clock did jump.
    Jumped,
}

impl StampWindow {
    /// A window of `window_secs` (`None`: every finite, increasing stamp is plausible).
    pub(super) fn new(window_secs: Option<f64>) -> Self {
        Self {
            window_secs,
            refused_ahead: None,
        }
    }

    /// Judges the stamp of scan `seq`, after the last accepted `(stamp, step from the one
    /// before)` or, for the first scan, against its odometry.
    pub(super) fn scan(
        &mut self,
        seq: u64,
        stamp: f64,
        last: Option<(f64, Option<f64>)>,
        odom: &[OdomSample],
    ) -> Result<Verdict, ProcessError> {
        let Some(window) = self.window_secs else {
            return Ok(Verdict::Plausible);
        };
        let Some((previous, step)) = last else {
            return first_scan(seq, stamp, odom, window);
        };
        let allowed = step.map_or(window, |s| window.max(STEP_GROWTH * s));
        if stamp - previous <= allowed {
            self.refused_ahead = None;
            return Ok(Verdict::Plausible);
        }
        if self.refused_ahead.is_some_and(|r| stamp > r) {
            self.refused_ahead = None;
            return Ok(Verdict::Jumped);
        }
        self.refused_ahead = Some(stamp);
        Err(ProcessError::ImplausibleStamp {
            seq,
            stamp,
            previous,
            window_secs: allowed,
        })
    }

    /// `true` when an odometry sample stamped `sample` is plausible next to a scan at `reference`.
    pub(super) fn odometry(&self, reference: f64, sample: f64) -> bool {
        self.window_secs
            .is_none_or(|w| (sample - reference).abs() <= w)
    }
}

/// The first scan: plausible without odometry, or when one of its samples is within the window.
fn first_scan(
    seq: u64,
    stamp: f64,
    odom: &[OdomSample],
    window: f64,
) -> Result<Verdict, ProcessError> {
    let nearest = odom
        .iter()
        .map(|s| s.stamp_secs)
        .min_by(|a, b| (a - stamp).abs().total_cmp(&(b - stamp).abs()));
    match nearest {
        Some(previous) if (stamp - previous).abs() > window => {
            Err(ProcessError::ImplausibleStamp {
                seq,
                stamp,
                previous,
                window_secs: window,
            })
        }
        _ => Ok(Verdict::Plausible),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Pose;

    fn sample(t: f64) -> OdomSample {
        OdomSample {
            stamp_secs: t,
            odom_from_sensor: Pose::identity(),
        }
    }

    #[test]
    fn one_stamp_ahead_is_refused_and_a_second_confirms_a_jump() {
        let mut w = StampWindow::new(Some(2.0));
        let last = Some((10.0, Some(0.5)));
        assert_eq!(w.scan(1, 10.5, last, &[]), Ok(Verdict::Plausible));
        assert!(w.scan(2, 15.0, last, &[]).is_err());
        // The next real scan is within the window: the refused stamp is forgotten.
        assert_eq!(w.scan(3, 10.5, last, &[]), Ok(Verdict::Plausible));
        assert!(w.scan(4, 15.0, last, &[]).is_err());
        assert_eq!(w.scan(5, 15.5, last, &[]), Ok(Verdict::Jumped));
    }

    #[test]
    fn a_known_large_step_stays_plausible() {
        let mut w = StampWindow::new(Some(2.0));
        assert_eq!(
            w.scan(1, 13.0, Some((10.0, Some(3.0))), &[]),
            Ok(Verdict::Plausible)
        );
    }

    #[test]
    fn the_first_scan_is_judged_by_its_odometry() {
        let mut w = StampWindow::new(Some(2.0));
        let odom = [sample(0.0), sample(0.01)];
        assert_eq!(w.scan(0, 0.2, None, &odom), Ok(Verdict::Plausible));
        assert!(w.scan(0, -1e300, None, &odom).is_err());
        assert_eq!(w.scan(0, -1e300, None, &[]), Ok(Verdict::Plausible));
        assert!(w.odometry(0.2, 0.5) && !w.odometry(0.2, 3600.0) && !w.odometry(0.2, 1e300));
        let off = StampWindow::new(None);
        assert!(off.odometry(0.2, 1e300));
    }
}
