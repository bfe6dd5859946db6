//! Acceptance tests of the rotating-2D assembler (issue 14): the simulator's lines and angles
//! assembled give back its own 3D scans; jitter and a gap in the angle stream; bad input.

use egomap::assembler::{
    Assembler, AssemblerConfig, AssemblyError, Echo, LaserLine, Mount, RotatorAngle,
};
use egomap::sim::{
    BeamPattern, LaserOptions, OdometryModel, ScannerKind, ScannerModel, Simulation, Trajectory,
    World, assembler_config,
};
use egomap::{Scan, ScanPoint};

/// A flight through the mixed world with a laser plane tilted by 2° (a non-trivial chain).
fn flight(seed: u64) -> Simulation {
    let mut scanner = ScannerModel::new(ScannerKind::Rotating2d);
    if let BeamPattern::Rotating2d(p) = &mut scanner.pattern {
        p.tilt_rad = 2f64.to_radians();
    }
    let trajectory = Trajectory::mav_flight("mixed", seed).unwrap();
    Simulation::new(
        World::mixed(),
        scanner,
        trajectory,
        OdometryModel::default(),
        seed,
    )
}

/// The simulator's scans of the first `seconds` and the scans assembled from its lines and
/// readings, with the assembler at the end.
fn both(sim: &Simulation, seconds: f64, laser: &LaserOptions) -> (Vec<Scan>, Vec<Scan>, Assembler) {
    let mut assembler = Assembler::new(assembler_config(sim.scanner()).unwrap()).unwrap();
    let mut expected = Vec::new();
    let mut assembled = Vec::new();
    for frame in sim.frames(seconds) {
        for (_, input) in sim
            .laser_inputs(frame.start_secs, frame.scan.seq, laser)
            .unwrap()
        {
            assembler.push(input).unwrap();
        }
        expected.push(frame.scan);
        assembled.extend(std::iter::from_fn(|| assembler.pop_scan()));
    }
    let end = expected.len() as f64 * sim.scanner().scan_period_secs();
    for (_, input) in sim.laser_tail(end, laser).unwrap() {
        assembler.push(input).unwrap();
    }
    assembler.finish();
    assembled.extend(std::iter::from_fn(|| assembler.pop_scan()));
    (expected, assembled, assembler)
}

fn distance(a: &ScanPoint, b: &ScanPoint) -> f32 {
    (a.position - b.position).norm()
}

#[test]
fn assembled_lines_give_the_simulators_own_scans() {
    let sim = flight(3);
    let (expected, assembled, assembler) = both(&sim, 3.0, &LaserOptions::default());
    assert_eq!(expected.len(), 6);
    assert_eq!(assembled.len(), expected.len());
    let mut worst = 0f32;
    for (e, a) in expected.iter().zip(&assembled) {
        assert_eq!(a.stamp_secs, e.stamp_secs);
        assert_eq!(a.points.len(), e.points.len(), "scan {}", e.seq);
        assert_eq!(a.no_returns.len(), e.no_returns.len(), "scan {}", e.seq);
        for (pa, pe) in a.points.iter().zip(&e.points) {
            worst = worst.max(distance(pa, pe));
            assert!((pa.time_offset_secs - pe.time_offset_secs).abs() < 1e-6);
            assert_eq!((pa.ring, pa.beam), (pe.ring, pe.beam));
            assert_eq!(pa.intensity, pe.intensity);
        }
        for (na, ne) in a.no_returns.iter().zip(&e.no_returns) {
            assert!((na.direction - ne.direction).norm() < 1e-5);
            assert!((na.time_offset_secs - ne.time_offset_secs).abs() < 1e-6);
        }
    }
    assert!(worst < 1e-3, "worst point {worst} m apart");
    let stats = assembler.stats();
    assert_eq!(stats.lines_assembled, 6 * 20);
    assert_eq!(stats.angle_gaps, 0);
    println!("worst point {:.2} µm apart; {stats:?}", worst * 1e6);
}

