//! Bad input: a reported failure with a reason, the map intact, no panic, and recovery.

use egomap::Config;
use egomap::math::Pose;
use egomap::pipeline::{LocalMapper, PoseSource, ProcessError};
use egomap::registration::Termination;
use egomap::scan::{OdomSample, Scan};
use nalgebra::Vector3;

use super::sim_runs::mav;

fn map_points(mapper: &LocalMapper) -> usize {
    (0..mapper.map().num_levels())
        .map(|l| mapper.map().points_unsorted(l).len())
        .sum()
}

#[test]
fn bad_scans_are_reported_and_leave_the_map_intact() {
    let sim = mav("indoor", 1);
    let frames: Vec<_> = sim.frames(3.0).collect();
    let mut mapper = LocalMapper::new(&Config::default());
    mapper
        .process(&frames[0].scan, &frames[0].odom)
        .expect("first scan");
    mapper
        .process(&frames[1].scan, &frames[1].odom)
        .expect("second scan");
    let before = map_points(&mapper);
    let stamp = frames[2].scan.stamp_secs;
    let empty = Scan {
        seq: 100,
        stamp_secs: stamp,
        ..Scan::default()
    };
    let tiny = Scan::from_positions(
        101,
        stamp,
        (0..10).map(|i| Vector3::new(i as f32, 1.0, 0.0)),
    );
    let one_spot = Scan::from_positions(102, stamp, vec![Vector3::new(2.0f32, 1.0, 0.5); 5000]);
    let nan_stamp = Scan {
        stamp_secs: f64::NAN,
        ..frames[2].scan.clone()
    };
    let old = Scan {
        stamp_secs: frames[0].scan.stamp_secs,
        ..frames[2].scan.clone()
    };
    let mut bad_prior = frames[2].odom.clone();
    bad_prior[0].odom_from_sensor.translation.vector.x = f64::NAN;
    let cases: Vec<(&str, Scan, Vec<OdomSample>)> = vec![
        ("empty", empty, vec![]),
        ("tiny", tiny, vec![]),
        ("one spot", one_spot, vec![]),
        ("NaN stamp", nan_stamp, vec![]),
        ("out of order", old, vec![]),
        ("NaN prior", frames[2].scan.clone(), bad_prior),
    ];
    for (name, scan, odom) in &cases {
        let e = mapper.process(scan, odom).expect_err(name);
        println!("{name}: {e}");
        assert_eq!(map_points(&mapper), before, "{name} changed the map");
    }
    // The good scan afterwards is accepted: the pipeline recovers.
    let ok = mapper
        .process(&frames[2].scan, &frames[2].odom)
        .expect("recovers");
    assert!(ok.registration.expect("registered").termination.is_usable());
}

#[test]
fn a_scan_far_from_the_map_is_not_inserted() {
    let sim = mav("indoor", 2);
    let frames: Vec<_> = sim.frames(2.0).collect();
    let mut mapper = LocalMapper::new(&Config::default());
    mapper.process(&frames[0].scan, &[]).expect("first scan");
    let before = map_points(&mapper);
    // A prior that jumps 100 m between the two scans puts the second far from the map.
    let (t0, t1) = (frames[0].scan.stamp_secs, frames[1].scan.stamp_secs);
    let jump = [
        OdomSample {
            stamp_secs: t0,
            odom_from_sensor: Pose::identity(),
        },
        OdomSample {
            stamp_secs: t1,
            odom_from_sensor: Pose::translation(100.0, 0.0, 0.0),
        },
    ];
    let e = mapper
        .process(&frames[1].scan, &jump)
        .expect_err("far scan");
    println!("far: {e}");
    assert!(matches!(e, ProcessError::Registration { .. }), "{e}");
    assert_eq!(e.termination(), Some(Termination::NoOverlap));
    assert_eq!(map_points(&mapper), before);
    // The next scan without the bad prior is registered again (constant velocity is unknown
    // after one accepted scan, so the prediction is the last pose).
    let ok = mapper.process(&frames[2].scan, &[]).expect("recovers");
    assert!(ok.registration.expect("registered").termination.is_usable());
}

/// An odometry prior that claims a 0.6 m jump the scans do not show: registration finds the
/// true pose (about 0.5 m from the prediction); with the gate (0.3 m) the scan takes the odometry pose
/// and says so, without it the registered pose is kept.
#[test]
fn the_odometry_gate_keeps_the_prediction_when_registration_jumps() {
    let sim = mav("indoor", 3);
    let frames: Vec<_> = sim.frames(1.0).collect();
    let (t0, t1) = (frames[0].scan.stamp_secs, frames[1].scan.stamp_secs);
    let truth = frames[0].gt_world_from_sensor.inverse() * frames[1].gt_world_from_sensor;
    let claimed = Pose::translation(0.0, 0.6, 0.0) * truth;
    let odom = [
        OdomSample {
            stamp_secs: t0,
            odom_from_sensor: Pose::identity(),
        },
        OdomSample {
            stamp_secs: t1,
            odom_from_sensor: claimed,
        },
    ];
    let run = |gate_m: f64| {
        let mut config = Config::default();
        config.pipeline.odometry_gate_m = gate_m;
        config.pipeline.odometry_gate_deg = 0.0;
        config.pipeline.deskew = false;
        let mut mapper = LocalMapper::new(&config);
        mapper.process(&frames[0].scan, &odom).expect("first scan");
        mapper.process(&frames[1].scan, &[]).expect("second scan")
    };
    let gated = run(0.3);
    assert_eq!(gated.source, PoseSource::OdometryGate);
    assert_eq!(gated.world_from_sensor, gated.predicted);
    let free = run(0.0);
    assert!(
        free.registration
            .expect("registered")
            .termination
            .is_usable()
    );
    assert_ne!(free.source, PoseSource::OdometryGate);
    let (dt, _) = egomap::math::se3::magnitude(&(truth.inverse() * free.world_from_sensor));
    // From 0.6 m off on a one-scan map (skewed scans: deskew off, the prior is the lie) it gets
    // within 0.15 m of the truth: it moved more than the gate allows.
    assert!(dt < 0.15, "registered {dt} m from the truth");
}
