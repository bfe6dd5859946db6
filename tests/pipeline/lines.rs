//! Simulated MAV flights tracked from the rotating laser's raw lines and rotator angles (issue
//! 14): the assembler closes a scan per half rotation and the pipeline registers it, with the
//! default drifting odometry prior.

use egomap::Config;
use egomap::assembler::Assembler;
use egomap::pipeline::LocalMapper;
use egomap::sim::{LaserOptions, Simulation, assembler_config};

use super::metrics::{ate_rmse, median, rpe};
use super::sim_runs::{mav, run};

/// Scans assembled and registered, refused, ATE (m), RPE median (m, °), lines extrapolated.
fn track_from_lines(sim: &Simulation, seconds: f64) -> (usize, usize, f64, f64, f64) {
    let mut assembler = Assembler::new(assembler_config(sim.scanner()).unwrap()).unwrap();
    let mut mapper = LocalMapper::new(&Config::default());
    let rotator = LaserOptions {
        second_echoes: false,
        ..LaserOptions::default()
    };
    let period = sim.scanner().scan_period_secs();
    let count = ((seconds - sim.scan_duration_secs()) / period + 1.0).floor() as u64;
    let (mut truth, mut estimate, mut refused) = (Vec::new(), Vec::new(), 0);
    let mut odom = Vec::new();
    let mut last_odom = f64::NEG_INFINITY;
    let mut process = |scan: egomap::Scan, odom: &mut Vec<_>| match mapper
        .process(&scan, &std::mem::take(odom))
    {
        Ok(e) => {
            truth.push(sim.trajectory().pose_at(scan.stamp_secs));
            estimate.push(e.world_from_sensor);
        }
        Err(e) => {
            eprintln!("{e}");
            refused += 1;
        }
    };
    for k in 0..count {
        let stamp = k as f64 * period;
        let samples = sim.odom_samples(stamp, stamp + sim.scan_duration_secs());
        for s in samples {
            if s.stamp_secs > last_odom {
                last_odom = s.stamp_secs;
                odom.push(s);
            }
        }
        for (_, input) in sim.laser_inputs(stamp, k, &rotator).unwrap() {
            assembler.push(input).unwrap();
            while let Some(scan) = assembler.pop_scan() {
                process(scan, &mut odom);
            }
        }
    }
    for (_, input) in sim.laser_tail(count as f64 * period, &rotator).unwrap() {
        assembler.push(input).unwrap();
    }
    assembler.finish();
    while let Some(scan) = assembler.pop_scan() {
        process(scan, &mut odom);
    }
    let errors = rpe(&truth, &estimate);
    (
        truth.len() + refused,
        refused,
        ate_rmse(&truth, &estimate),
        median(errors.iter().map(|e| e.0).collect()),
        median(errors.iter().map(|e| e.1.to_degrees()).collect()),
    )
}

#[test]
fn mav_flights_tracked_from_lines_within_three_centimetres() {
    // The same flights from the simulator's own 3D scans, for comparison: the assembled scans
    // equal them within micrometres, so the two runs should reach the same accuracy.
    let mut results = Vec::new();
    for (world, seed) in [("indoor", 1), ("outdoor", 1), ("mixed", 0), ("mixed", 1)] {
        let sim = mav(world, seed);
        let (scans, refused, ate, rpe_t, rpe_r) = track_from_lines(&sim, 60.0);
        let direct = run(&sim, 60.0, &Config::default());
        println!(
            "{world} seed {seed} from lines: scans {scans} refused {refused} ATE {ate:.4} m RPE \
             median {rpe_t:.4} m {rpe_r:.3}°; from 3D scans: ATE {:.4} m RPE {:.4} m {:.3}°",
            direct.ate_m, direct.rpe_trans_median_m, direct.rpe_rot_median_deg
        );
        results.push((world, seed, scans, refused, ate, direct.ate_m));
    }
    for (world, seed, scans, refused, ate, direct) in results {
        assert!(scans >= 119, "{world} {seed}: {scans} scans");
        assert_eq!(refused, 0, "{world} {seed}");
        assert!(
            (ate - direct).abs() <= 0.005,
            "{world} {seed}: {ate} vs {direct}"
        );
        // The bound (mixed seed 0 reaches 2.5 cm, 2.9 cm at seed 1).
        assert!(ate <= 0.03, "{world} {seed}: ATE {ate}");
    }
}
