//! Issue 17's acceptance on long runs and in a self-similar scene: a car driving ≥ 1 km of the
//! outdoor road loop, a MAV flying ≥ 3 min of laps through the indoor rooms, and a flight down
//! a corridor of identical rooms and back, all mapped at the 2 % drifting odometry prior; and
//! the 3-minute flight with the IMU as its only prior, registered.

use std::f64::consts::PI;

use egomap::Config;
use egomap::sim::{
    DatasetOptions, IDENTICAL_ROOM_WIDTH_M, ImuModel, OdometryModel, ScannerKind, ScannerModel,
    Simulation, Trajectory, World,
};

use super::options;
use super::truth::{LoopReport, Prior, SimRun, is_false, loop_error};

/// The drifting prior of the existing returning-flight test: 2 % scale, 0.1°/s yaw.
fn drifting() -> OdometryModel {
    OdometryModel {
        yaw_drift_rad_per_s: 0.1 * PI / 180.0,
        ..OdometryModel::default()
    }
}

/// `seconds` of `trajectory` through `world` with `scanner` and the drifting prior (seed
/// `seed`), every `every`-th scan mapped at the prior, the layer on.
fn drifting_run(
    world: World,
    scanner: ScannerKind,
    trajectory: Trajectory,
    (seconds, every, seed): (f64, usize, u64),
    config: &Config,
) -> SimRun {
    let dir = tempfile::tempdir().unwrap();
    let mut options = options(dir.path());
    options.no_registration = true;
    let sim = Simulation::new(
        world,
        ScannerModel::new(scanner),
        trajectory,
        drifting(),
        seed,
    );
    SimRun::new(&sim, seconds, every, &options, config)
}

/// Prints a run's figures and asserts the acceptance: the egocentric trajectory drifted
/// ≥ `min_drift_m` by the end (the premise; `None`: only printed), the SLAM trajectory's ATE
/// ≤ 10 cm, no false loop active, every revisit region of the ground truth closed by a loop
/// edge, and the global map's mean entropy below the odometry-only map's.
fn assert_long_run(name: &str, run: &SimRun, min_drift_m: Option<f64>) {
    let summary = &run.summary;
    let metrics = summary.slam.as_ref().unwrap();
    let stats = &metrics.stats;
    let report = LoopReport::new(run.slam(), &run.keyframe_truth());
    let ego_ate = summary.outputs.metrics.ate_rmse_m.unwrap();
    let slam_ate = metrics.accuracy.ate_rmse_m.unwrap();
    let drift = run.final_drift_m();
    let (map, odometry_map) = (
        metrics.map_quality.unwrap(),
        metrics.odometry_map_quality.unwrap(),
    );
    println!(
        "{name}: {} scans in {:.1} s (wall {:.1} s); ego ATE {ego_ate:.3} m, final drift \
         {drift:.2} m; slam ATE {slam_ate:.3} m; {} keyframes, {} odometry edges registered; \
         loops {} candidates, {} accepted, {} rejected, {} switched off; {} optimisations, \
         {:.1} ms total, {:.1} ms max, loop registration {:.0} ms total; mean map entropy {:.3} \
         (odometry-only {:.3}); re-registration: {} rounds, {} edges, {} replaced, {:.0} ms; \
         global registration: {} tried, {} accepted, {:.0} ms",
        summary.accepted(),
        summary.sensor_secs,
        run.wall_secs,
        stats.keyframes,
        stats.odometry_edges_registered,
        stats.loop_candidates,
        stats.loop_closures_accepted,
        stats.loop_closures_rejected,
        stats.loop_closures_switched_off,
        stats.optimisations,
        stats.optimisation_ms_total,
        stats.optimisation_ms_max,
        stats.loop_registration_ms_total,
        map.mean_map_entropy,
        odometry_map.mean_map_entropy,
        stats.refine_rounds,
        stats.edges_reregistered,
        stats.edges_remeasured,
        stats.reregistration_ms_total,
        stats.loop_global_registrations,
        stats.loop_closures_global,
        stats.loop_global_registration_ms_total,
    );
    if let Some(min_drift_m) = min_drift_m {
        assert!(
            drift >= min_drift_m,
            "{name}: the egocentric drift {drift:.2} m < {min_drift_m} m"
        );
    }
    assert!(
        slam_ate <= 0.10,
        "{name}: slam ATE {slam_ate:.3} m > 0.10 m"
    );
    assert_eq!(report.false_active_loops, 0, "{name}: {report:?}");
    assert!(report.regions > 0, "{name}: no revisit: {report:?}");
    println!(
        "{name}: {} of {} ground-truth revisits (overlap ≥ 50 %, least {:.2}) got a loop edge \
         (±1 keyframe); {} of {} revisit regions closed ({} directly, the rest through a pass \
         in between); open: {:?}",
        report.revisits_with_edge,
        report.revisits,
        report.min_overlap,
        report.regions_closed,
        report.regions,
        report.regions_closed_directly,
        (report.region_spans.iter())
            .filter(|r| !r.closed)
            .collect::<Vec<_>>(),
    );
    assert_eq!(report.regions_closed, report.regions, "{name}: {report:?}");
    assert!(
        map.mean_map_entropy < odometry_map.mean_map_entropy,
        "{name}: mean map entropy {map:?} vs odometry-only {odometry_map:?}"
    );
}

