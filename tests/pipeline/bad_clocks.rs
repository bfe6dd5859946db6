//! Issue 18 item 3: implausible but finite stamps are refused and counted, and one bad stamp
//! does not poison the flight: its ATE stays within 10 % of the clean run (of the same flight
//! without the refused scan, when a scan is refused).

use egomap::Config;
use egomap::pipeline::ProcessError;
use egomap::sim::SimFrame;

use super::sim_runs::{RunStats, mav, run_tampered};

const SECONDS: f64 = 20.0;

/// The flight with `tamper` applied to its frames.
fn fly(
    tamper: impl FnMut(usize, &mut SimFrame) -> bool,
) -> (RunStats, Vec<(usize, ProcessError)>, u64) {
    let (stats, refused, mapper) =
        run_tampered(&mav("indoor", 6), SECONDS, &Config::default(), tamper);
    (stats, refused, mapper.odometry_rejected())
}

/// The clean flight, without frame `skip` if given.
fn clean(skip: Option<usize>) -> RunStats {
    let (stats, refused, _) = fly(|i, _| Some(i) != skip);
    assert!(refused.is_empty(), "{refused:?}");
    stats
}

fn assert_close_to(clean: &RunStats, tampered: &RunStats, name: &str) {
    println!("{name}: clean {clean:?}\n{name}: tampered {tampered:?}");
    assert!(
        tampered.ate_m <= 1.1 * clean.ate_m,
        "{name}: ATE {} m against {} m clean",
        tampered.ate_m,
        clean.ate_m
    );
}

#[test]
fn an_odometry_sample_stamped_an_hour_or_1e300_ahead_is_rejected_and_counted() {
    let clean = clean(None);
    for ahead in [3600.0, 1e300] {
        let (stats, refused, odometry_rejected) = fly(|i, frame| {
            if i == 5 {
                let mut bad = frame.odom[0];
                bad.stamp_secs += ahead;
                frame.odom.insert(1, bad);
            }
            true
        });
        assert!(refused.is_empty(), "{refused:?}");
        assert_eq!(odometry_rejected, 1, "+{ahead} s");
        assert_close_to(&clean, &stats, &format!("odometry +{ahead:e} s"));
    }
}

#[test]
fn a_scan_stamped_five_seconds_ahead_is_refused_and_the_next_scans_are_not() {
    let (stats, refused, _) = fly(|i, frame| {
        if i == 5 {
            frame.scan.stamp_secs += 5.0;
        }
        true
    });
    assert_eq!(refused.len(), 1, "{refused:?}");
    assert!(
        matches!(refused[0], (5, ProcessError::ImplausibleStamp { .. })),
        "{refused:?}"
    );
    assert_close_to(&clean(None), &stats, "scan +5 s");
    assert_close_to(&clean(Some(5)), &stats, "scan +5 s (clean without it)");
}

#[test]
fn a_first_scan_stamped_minus_1e300_is_refused_and_the_flight_keeps_its_prior() {
    let (stats, refused, _) = fly(|i, frame| {
        if i == 0 {
            frame.scan.stamp_secs = -1e300;
        }
        true
    });
    assert_eq!(refused.len(), 1, "{refused:?}");
    assert!(
        matches!(refused[0], (0, ProcessError::ImplausibleStamp { .. })),
        "{refused:?}"
    );
    // The refused scan costs exactly what the scan costs, nothing more: the flight equals the
    // clean flight that starts at scan 1. (Against the clean flight from scan 0 it is not within
    // 10 %: 2.32 cm against 0.71 cm. That is the start, not the fault: measured on this flight,
    // the clean ATE is 0.71, 2.32, 2.59, 1.12, 0.66, 0.59 cm when the map starts at scan 0..5, and
    // on seeds 1-3 it ranges 0.59-2.93 cm over the first three starts.)
    println!("the clean flight with its first scan: {:?}", clean(None));
    assert_eq!(stats.ate_m, clean(Some(0)).ate_m, "first scan at -1e300");
}

/// A real jump of the clock (a sensor restart 30 s ahead) costs one scan, not the flight.
#[test]
fn a_real_jump_of_the_clock_costs_one_scan() {
    let (stats, refused, odometry_rejected) = fly(|i, frame| {
        if i >= 10 {
            frame.scan.stamp_secs += 30.0;
            frame.odom.iter_mut().for_each(|s| s.stamp_secs += 30.0);
        }
        true
    });
    println!("{stats:?}, odometry rejected {odometry_rejected}");
    assert_eq!(refused.len(), 1, "{refused:?}");
    assert!(matches!(
        refused[0],
        (10, ProcessError::ImplausibleStamp { .. })
    ));
}
