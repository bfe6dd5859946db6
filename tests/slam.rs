//! The allocentric layer (issue 17): keyframes, loop closures and the pose graph through the
//! offline runner, on simulated flights that return through the rooms they started in.

use std::f64::consts::PI;

use egomap::Config;
use egomap::app::{RunOptions, RunSummary};
use egomap::math::Pose;
use egomap::sim::{OdometryModel, ScannerKind, ScannerModel, Simulation, Trajectory, World};
use egomap::slam::{Keyframe, KeyframeError, Slam, SlamError};
use nalgebra::{Matrix6, Vector3};

mod long_runs;
mod truth;

/// The indoor flight for `loops` periods, scans with the odometry prior of `odometry`.
fn indoor_run(
    odometry: OdometryModel,
    loops: f64,
    options: &RunOptions,
    config: &Config,
) -> RunSummary {
    let trajectory = Trajectory::mav_flight("indoor", 3).unwrap();
    let seconds = trajectory.period_secs().unwrap() * loops;
    let sim = Simulation::new(
        World::indoor(),
        ScannerModel::new(ScannerKind::Rotating2d),
        trajectory,
        odometry,
        3,
    );
    truth::SimRun::new(&sim, seconds, 1, options, config).summary
}

/// The pixels of a PNG file, decoded: width, height and RGB per pixel.
fn rgb_pixels(path: &std::path::Path) -> (u32, u32, Vec<[u8; 3]>) {
    let file = std::fs::File::open(path).unwrap();
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap();
    let mut bytes = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut bytes).unwrap();
    assert_eq!(info.bit_depth, png::BitDepth::Eight, "{}", path.display());
    let channels = info.color_type.samples();
    assert!(channels >= 3, "{:?}", info.color_type);
    let pixels = bytes[..info.buffer_size()]
        .chunks_exact(channels)
        .map(|p| [p[0], p[1], p[2]])
        .collect();
    (info.width, info.height, pixels)
}

/// How often the points' colours (the height scale, [`egomap::plot::turbo`]) and the
/// egocentric path's colour appear in `map_global.png` left of its colour bar.
fn global_map_colours(path: &std::path::Path) -> (usize, usize) {
    let (width, height, pixels) = rgb_pixels(path);
    assert_eq!((width, height), (1100, 1000), "map_global.png's size");
    let palette: std::collections::HashSet<[u8; 3]> = (0..=10_000)
        .map(|k| egomap::plot::turbo(k as f64, 0.0, 10_000.0))
        .map(|c| [c.0, c.1, c.2])
        .collect();
    let egocentric = egomap::plot::EGOCENTRIC_PATH;
    let bar_px = 120;
    let map_area = pixels
        .iter()
        .enumerate()
        .filter(|(i, _)| (*i as u32 % width) < width - bar_px)
        .map(|(_, p)| p);
    map_area.fold((0, 0), |(points, path), p| {
        let is_path = *p == [egocentric.0, egocentric.1, egocentric.2];
        (
            points + palette.contains(p) as usize,
            path + is_path as usize,
        )
    })
}

fn options(dir: &std::path::Path) -> RunOptions {
    let mut options = RunOptions::new(dir);
    options.slam = true;
    #[cfg(feature = "mcap")]
    {
        options.record = false;
    }
    options
}