/// The car drives ≥ 1 km (5.5 laps of the 184 m road loop at 5 m/s) with the VLP-16, every
/// second scan fed (5 Hz).
#[test]
fn slam_closes_every_lap_of_a_1_km_drive() {
    let (config, trajectory, seconds) = km_drive();
    let (world, scanner) = (World::outdoor(), ScannerKind::Vlp16);
    let run = drifting_run(world, scanner, trajectory, (seconds, 2, 1), &config);
    let length_m: f64 = (run.truth.windows(2))
        .map(|w| {
            (w[1].world_from_sensor.translation.vector - w[0].world_from_sensor.translation.vector)
                .norm()
        })
        .sum();
    println!("car: {length_m:.0} m driven");
    assert!(length_m >= 1000.0, "{length_m} m");
    assert_long_run("car 1 km", &run, Some(0.5));
}

/// The MAV flies ≥ 3 min of laps of the indoor flight, through the same rooms each lap.
#[test]
fn slam_closes_every_return_of_a_3_minute_flight() {
    let mut config = Config::default();
    config.slam.keyframe_window_secs = 2.0;
    let trajectory = Trajectory::mav_flight("indoor", 3).unwrap();
    let laps = (180.0 / trajectory.period_secs().unwrap()).ceil();
    let seconds = trajectory.period_secs().unwrap() * laps + 1.0;
    println!(
        "MAV: {laps} laps of {:.1} s",
        trajectory.period_secs().unwrap()
    );
    let (world, scanner) = (World::indoor(), ScannerKind::Rotating2d);
    let run = drifting_run(world, scanner, trajectory, (seconds, 1, 3), &config);
    assert!(
        run.summary.sensor_secs >= 180.0,
        "{} s",
        run.summary.sensor_secs
    );
    assert_long_run("MAV 3 min", &run, Some(0.5));
}

/// The 3-minute flight with the IMU as its only prior (issue 17's IMU-only case): the scans
/// registered to the local map with the IMU's prediction and deskew (`pipeline::inertial`), no
/// odometry, the layer on. The acceptance's premise does not hold here: registered to its own
/// map (whose coarsest level, 64 m, still holds the rooms when the flight returns), the
/// egocentric trajectory drifts by centimetres, not ≥ 0.5 m (measured: 0.06 m at the end, ATE
/// 4.4 cm), so the drift is printed, not asserted; the rest of the acceptance is, and the graph
/// must not make the trajectory worse.
#[test]
fn slam_closes_every_return_of_a_3_minute_flight_with_the_imu_only() {
    let trajectory = Trajectory::mav_flight("indoor", 3).unwrap();
    let laps = (180.0 / trajectory.period_secs().unwrap()).ceil();
    let seconds = trajectory.period_secs().unwrap() * laps + 1.0;
    let mut config = Config::default();
    config.slam.keyframe_window_secs = 2.0;
    let (world, scanner) = (World::indoor(), ScannerKind::Rotating2d);
    let run = imu_run(world, scanner, trajectory, (seconds, 1, 3), config);
    assert_long_run("MAV 3 min, IMU only", &run, None);
    assert_no_worse(&run);
}

/// The 1 km drive with the IMU as its only prior, registered (issue 17's IMU-only case on the
/// car; two minutes, so measured, not in CI:
/// `cargo test --release --test tests imu_only -- --ignored --nocapture`). As on the flight the
/// premise does not hold: registered to its own map the car drifts by centimetres over the
/// 5.6 laps (measured: 0.05 m at the end, ATE 5.1 cm), so the drift is printed, not asserted.
#[test]
#[ignore]
fn slam_closes_every_lap_of_a_1_km_drive_with_the_imu_only() {
    let (config, trajectory, seconds) = km_drive();
    let (world, scanner) = (World::outdoor(), ScannerKind::Vlp16);
    let run = imu_run(world, scanner, trajectory, (seconds, 2, 1), config);
    assert_long_run("car 1 km, IMU only", &run, None);
    assert_no_worse(&run);
}