#[test]
fn angle_jitter_and_a_gap_keep_points_within_a_centimetre_and_report_the_gap() {
    let sim = flight(5);
    let rotator = LaserOptions {
        angle_jitter_secs: 0.005,
        angle_outages: vec![(1.20, 1.22)],
        ..LaserOptions::default()
    };
    let (expected, assembled, mut assembler) = both(&sim, 2.0, &rotator);
    let stats = *assembler.stats();
    assert_eq!(stats.angle_gaps, 1, "{stats:?}");
    assert!(stats.lines_in_gap >= 1, "{stats:?}");
    let issues = assembler.take_issues();
    assert!(
        matches!(issues.as_slice(), [AssemblyError::AngleGap { from_secs, to_secs, .. }]
            if *from_secs < 1.20 && *to_secs >= 1.22),
        "{issues:?}"
    );
    // Every assembled point is its simulated twin (same line and beam) within 1 cm.
    let beam_secs = 0.025 * 0.25 / 360.0;
    let key = |scan: &Scan, p: &ScanPoint| {
        let t = scan.stamp_secs + f64::from(p.time_offset_secs) - f64::from(p.beam) * beam_secs;
        ((t / 0.025).round() as i64, p.beam)
    };
    let twins: std::collections::HashMap<_, _> = expected
        .iter()
        .flat_map(|e| e.points.iter().map(move |p| (key(e, p), *p)))
        .collect();
    let mut worst = 0f32;
    let mut matched = 0;
    for a in &assembled {
        for pa in &a.points {
            let pe = twins.get(&key(a, pa)).unwrap();
            worst = worst.max(distance(pa, pe));
            matched += 1;
        }
    }
    let all: usize = expected.iter().map(|s| s.points.len()).sum();
    assert!(worst < 0.01, "worst {worst} m");
    assert!(
        matched < all && matched > all * 9 / 10,
        "{matched} of {all}"
    );
    println!(
        "{matched} of {all} points, worst {:.2} µm; {stats:?}",
        worst * 1e6
    );
}

/// A line of `n` beams at `stamp` with one echo of `ranges`.
fn line(seq: u64, stamp: f64, ranges: Vec<f32>) -> LaserLine {
    LaserLine {
        seq,
        stamp_secs: stamp,
        angle_min_rad: -1.0,
        angle_increment_rad: 0.01,
        time_increment_secs: 1e-4,
        range_min_m: 0.1,
        range_max_m: 30.0,
        echoes: vec![Echo {
            intensities: Vec::new(),
            ranges,
        }],
    }
}

fn angle(t: f64) -> RotatorAngle {
    RotatorAngle {
        stamp_secs: t,
        angle_rad: std::f64::consts::TAU * t,
        velocity_rad_s: None,
    }
}

#[test]
fn a_mount_pitch_turns_every_point_and_a_laser_offset_moves_it() {
    let pitch = Mount {
        translation_m: [0.1, 0.0, -0.05],
        rpy_deg: [0.0, 45.0, 0.0],
    };
    let plain = AssemblerConfig::default();
    let mounted = AssemblerConfig {
        base_from_rotator: pitch.clone(),
        ..AssemblerConfig::default()
    };
    let mut scans = Vec::new();
    for config in [plain, mounted] {
        let mut a = Assembler::new(config).unwrap();
        for k in 0..10 {
            a.push_angle(angle(k as f64 * 0.01)).unwrap();
        }
        a.push_line(line(0, 0.02, vec![5.0; 100])).unwrap();
        a.finish();
        scans.push(a.pop_scan().unwrap());
    }
    let pose = pitch.pose();
    for (p, q) in scans[0].points.iter().zip(&scans[1].points) {
        let moved = pose * nalgebra::Point3::from(p.position.cast::<f64>());
        assert!((moved.coords - q.position.cast::<f64>()).norm() < 1e-5);
    }
    assert_eq!(scans[1].points.len(), 100);
}