/// Mapping at a drifting odometry prior (2 % scale, 0.1°/s yaw) drifts by decimetres over a
/// flight that returns through its rooms; the loop closures of the allocentric layer pull the
/// optimised trajectory back: its ATE is lower than the egocentric one's.
#[test]
fn slam_trajectory_beats_the_drifting_egocentric_one_on_a_returning_flight() {
    let dir = tempfile::tempdir().unwrap();
    let mut options = options(dir.path());
    options.no_registration = true;
    #[cfg(feature = "mcap")]
    {
        options.record = true;
    }
    let odometry = OdometryModel {
        yaw_drift_rad_per_s: 0.1 * PI / 180.0,
        ..OdometryModel::default()
    };
    let summary = indoor_run(odometry, 1.3, &options, &Config::default());
    // recording.mcap carries every optimised trajectory, ours and Foxglove's.
    #[cfg(feature = "mcap")]
    {
        let stats = summary.recording.as_ref().expect("a recording");
        let optimisations = summary.slam.as_ref().unwrap().stats.optimisations as u64;
        assert!(optimisations >= 2, "{optimisations}");
        for topic in ["/egomap/global/trajectory", "/foxglove/global/trajectory"] {
            assert_eq!(stats.messages.get(topic), Some(&optimisations), "{topic}");
        }
        let path = dir.path().join("recording.mcap");
        let bytes = std::fs::read(&path).unwrap();
        let last_on = |topic: &str| {
            (mcap::MessageStream::new(&bytes).unwrap())
                .map(Result::unwrap)
                .filter(|m| m.channel.topic == topic)
                .last()
                .unwrap()
        };
        let last = last_on("/egomap/global/trajectory");
        let last =
            <egomap::wire::proto::GlobalTrajectory as prost::Message>::decode(&*last.data).unwrap();
        assert_eq!(last.optimisations, optimisations);
        assert_eq!(
            last.keyframes.len(),
            summary.slam.as_ref().unwrap().stats.keyframes
        );
        // ...and the global map, once per map period and at the end, as the live view's cloud.
        let maps = stats.messages.get("/foxglove/global/map").copied();
        assert!(maps.is_some_and(|n| n >= 2), "{maps:?}");
        let last = last_on("/foxglove/global/map");
        assert_eq!(
            last.channel.schema.as_ref().unwrap().name,
            "foxglove.PointCloud"
        );
        let cloud =
            <::foxglove::messages::PointCloud as prost::Message>::decode(&*last.data).unwrap();
        let points = cloud.data.len() / cloud.point_stride as usize;
        assert!(points > 1000, "{points} points in the last global map");
    }
    let ego = summary.outputs.metrics.ate_rmse_m.unwrap();
    let slam = summary.slam.as_ref().unwrap();
    println!("ego ATE {ego:.3} m, slam {slam:?}");
    let slam_ate = slam.accuracy.ate_rmse_m.unwrap();
    assert!(slam.stats.loop_closures_accepted >= 1, "{slam:?}");
    assert!(
        slam_ate < ego,
        "slam ATE {slam_ate:.3} m ≥ egocentric {ego:.3} m"
    );
    let (map, odometry_map) = (
        slam.map_quality.unwrap(),
        slam.odometry_map_quality.unwrap(),
    );
    assert!(
        map.mean_map_entropy < odometry_map.mean_map_entropy,
        "mean map entropy {map:?} vs without the graph {odometry_map:?}"
    );
    let text = std::fs::read_to_string(dir.path().join("trajectory_slam.tum")).unwrap();
    let poses = text.lines().filter(|l| !l.starts_with('#')).count();
    assert_eq!(poses, summary.trajectory.len());
    // map_global.png: the global map's points in their height colours, under the optimised
    // trajectory and the drifted egocentric one (visible beside it); the summary names it.
    let (point_pixels, egocentric_pixels) = global_map_colours(&dir.path().join("map_global.png"));
    assert!(point_pixels > 10_000, "{point_pixels} pixels of points");
    assert!(
        egocentric_pixels > 50,
        "{egocentric_pixels} pixels of the egocentric path"
    );
    assert!(summary.to_string().contains("map_global.png"), "{summary}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("metrics.json")).unwrap())
            .unwrap();
    let section = &json["slam"];
    for key in [
        "keyframes",
        "edges",
        "loop_closures_accepted",
        "loop_closures_rejected",
        "optimisation_ms_total",
        "ate_rmse_m",
        "rpe_trans_median_m",
        "rpe_rot_median_deg",
        "rpe_trans_rmse_m",
        "map_quality",
    ] {
        assert!(
            !section[key].is_null(),
            "metrics.json slam.{key} missing: {section}"
        );
    }
}

/// With registration (the normal egocentric pipeline, which hardly drifts indoors) the layer
/// must not make the trajectory worse.
#[test]
fn slam_keeps_an_accurate_egocentric_trajectory_accurate() {
    let dir = tempfile::tempdir().unwrap();
    // A height slice above the building: map_global.png shows the paths and no point.
    let options = RunOptions {
        map_slice: Some((50.0, 51.0)),
        ..options(dir.path())
    };
    let summary = indoor_run(OdometryModel::default(), 1.2, &options, &Config::default());
    let (point_pixels, _) = global_map_colours(&dir.path().join("map_global.png"));
    assert_eq!(point_pixels, 0, "points outside the slice drawn");
    let ego = summary.outputs.metrics.ate_rmse_m.unwrap();
    let slam = summary.slam.as_ref().unwrap();
    println!("ego ATE {ego:.3} m, slam {slam:?}");
    let slam_ate = slam.accuracy.ate_rmse_m.unwrap();
    assert!(slam.stats.keyframes > 10, "{slam:?}");
    assert!(
        slam_ate < ego + 0.02,
        "slam ATE {slam_ate:.3} m vs egocentric {ego:.3} m"
    );
}

/// Points on the walls, floor and ceiling of a box room `[0, size]` (its frame), every 5 cm.
fn room(size: [f64; 3]) -> Vec<Vector3<f32>> {
    let mut points = Vec::new();
    let step = 0.05;
    let n = |l: f64| (l / step) as usize;
    for axis in 0..3 {
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        for side in [0.0, size[axis]] {
            for i in 0..=n(size[u]) {
                for j in 0..=n(size[v]) {
                    let mut p = [0.0; 3];
                    p[axis] = side;
                    p[u] = i as f64 * step;
                    p[v] = j as f64 * step;
                    points.push(Vector3::new(p[0] as f32, p[1] as f32, p[2] as f32));
                }
            }
        }
    }
    points
}

fn slam() -> Slam {
    let config = Config::default();
    Slam::new(&config.slam, &config.map, &config.registration).unwrap()
}

fn at(x: f64, y: f64) -> Pose {
    Pose::translation(x, y, 0.0)
}

/// Shifts points (a keyframe at `-offset` sees the room at `+offset`).
fn shifted(points: &[Vector3<f32>], offset: Vector3<f32>) -> Vec<Vector3<f32>> {
    points.iter().map(|p| p + offset).collect()
}

#[test]
fn bad_keyframes_are_rejected_and_counted_and_leave_the_graph_alone() {
    let mut slam = slam();
    let points = room([6.0, 4.0, 3.0]);
    let cov = Matrix6::identity() * 1e-4;
    let good = Keyframe::from_points(0.0, at(0.0, 0.0), cov, points.clone(), 1).unwrap();
    slam.add_keyframe(good).unwrap();
    let few = Keyframe {
        points_in_keyframe: points[..10].to_vec(),
        ..slam.keyframes()[0].clone()
    };
    assert!(matches!(
        slam.add_keyframe(few),
        Err(SlamError::Keyframe(KeyframeError::TooFewPoints { .. }))
    ));
    let mut nan_cov = cov;
    nan_cov[(4, 2)] = f64::NAN;
    let nan = Keyframe {
        covariance: nan_cov,
        stamp_secs: 1.0,
        ..slam.keyframes()[0].clone()
    };
    assert!(matches!(
        slam.add_keyframe(nan),
        Err(SlamError::Keyframe(KeyframeError::NanCovariance))
    ));
    let mut bad_pose = slam.keyframes()[0].clone();
    bad_pose.world_from_keyframe.translation.vector.y = f64::INFINITY;
    assert!(slam.add_keyframe(bad_pose).is_err());
    let stats = slam.stats();
    assert_eq!(
        (stats.keyframes, stats.keyframes_rejected, stats.edges),
        (1, 3, 0)
    );
    slam.graph().assert_well_formed();
    // An infinite covariance ("unknown", as for odometry poses) is not bad input.
    let unknown = Keyframe {
        covariance: Matrix6::from_element(f64::INFINITY),
        world_from_keyframe: at(0.5, 0.0),
        stamp_secs: 2.0,
        ..slam.keyframes()[0].clone()
    };
    slam.add_keyframe(unknown).unwrap();
    assert_eq!(slam.stats().edges, 1);
    slam.graph().assert_well_formed();
}

#[test]
fn loop_candidate_from_a_different_place_is_rejected_and_counted() {
    let mut slam = slam();
    let cov = Matrix6::identity() * 1e-4;
    let a = room([6.0, 4.0, 3.0]);
    let b = room([3.0, 9.0, 2.4]);
    let centre = Vector3::new(-1.5f32, -1.5, -1.2);
    slam.add_keyframe(
        Keyframe::from_points(0.0, at(0.0, 0.0), cov, shifted(&a, centre), 1).unwrap(),
    )
    .unwrap();
    slam.add_keyframe(
        Keyframe::from_points(1.0, at(0.5, 0.0), cov, shifted(&b, centre), 1).unwrap(),
    )
    .unwrap();
    let edges = slam.stats().edges;
    assert!(slam.try_loop(0, 1).is_err());
    let stats = slam.stats();
    assert_eq!(
        (stats.loop_candidates, stats.loop_closures_rejected),
        (1, 1)
    );
    assert_eq!(stats.edges, edges);
    // The same room seen from nearby closes.
    slam.add_keyframe(
        Keyframe::from_points(
            2.0,
            at(0.5, 0.3),
            cov,
            shifted(&a, centre - Vector3::new(0.5f32, 0.3, 0.0)),
            1,
        )
        .unwrap(),
    )
    .unwrap();
    slam.try_loop(0, 2).unwrap();
    assert_eq!(slam.stats().loop_closures_accepted, 1);
}

#[test]
fn memory_stays_within_the_configured_budget() {
    let mut config = Config::default().slam;
    config.max_points_total = 60_000;
    config.min_keyframe_points = 1000;
    let c = Config::default();
    let mut slam = Slam::new(&config, &c.map, &c.registration).unwrap();
    let points = room([6.0, 4.0, 3.0]);
    assert!(points.len() > 20_000);
    for k in 0..12 {
        let kf = Keyframe::from_points(
            k as f64,
            at(k as f64, 0.0),
            Matrix6::identity(),
            points.clone(),
            1000,
        )
        .unwrap();
        slam.add_keyframe(kf).unwrap();
        assert!(slam.stats().points_in_memory <= config.max_points_total);
    }
    let stats = slam.stats();
    assert_eq!(stats.keyframes, 12);
    assert!(stats.keyframes_thinned > 0);
    assert_eq!(slam.keyframes()[11].points_in_keyframe.len(), points.len());
}

/// Re-registration after an optimisation (issue 17, deliver 3). Five keyframes along a room,
/// their poses an odometry prior that puts the middle one 8 cm off: the registrations of its
/// two odometry edges are refused (beyond 3σ of the drift model) and keep the prior. Four loops
/// to the middle keyframe pull it towards the truth; re-registering from that estimate then
/// verifies, replaces both odometry edges and the graph settles on the truth. Without the
/// re-registration (`refine_rounds = 0`) the keyframes stay centimetres off.
#[test]
fn reregistration_after_an_optimisation_corrects_edges_from_a_bad_guess() {
    let run = |refine_rounds: usize| {
        let mut config = Config::default();
        config.slam.refine_rounds = refine_rounds;
        let mut slam = Slam::new(&config.slam, &config.map, &config.registration).unwrap();
        let a = room([6.0, 4.0, 3.0]);
        let centre = Vector3::new(-1.5f32, -1.5, -1.2);
        let unknown = Matrix6::from_element(f64::INFINITY);
        for i in 0..5 {
            let x = 0.5 * i as f64;
            let prior_y = if i == 2 { 0.08 } else { 0.0 };
            let points = shifted(&a, centre - Vector3::new(x as f32, 0.0, 0.0));
            let keyframe = Keyframe::from_points(i as f64, at(x, prior_y), unknown, points, 1);
            slam.add_keyframe(keyframe.unwrap()).unwrap();
        }
        assert_eq!(slam.stats().odometry_edges_registered, 2);
        for (from, to) in [(0, 2), (2, 4), (1, 2), (2, 3)] {
            slam.try_loop(from, to).unwrap();
        }
        slam.optimise().unwrap();
        slam.graph().assert_well_formed();
        let off_m = (slam.keyframe_poses().iter().enumerate())
            .map(|(i, p)| {
                (p.translation.vector - at(0.5 * i as f64, 0.0).translation.vector).norm()
            })
            .fold(0.0, f64::max);
        (off_m, slam.stats())
    };
    let (off_once, once) = run(0);
    let (off_refined, refined) = run(2);
    println!(
        "keyframes off the truth by at most {:.4} m registered once, {:.4} m re-registered \
         ({} rounds, {} edges re-registered, {} replaced, {:.1} ms)",
        off_once,
        off_refined,
        refined.refine_rounds,
        refined.edges_reregistered,
        refined.edges_remeasured,
        refined.reregistration_ms_total
    );
    assert_eq!((once.refine_rounds, once.edges_reregistered), (0, 0));
    assert!(off_once > 0.01, "registered once: {off_once:.4} m off");
    assert!(refined.edges_remeasured >= 2, "{refined:?}");
    assert!(off_refined < 0.005, "re-registered: {off_refined:.4} m off");
}