/// The car's configuration, road loop and duration of the 1 km drives (5.6 laps): a keyframe
/// every 3 m, each of the last second of points.
fn km_drive() -> (Config, Trajectory, f64) {
    let mut config = crate::pipeline::sim_runs::car_config();
    config.slam.keyframe_distance_m = 3.0;
    config.slam.keyframe_window_secs = 1.0;
    let trajectory = Trajectory::ground_vehicle(1);
    let seconds = trajectory.period_secs().unwrap() * 5.6;
    (config, trajectory, seconds)
}

/// The graph did not make the egocentric trajectory worse (by more than 5 mm of ATE).
fn assert_no_worse(run: &SimRun) {
    let ego = run.summary.outputs.metrics.ate_rmse_m.unwrap();
    let slam = run
        .summary
        .slam
        .as_ref()
        .unwrap()
        .accuracy
        .ate_rmse_m
        .unwrap();
    assert!(
        slam <= ego + 0.005,
        "slam ATE {slam:.3} m vs egocentric {ego:.3} m"
    );
}

/// `seconds` of `trajectory` through `world` with `scanner` and the default IMU (seed `seed`) as
/// the only prior, every `every`-th scan registered (the IMU samples of the skipped ones
/// included), the layer on; every sample fed is integrated and every scan gets a pose.
fn imu_run(
    world: World,
    scanner: ScannerKind,
    trajectory: Trajectory,
    (seconds, every, seed): (f64, usize, u64),
    mut config: Config,
) -> SimRun {
    let model = ImuModel::default();
    let mount = super::super::pipeline::imu::imu_config(&model).pipeline.imu;
    config.pipeline.imu.sensor_from_imu_xyz_m = mount.sensor_from_imu_xyz_m;
    config.pipeline.imu.sensor_from_imu_rpy_deg = mount.sensor_from_imu_rpy_deg;
    let sim = Simulation::new(
        world,
        ScannerModel::new(scanner),
        trajectory,
        drifting(),
        seed,
    );
    let samples = model.samples(sim.trajectory(), 0.0, seconds + 1.0, seed);
    let dir = tempfile::tempdir().unwrap();
    let options = options(dir.path());
    let run = SimRun::with_prior(
        &sim,
        seconds,
        every,
        Prior::Imu(&samples),
        &options,
        &config,
    );
    let imu = &run.summary.imu;
    let expected = model.rate_hz * run.summary.sensor_secs;
    assert!(
        imu.accepted as f64 >= 0.99 * expected && imu.gaps == 0,
        "{imu:?}"
    );
    assert!(
        run.summary.failures.is_empty(),
        "{:?}",
        run.summary.failures
    );
    run
}

/// Down the corridor of identical rooms and back, twice, with a search radius wider than a
/// room and six candidates a keyframe, so that keyframes of the neighbouring rooms (4 m away)
/// are registered as loop candidates: none that disagrees with the ground truth may stay in
/// the graph, true ones must, and the SLAM trajectory must be no worse than the egocentric.
#[test]
fn slam_closes_no_false_loop_between_identical_rooms() {
    let mut config = Config::default();
    config.slam.keyframe_window_secs = 2.0;
    config.slam.loop_search_radius_m = 1.5 * IDENTICAL_ROOM_WIDTH_M;
    config.slam.loop_max_candidates = 6;
    let trajectory = Trajectory::mav_flight("identical_rooms", 2).unwrap();
    let seconds = trajectory.period_secs().unwrap() * 2.0;
    let (world, scanner) = (World::identical_rooms(), ScannerKind::Rotating2d);
    let run = drifting_run(world, scanner, trajectory, (seconds, 1, 2), &config);
    let truth = run.keyframe_truth();
    let slam = run.slam();
    let room = |i: usize| (truth[i].translation.x / IDENTICAL_ROOM_WIDTH_M).floor() as i64;
    let (mut wrong_room, mut wrong_room_accepted, mut false_matches) = (0, 0, 0);
    let mut false_refused = Vec::new();
    for attempt in slam.loop_attempts() {
        let other_room = room(attempt.from) != room(attempt.to);
        wrong_room += other_room as usize;
        wrong_room_accepted += (other_room && attempt.outcome.is_ok()) as usize;
        if let Some(z) = attempt.registered
            && is_false(&truth, attempt.from, attempt.to, &z)
        {
            false_matches += 1;
            if let Err(why) = attempt.outcome {
                false_refused.push(why.to_string());
            }
        }
    }
    let report = LoopReport::new(slam, &truth);
    let worst = (super::truth::active_loops(slam).iter())
        .map(|(from, to, z)| loop_error(&truth, *from, *to, z))
        .fold((0.0f64, 0.0f64), |(m, d), (em, ed)| (m.max(em), d.max(ed)));
    let ego = run.summary.outputs.metrics.ate_rmse_m.unwrap();
    let metrics = run.summary.slam.as_ref().unwrap();
    let slam_ate = metrics.accuracy.ate_rmse_m.unwrap();
    println!(
        "identical rooms: {:.0} s, wall {:.1} s; ego ATE {ego:.3} m, slam ATE {slam_ate:.3} m; \
         {} keyframes, {} optimisations ({:.1} ms total, {:.1} ms max), mean map entropy {:.3} \
         (odometry-only {:.3}); \
         {} candidates, {wrong_room} from another room ({wrong_room_accepted} accepted, \
         correct), {false_matches} registrations disagreeing with the truth ({} refused: \
         {false_refused:?}; switched off in all: {}); accepted {}, rejected {}; worst active \
         loop error {:.3} m / {:.2}°; {report:?}",
        run.summary.sensor_secs,
        run.wall_secs,
        metrics.stats.keyframes,
        metrics.stats.optimisations,
        metrics.stats.optimisation_ms_total,
        metrics.stats.optimisation_ms_max,
        metrics.map_quality.unwrap().mean_map_entropy,
        metrics.odometry_map_quality.unwrap().mean_map_entropy,
        metrics.stats.loop_candidates,
        false_refused.len(),
        metrics.stats.loop_closures_switched_off,
        metrics.stats.loop_closures_accepted,
        metrics.stats.loop_closures_rejected,
        worst.0,
        worst.1,
    );
    assert!(
        wrong_room >= 10,
        "{wrong_room} candidates from another room"
    );
    assert_eq!(report.false_active_loops, 0, "{report:?}");
    assert!(report.active_loops >= 5, "{report:?}");
    assert!(report.regions > 0, "{report:?}");
    assert_eq!(report.regions_closed, report.regions, "{report:?}");
    assert!(
        slam_ate <= ego,
        "slam ATE {slam_ate:.3} m > egocentric {ego:.3} m"
    );
}