#[test]
fn bad_lines_and_angles_are_refused_or_counted_never_a_panic() {
    let mut a = Assembler::new(AssemblerConfig::default()).unwrap();
    for k in 0..50 {
        a.push_angle(angle(k as f64 * 0.01)).unwrap();
    }
    // NaN and negative ranges drop their beams, counted; the line stays.
    let mut ranges = vec![4.0; 100];
    ranges[3] = f32::NAN;
    ranges[7] = -2.0;
    a.push_line(line(0, 0.05, ranges)).unwrap();
    // Wrong lengths, non-finite headers, zero increments: refused.
    let mut short = line(1, 0.06, vec![4.0; 100]);
    short.echoes.push(Echo {
        ranges: vec![5.0; 99],
        intensities: Vec::new(),
    });
    assert!(matches!(a.push_line(short), Err(AssemblyError::Input(_))));
    let mut bad_intensities = line(1, 0.06, vec![4.0; 100]);
    bad_intensities.echoes[0].intensities = vec![1.0; 3];
    assert!(a.push_line(bad_intensities).is_err());
    let mut nan_stamp = line(1, f64::NAN, vec![4.0; 100]);
    assert!(a.push_line(nan_stamp.clone()).is_err());
    nan_stamp.stamp_secs = 0.06;
    nan_stamp.angle_increment_rad = 0.0;
    assert!(a.push_line(nan_stamp).is_err());
    assert!(a.push_line(line(1, 0.06, Vec::new())).is_err());
    // Time going backwards: refused.
    assert!(matches!(
        a.push_line(line(2, 0.04, vec![4.0; 100])),
        Err(AssemblyError::LineOutOfOrder { .. })
    ));
    assert!(matches!(
        a.push_angle(angle(0.2)),
        Err(AssemblyError::AngleOutOfOrder { .. })
    ));
    assert!(
        a.push_angle(RotatorAngle {
            angle_rad: f64::INFINITY,
            ..angle(0.6)
        })
        .is_err()
    );
    // One reading an hour ahead is refused; the stream goes on.
    assert!(matches!(
        a.push_angle(angle(3600.0)),
        Err(AssemblyError::ImplausibleStamp { .. })
    ));
    a.push_angle(angle(0.5)).unwrap();
    a.push_line(line(3, 0.1, vec![4.0; 100])).unwrap();
    // The angle stream stops: later lines are dropped and the stop is reported once.
    for k in 0..20 {
        a.push_line(line(4 + k, 0.6 + k as f64 * 0.025, vec![4.0; 100]))
            .unwrap();
    }
    a.finish();
    let stats = *a.stats();
    assert_eq!(stats.beams_invalid, 2);
    assert_eq!(stats.lines_malformed, 5);
    assert_eq!(stats.lines_out_of_order, 1);
    assert_eq!(stats.angles_dropped, 3);
    assert_eq!(stats.lines_assembled, 2);
    assert_eq!(stats.lines_in_gap, 20, "{stats:?}");
    let issues = a.take_issues();
    assert!(
        matches!(issues.as_slice(), [AssemblyError::AngleStopped { .. }]),
        "{issues:?}"
    );
    let scans: Vec<Scan> = std::iter::from_fn(|| a.pop_scan()).collect();
    let points: usize = scans.iter().map(|s| s.points.len()).sum();
    assert_eq!(points, 98 + 100);
    assert!(scans.iter().flat_map(|s| &s.points).all(|p| p.is_finite()));
}

/// Assembles the lines of the scans in the first `seconds` of `sim` with `config`.
fn assemble(sim: &Simulation, seconds: f64, config: &AssemblerConfig) -> Vec<Scan> {
    let mut assembler = Assembler::new(config.clone()).unwrap();
    let period = sim.scanner().scan_period_secs();
    let count = ((seconds - sim.scan_duration_secs()) / period + 1.0).floor() as u64;
    for k in 0..count {
        for (_, input) in sim
            .laser_inputs(k as f64 * period, k, &LaserOptions::default())
            .unwrap()
        {
            assembler.push(input).unwrap();
        }
    }
    let end = count as f64 * period;
    for (_, input) in sim.laser_tail(end, &LaserOptions::default()).unwrap() {
        assembler.push(input).unwrap();
    }
    assembler.finish();
    std::iter::from_fn(|| assembler.pop_scan()).collect()
}

/// Points by (scan, line, beam).
fn by_beam(scans: &[Scan]) -> std::collections::HashMap<(u64, u16, u16), ScanPoint> {
    scans
        .iter()
        .flat_map(|s| s.points.iter().map(move |p| ((s.seq, p.ring, p.beam), *p)))
        .collect()
}

