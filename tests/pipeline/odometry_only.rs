//! `LocalMapper::odometry_only` (`egomap serve --no-registration`): the same pipeline with the
//! odometry as the pose source.

use egomap::Config;
use egomap::pipeline::deskew::odometry_at;
use egomap::pipeline::{LocalMapper, PoseSource};
use egomap::scan::OdomSample;

use super::sim_runs::mav;

#[test]
fn odometry_only_inserts_every_scan_at_the_odometry_pose_and_keeps_the_map_on_it() {
    let sim = mav("indoor", 4);
    let mut mapper = LocalMapper::odometry_only(&Config::default());
    let mut odometry = Vec::new();
    let mut points = 0;
    for frame in sim.frames(5.0) {
        let newest = odometry
            .last()
            .map_or(f64::NEG_INFINITY, |s: &OdomSample| s.stamp_secs);
        odometry.extend(frame.odom.iter().filter(|s| s.stamp_secs > newest));
        let e = mapper
            .process(&frame.scan, &frame.odom)
            .expect("every scan is inserted");
        assert_eq!(e.source, PoseSource::Odometry);
        assert!(e.registration.is_none());
        let expected = odometry_at(&odometry, frame.scan.stamp_secs).expect("odometry");
        let (dt, dr) = egomap::math::se3::magnitude(&(expected.inverse() * e.world_from_sensor));
        assert!(dt < 1e-9 && dr < 1e-9, "{dt} m, {dr} rad from the odometry");
        assert!(e.map_update.inserted > 0);
        points += e.map_update.inserted;
        // Recentred on the pose: the finest window holds the sensor.
        let (lo, hi) = mapper.map().level_bounds(0);
        let p = e.world_from_sensor.translation.vector;
        assert!((0..3).all(|i| lo[i] < p[i] && p[i] < hi[i]), "{p} outside");
    }
    assert!(points > 0);
    assert!(!mapper.map().is_empty());
}

#[test]
fn odometry_only_without_odometry_keeps_the_identity() {
    let sim = mav("indoor", 5);
    let mut mapper = LocalMapper::odometry_only(&Config::default());
    for frame in sim.frames(1.0) {
        let e = mapper.process(&frame.scan, &[]).expect("inserted");
        assert_eq!(e.world_from_sensor, egomap::math::Pose::identity());
    }
}