/// Global registration of loop candidates under large drift (issue 17, deliver 2): `egomap sim
/// --seconds 60 --seed 1` (the default prior: 0.5°/s of yaw drift, 30° over the flight) mapped
/// at the prior with 2 s keyframes, without odometry registration and with a drift model that
/// admits the prior's drift (4 %, 0.5°/m). The first return lies ~22° off in the estimate,
/// beyond the local registration's 15°: without the global registration no loop closes; with
/// it the first closure comes from it, the estimate is back within local reach and the graph's
/// ATE falls well below the egocentric one, with no false loop.
#[test]
fn slam_closes_loops_by_global_registration_when_drift_is_large() {
    let sim = DatasetOptions {
        seconds: 60.0,
        seed: 1,
        ..DatasetOptions::default()
    }
    .simulation()
    .unwrap();
    let run = |global: bool| {
        let mut config = Config::default();
        config.slam.keyframe_window_secs = 2.0;
        config.slam.odometry_registration = false;
        config.slam.odometry_sigma_fraction = 0.04;
        config.slam.odometry_sigma_deg_per_m = 0.5;
        config.slam.loop_global_registration = global;
        let dir = tempfile::tempdir().unwrap();
        let mut options = options(dir.path());
        options.no_registration = true;
        SimRun::new(&sim, 60.0, 1, &options, &config)
    };
    let (local, global) = (run(false), run(true));
    let figures = |run: &SimRun| {
        let metrics = run.summary.slam.as_ref().unwrap();
        let ego = run.summary.outputs.metrics.ate_rmse_m.unwrap();
        (
            ego,
            metrics.accuracy.ate_rmse_m.unwrap(),
            metrics.stats.clone(),
        )
    };
    let (ego, local_ate, local_stats) = figures(&local);
    let (_, global_ate, stats) = figures(&global);
    println!(
        "large drift: ego ATE {ego:.3} m; local only {local_ate:.3} m ({} loops); with global \
         registration {global_ate:.3} m ({} loops, {} global of {} tried, {:.0} ms)",
        local_stats.loop_closures_accepted,
        stats.loop_closures_accepted,
        stats.loop_closures_global,
        stats.loop_global_registrations,
        stats.loop_global_registration_ms_total
    );
    assert_eq!(local_stats.loop_global_registrations, 0);
    assert!(local_ate > 0.5, "local only: {local_ate:.3} m");
    assert!(stats.loop_closures_global >= 1, "{stats:?}");
    assert!(
        global_ate < 0.2 && global_ate < ego / 4.0,
        "{global_ate:.3} m vs {ego:.3} m"
    );
    let truth = global.keyframe_truth();
    for (from, to, z) in super::truth::active_loops(global.slam()) {
        assert!(!is_false(&truth, from, to, &z), "false loop {from} → {to}");
    }
}