fn noiseless() -> ScannerModel {
    ScannerModel {
        range_noise_sigma_m: 0.0,
        dropout_probability: 0.0,
        ..ScannerModel::new(ScannerKind::Rotating2d)
    }
}

#[test]
fn the_self_filter_removes_the_propeller_hits_and_nothing_farther_than_5_cm() {
    use egomap::assembler::BodyPart;
    use egomap::sim::{Cylinder, OrientedBox, Shape};
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
    let sensor = nalgebra::Vector3::new(0.0, 0.0, 1.5);
    // Four propeller discs 12 cm in radius, 2 cm thick, around and below the laser.
    let discs: Vec<Vector3<f64>> = [(0.25, 0.25), (0.25, -0.25), (-0.25, 0.25), (-0.25, -0.25)]
        .iter()
        .map(|&(x, y)| Vector3::new(x, y, -0.1))
        .collect();
    let room =
        OrientedBox::axis_aligned(Vector3::new(-6.0, -5.0, -0.5), Vector3::new(7.0, 4.0, 3.5));
    let mut shapes = vec![Shape::Box(room)];
    shapes.extend(discs.iter().map(|c| {
        Shape::Cylinder(Cylinder {
            base: sensor + c - Vector3::new(0.0, 0.0, 0.01),
            axis: Vector3::z(),
            length: 0.02,
            radius: 0.12,
        })
    }));
    let pose = Isometry3::from_parts(Translation3::from(sensor), UnitQuaternion::identity());
    let sim = Simulation::new(
        World::from_shapes("propellers", shapes),
        noiseless(),
        Trajectory::stationary(pose),
        OdometryModel::default(),
        1,
    );
    let unfiltered = assembler_config(sim.scanner()).unwrap();
    let mut filtered = unfiltered.clone();
    // The configured body: the discs with a 1 cm margin.
    filtered.self_filter = discs
        .iter()
        .map(|c| BodyPart::Cylinder {
            centre_m: [c.x, c.y, c.z],
            axis: [0.0, 0.0, 1.0],
            radius_m: 0.13,
            length_m: 0.04,
        })
        .collect();
    let all = by_beam(&assemble(&sim, 2.0, &unfiltered));
    let kept = by_beam(&assemble(&sim, 2.0, &filtered));
    let distance_to_discs = |p: &Vector3<f64>| {
        discs
            .iter()
            .map(|c| {
                let d = p - c;
                let radial = (d.x * d.x + d.y * d.y).sqrt();
                let (a, r) = ((d.z.abs() - 0.01).max(0.0), (radial - 0.12).max(0.0));
                (a * a + r * r).sqrt()
            })
            .fold(f64::INFINITY, f64::min)
    };
    let mut removed = 0;
    for (key, p) in &all {
        let position = p.position.cast::<f64>();
        let on_body = distance_to_discs(&position) < 1e-3;
        // A removed first echo may leave its beam's second echo (the surface behind).
        let survived = kept
            .get(key)
            .is_some_and(|k| (k.position - p.position).norm() < 1e-4);
        if survived {
            assert!(!on_body, "a propeller hit survived at {position:?}");
        } else {
            removed += 1;
            let d = distance_to_discs(&position);
            assert!(d <= 0.05, "removed a point {d} m from the body");
        }
    }
    println!("{removed} propeller hits removed of {} points", all.len());
    assert!(removed > 100, "{removed}");
}

/// The shadow filter on the mixed world's flight, with the Hokuyo's range noise and without:
/// every beam made a mixed pixel where its footprint straddles a depth edge, against the same
/// flight without mixed pixels (the same random draws, so the same noise and dropouts).
#[test]
fn the_shadow_filter_removes_mixed_pixels_and_little_else() {
    for (noise, base) in [
        ("noiseless", noiseless()),
        (
            "with range noise",
            ScannerModel::new(ScannerKind::Rotating2d),
        ),
    ] {
        let sim_with = |mixed: f64| {
            let scanner = ScannerModel {
                mixed_pixel_probability: mixed,
                ..base
            };
            Simulation::new(
                World::mixed(),
                scanner,
                Trajectory::mav_flight("mixed", 2).unwrap(),
                OdometryModel::default(),
                2,
            )
        };
        // The smallest probability still draws the random numbers, so both runs share them.
        let (clean, mixed) = (sim_with(f64::MIN_POSITIVE), sim_with(1.0));
        let mut off = assembler_config(clean.scanner()).unwrap();
        off.shadow_filter.enabled = false;
        let truth = by_beam(&assemble(&clean, 3.0, &off));
        let raw = by_beam(&assemble(&mixed, 3.0, &off));
        let default = AssemblerConfig::default();
        assert!(default.shadow_filter.enabled);
        let mut at_default = (0.0, 0.0);
        for angle in [10.0, 20.0] {
            let mut config = off.clone();
            config.shadow_filter = default.shadow_filter.clone();
            config.shadow_filter.min_angle_deg = angle;
            let kept = by_beam(&assemble(&mixed, 3.0, &config));
            let (mut mixed_pixels, mut mixed_removed, mut others, mut others_removed) =
                (0, 0, 0, 0);
            let is_mixed = |key: &(u64, u16, u16)| {
                let (Some(p), Some(t)) = (raw.get(key), truth.get(key)) else {
                    return false;
                };
                (p.position - t.position).norm() > 0.05
            };
            for (key, p) in &raw {
                if !truth.contains_key(key) {
                    continue;
                }
                let (scan, line, beam) = *key;
                // The returns next to a mixed pixel are at the jump edge, not elsewhere.
                let at_edge = (beam.saturating_sub(2)..=beam.saturating_add(2))
                    .any(|b| b != beam && is_mixed(&(scan, line, b)));
                let is_mixed = is_mixed(key);
                if !is_mixed && at_edge {
                    continue;
                }
                // A removed first echo may leave its beam's second echo (the surface behind).
                let removed = !kept
                    .get(key)
                    .is_some_and(|k| (k.position - p.position).norm() < 1e-4);
                if is_mixed {
                    mixed_pixels += 1;
                    mixed_removed += usize::from(removed);
                } else {
                    others += 1;
                    others_removed += usize::from(removed);
                }
            }
            assert!(mixed_pixels > 1000, "{mixed_pixels}");
            let caught = mixed_removed as f64 / mixed_pixels as f64;
            let lost = others_removed as f64 / others as f64;
            println!(
                "shadow filter at {angle}°, {noise}: {mixed_removed} of {mixed_pixels} mixed \
                 pixels ({:.1} %), {others_removed} of {others} other points ({:.2} %)",
                100.0 * caught,
                100.0 * lost
            );
            if angle == default.shadow_filter.min_angle_deg {
                at_default = (caught, lost);
            }
        }
        // The issue's bounds, at the default settings.
        let (caught, lost) = at_default;
        assert!(caught >= 0.9, "{noise}: {caught}");
        assert!(lost < 0.01, "{noise}: {lost}");
    }
}

/// `egomap run` on the simulator's lines MCAP: assembled, registered and mapped.
#[cfg(feature = "mcap")]
#[test]
fn run_on_a_lines_mcap_assembles_registers_and_maps() {
    use egomap::app::{RunOptions, SourceOptions};
    use egomap::sim::DatasetOptions;
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("lines.mcap");
    let options = DatasetOptions {
        seconds: 10.0,
        seed: 4,
        ..DatasetOptions::default()
    };
    let laser = LaserOptions::default();
    egomap::app::write_sim_lines_mcap(&input, &options, &laser, &Default::default()).unwrap();
    let mut run = RunOptions::new(&dir.path().join("out"));
    run.record = false;
    let config = egomap::Config::default();
    let summary =
        egomap::app::run(&config, &input, &SourceOptions::default(), &run, |_| {}).unwrap();
    let metrics: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("out/metrics.json")).unwrap())
            .unwrap();
    println!("{summary}\n{metrics}");
    assert_eq!(summary.accepted(), 20);
    assert!(summary.skipped.is_empty(), "{:?}", summary.skipped);
    let ate = metrics["ate_rmse_m"].as_f64().unwrap();
    assert!(ate <= 0.03, "ATE {ate}");
}
