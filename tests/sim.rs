//! Acceptance tests of the simulator (issue 3, item 1).

use std::f64::consts::PI;

use egomap::math::{Pose, Twist};
use egomap::sim::{
    DatasetFormat, DatasetOptions, OdometryModel, OrientedBox, Plane, Platform, ScannerKind,
    ScannerModel, Shape, SimFrame, Simulation, Trajectory, World,
};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(x, y, z)
}

fn noiseless(kind: ScannerKind) -> ScannerModel {
    ScannerModel {
        range_noise_sigma_m: 0.0,
        dropout_probability: 0.0,
        ..ScannerModel::new(kind)
    }
}

fn static_sim(world: World, scanner: ScannerModel, pose: Pose, seed: u64) -> Simulation {
    let odom = OdometryModel::default();
    Simulation::new(world, scanner, Trajectory::stationary(pose), odom, seed)
}

/// A closed room 20 m on a side around the origin: every beam hits a wall.
fn closed_room() -> World {
    let inside = OrientedBox::axis_aligned(v(-10.0, -10.0, -10.0), v(10.0, 10.0, 10.0));
    World::from_shapes("room", [Shape::Box(inside)])
}

fn at(x: f64, y: f64, z: f64) -> Pose {
    Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity())
}

fn position(p: &egomap::ScanPoint) -> Vector3<f64> {
    p.position.cast::<f64>()
}

#[test]
fn rotating_scanner_gives_21600_beams_per_half_rotation_with_9_degree_lines() {
    let sim = static_sim(
        closed_room(),
        ScannerModel::new(ScannerKind::Rotating2d),
        at(0.0, 0.0, 0.0),
        1,
    );
    let frame = sim.scan_at(0.0, 0);
    let (points, misses) = (frame.scan.points.len(), frame.scan.no_returns.len());
    assert_eq!(
        points + misses,
        21_600,
        "one beam per step of 20 lines × 1080"
    );
    assert!(
        (21_300..21_600).contains(&points),
        "0.5 % dropouts: {points} points"
    );
    assert!((ScannerModel::new(ScannerKind::Rotating2d).scan_period_secs() - 0.5).abs() < 1e-12);
    // Each line is a plane through the rotation (x) axis. Take the beam of each line that
    // points nearest to straight "down" in the laser plane (θ ≈ −90°, the first half of the
    // line): its direction is (0, −cos α, −sin α) with α the unit's angle at that instant.
    let line_secs = 1.0 / 40.0;
    let mut angle = Vec::new();
    for ring in 0..20u16 {
        let first_half = |p: &&egomap::ScanPoint| {
            p.ring == ring
                && (p.time_offset_secs as f64 - ring as f64 * line_secs)
                    < line_secs * 540.0 / 1440.0
        };
        let p = frame
            .scan
            .points
            .iter()
            .filter(first_half)
            .min_by(|a, b| {
                let across = |p: &egomap::ScanPoint| (p.position.x / p.position.norm()).abs();
                across(a).total_cmp(&across(b))
            })
            .unwrap();
        angle.push((-p.position.z as f64).atan2(-p.position.y as f64));
    }
    for pair in angle.windows(2) {
        let step = (pair[1] - pair[0]).rem_euclid(2.0 * PI).to_degrees();
        assert!((step - 9.0).abs() < 0.05, "line spacing {step}°");
    }
    let sweep = (angle[19] - angle[0]).rem_euclid(2.0 * PI).to_degrees();
    assert!(
        (sweep - 171.0).abs() < 0.1,
        "20 lines span {sweep}° (+9° = half a turn)"
    );
}

#[test]
fn raycast_matches_the_analytic_intersections() {
    let wall = Plane::new(v(-1.0, 0.0, 0.0), v(5.0, 0.0, 0.0));
    let block = OrientedBox::axis_aligned(v(3.0, 2.0, -1.0), v(4.0, 4.0, 1.0));
    let diamond = OrientedBox::new(
        v(0.0, 10.0, 0.0),
        v(1.0, 1.0, 1.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), PI / 4.0),
    );
    let pillar = egomap::sim::Cylinder::vertical(v(0.0, -6.0, -5.0), 1.0, 10.0);
    let ball = egomap::sim::Sphere {
        center: v(0.0, 0.0, 7.0),
        radius: 2.0,
    };
    let world = World::from_shapes(
        "test",
        [
            Shape::Plane(wall),
            Shape::Box(block),
            Shape::Box(diamond),
            Shape::Cylinder(pillar),
            Shape::Sphere(ball),
        ],
    );
    let o = Vector3::zeros();
    let cast = |d: Vector3<f64>| world.raycast(&o, &d, 100.0, 0.0);
    let cases = [
        (v(1.0, 0.0, 0.0), Some(5.0)),
        (v(1.0, 0.4, 0.0), Some(5.0 * 1.16f64.sqrt())),
        (v(1.0, 0.75, 0.0), Some(3.0 * 1.25)),
        (v(0.0, 1.0, 0.0), Some(10.0 - 2f64.sqrt())),
        (v(0.0, -1.0, 0.0), Some(5.0)),
        (v(0.0, 0.0, 1.0), Some(5.0)),
        (v(0.0, 0.0, -1.0), None),
        (v(-1.0, 0.0, 0.0), None),
    ];
    for (d, expected) in cases {
        match (cast(d), expected) {
            (Some(t), Some(e)) => assert!((t - e).abs() < 1e-9, "{d:?}: {t} vs {e}"),
            (got, e) => assert_eq!(got, e, "{d:?}"),
        }
    }
    assert_eq!(
        world.raycast(&o, &v(1.0, 0.0, 0.0), 4.0, 0.0),
        None,
        "beyond max range"
    );
}

#[test]
fn scan_points_lie_on_the_plane_and_box_in_front_of_the_sensor() {
    let wall = Plane::new(v(-1.0, 0.0, 0.0), v(6.0, 0.0, 0.0));
    let block = OrientedBox::axis_aligned(v(3.0, -1.0, -1.0), v(4.0, 1.0, 0.5));
    let world = World::from_shapes("test", [Shape::Plane(wall), Shape::Box(block)]);
    let sim = static_sim(world, noiseless(ScannerKind::Vlp16), at(0.0, 0.0, 0.0), 0);
    let frame = sim.scan_at(0.0, 0);
    let (mut on_wall, mut on_block) = (0, 0);
    for p in &frame.scan.points {
        let q = position(p);
        // Only the box's front face (x = 3) faces the sensor.
        let in_front_face = q.y.abs() <= 1.0 + 1e-4 && (-1.0 - 1e-4..=0.5 + 1e-4).contains(&q.z);
        if (q.x - 6.0).abs() < 1e-5 {
            on_wall += 1;
        } else if (q.x - 3.0).abs() < 1e-5 && in_front_face {
            on_block += 1;
        } else {
            panic!("point {q:?} is on neither surface");
        }
    }
    // Half the turn looks away from the wall, so about half the beams return nothing.
    assert!(
        on_wall > 10_000 && on_block > 300,
        "{on_wall} on the wall, {on_block} on the box"
    );
    assert_eq!(
        frame.scan.points.len() + frame.scan.no_returns.len(),
        16 * 1800
    );
}

#[test]
fn static_scans_repeat_for_a_seed_and_differ_between_seeds() {
    let pose = at(4.0, 6.0, 1.3);
    let scan = |seed| {
        let scanner = ScannerModel::new(ScannerKind::Rotating2d);
        static_sim(World::indoor(), scanner, pose, seed)
            .scan_at(0.0, 0)
            .scan
    };
    assert_eq!(scan(5), scan(5));
    let (a, b) = (scan(5), scan(6));
    assert_ne!(a, b);
    assert!((a.points.len() as f64 - b.points.len() as f64).abs() < 200.0);
}

#[test]
fn frames_are_ordered_and_carry_ground_truth_and_odometry() {
    let sim = Simulation::new(
        World::indoor(),
        ScannerModel::new(ScannerKind::Rotating2d),
        Trajectory::mav_flight("indoor", 0).unwrap(),
        OdometryModel::default(),
        0,
    );
    let frames: Vec<SimFrame> = sim.frames(3.0).collect();
    assert_eq!(
        frames.len(),
        6,
        "scans at 0, 0.5, .. 2.5 s end before 3 s (2.5 + 0.494 < 3)"
    );
    for (k, f) in frames.iter().enumerate() {
        assert_eq!(f.scan.seq, k as u64);
        assert!((f.scan.stamp_secs - 0.5 * k as f64).abs() < 1e-12);
        let times: Vec<f32> = f.scan.points.iter().map(|p| p.time_offset_secs).collect();
        assert!(times.windows(2).all(|w| w[0] <= w[1]), "acquisition order");
        let end = f.scan.stamp_secs + sim.scan_duration_secs();
        assert!(f.odom.first().unwrap().stamp_secs <= f.scan.stamp_secs);
        assert!(f.odom.last().unwrap().stamp_secs >= end);
        assert!(
            f.odom
                .windows(2)
                .all(|w| (w[1].stamp_secs - w[0].stamp_secs - 0.02).abs() < 1e-9)
        );
        let gt = sim.trajectory().pose_at(f.scan.stamp_secs);
        assert_eq!(f.gt_world_from_sensor, gt);
    }
}

/// The start pose's range along the point's direction minus the point's range, for points
/// expressed in the start pose's sensor frame.
fn residuals_from_start(
    sim: &Simulation,
    start: &Pose,
    points_in_start: &[Vector3<f64>],
) -> Vec<f64> {
    points_in_start
        .iter()
        .map(|q| {
            let dir = start.rotation * q;
            let range = sim
                .world()
                .raycast(&start.translation.vector, &dir, 30.0, 0.0);
            range.map_or(f64::INFINITY, |r| q.norm() - r)
        })
        .collect()
}

fn fraction_within(residuals: &[f64], bound: f64) -> f64 {
    residuals.iter().filter(|r| r.abs() < bound).count() as f64 / residuals.len() as f64
}

#[test]
fn a_moving_scan_deskewed_with_the_truth_matches_the_static_scan_from_its_start_pose() {
    let sim = Simulation::new(
        World::indoor(),
        ScannerModel::new(ScannerKind::Rotating2d),
        Trajectory::mav_flight("indoor", 3).unwrap(),
        OdometryModel::default(),
        3,
    );
    let traj = sim.trajectory();
    // The scan with the largest motion in the first 40 s (a yaw spin while flying on).
    let motion = |stamp: f64| {
        let rel = traj.pose_at(stamp).inverse() * traj.pose_at(stamp + 0.5);
        rel.rotation.angle() + rel.translation.vector.norm()
    };
    let stamp = (0..80)
        .map(|k| k as f64 * 0.5)
        .max_by(|a, b| motion(*a).total_cmp(&motion(*b)))
        .unwrap();
    let rel = traj.pose_at(stamp).inverse() * traj.pose_at(stamp + 0.5);
    assert!(
        rel.rotation.angle() > 0.4,
        "a fast scan: {}°",
        rel.rotation.angle().to_degrees()
    );
    let frame = sim.scan_at(stamp, 0);
    let start = frame.gt_world_from_sensor;
    let start_inv = start.inverse();
    let deskewed: Vec<Vector3<f64>> = frame
        .scan
        .points
        .iter()
        .map(|p| {
            let start_from_now =
                start_inv * traj.pose_at(frame.scan.stamp_secs + p.time_offset_secs as f64);
            (start_from_now * Point3::from(position(p))).coords
        })
        .collect();
    let raw: Vec<Vector3<f64>> = frame.scan.points.iter().map(position).collect();
    let sigma = sim.scanner().range_noise_sigma_m;
    let fixed = residuals_from_start(&sim, &start, &deskewed);
    let smeared = residuals_from_start(&sim, &start, &raw);
    let (good, bad) = (
        fraction_within(&fixed, 3.0 * sigma),
        fraction_within(&smeared, 3.0 * sigma),
    );
    println!("deskew: {good:.4} of points within 3σ (raw: {bad:.4})");
    assert!(good > 0.95, "deskewed: {good:.3} within 3σ");
    assert!(bad < 0.5, "without deskew: {bad:.3} within 3σ");
    let inliers: Vec<f64> = fixed
        .iter()
        .copied()
        .filter(|r| r.abs() < 3.0 * sigma)
        .collect();
    let rms = (inliers.iter().map(|r| r * r).sum::<f64>() / inliers.len() as f64).sqrt();
    println!("deskew: inlier residual RMS {rms:.4} m (σ {sigma} m)");
    assert!(
        (0.8 * sigma..1.1 * sigma).contains(&rms),
        "residual RMS {rms} vs σ {sigma}"
    );
}

/// Relative motion over `[a, b]` in the frame at `a`.
fn relative(poses: &dyn Fn(f64) -> Pose, a: f64, b: f64) -> Pose {
    poses(a).inverse() * poses(b)
}

#[test]
fn odometry_drifts_by_about_2_percent_of_distance_and_half_a_degree_per_second() {
    let model = OdometryModel::default();
    let sim = Simulation::new(
        World::outdoor(),
        ScannerModel::new(ScannerKind::Vlp16),
        Trajectory::ground_vehicle(2),
        model,
        2,
    );
    let samples = sim.odom_samples(0.0, 30.0);
    let odom = |t: f64| samples[(t * model.rate_hz).round() as usize].odom_from_sensor;
    let truth = |t: f64| sim.trajectory().pose_at(t);
    let mut ratios = Vec::new();
    for k in 0..29 {
        let (a, b) = (k as f64, k as f64 + 1.0);
        let (o, g) = (relative(&odom, a, b), relative(&truth, a, b));
        let error = (o.translation.vector - g.translation.vector).norm();
        ratios.push(error / g.translation.vector.norm());
    }
    ratios.sort_by(f64::total_cmp);
    let median = ratios[ratios.len() / 2];
    println!("odometry: median translation error {median:.4} of distance per 1 s segment");
    assert!(
        (0.018..0.025).contains(&median),
        "median error per metre {median}"
    );
    // The yaw error grows at the bias rate.
    let yaw_error = |t: f64| {
        let e = odom(t) * truth(t).inverse();
        e.rotation.scaled_axis().z
    };
    let rate = (yaw_error(30.0) - yaw_error(0.0)) / 30.0;
    println!("odometry: yaw drift {:.3}°/s", rate.to_degrees());
    let expected = model.yaw_drift_rad_per_s;
    assert!(
        (rate - expected).abs() < 0.2 * expected,
        "yaw drift {rate} rad/s"
    );
}

#[test]
fn odometry_scale_error_is_exactly_the_drift_fraction_on_a_straight_line() {
    let model = OdometryModel {
        drift_fraction: 0.02,
        ..OdometryModel::perfect(50.0)
    };
    let twist = Twist::new(1.5, 0.0, 0.0, 0.0, 0.0, 0.0);
    let traj = Trajectory::constant_velocity(at(1.0, 2.0, 3.0), twist);
    let sim = Simulation::new(closed_room(), noiseless(ScannerKind::Vlp16), traj, model, 0);
    let last = sim.odom_samples(10.0, 10.0)[0];
    let start = sim.odom_samples(0.0, 0.0)[0].odom_from_sensor;
    let travelled = (start.inverse() * last.odom_from_sensor).translation.vector;
    assert!(
        (travelled - v(15.0 * 1.02, 0.0, 0.0)).norm() < 1e-9,
        "{travelled:?}"
    );
}

/// Directions towards the 26 neighbours of a cube cell.
fn around() -> Vec<Vector3<f64>> {
    let mut dirs = Vec::new();
    for x in -1..=1 {
        for y in -1..=1 {
            for z in -1..=1 {
                if (x, y, z) != (0, 0, 0) {
                    dirs.push(v(x as f64, y as f64, z as f64).normalize());
                }
            }
        }
    }
    dirs
}

/// Walks the trajectory for one loop and checks it never enters or grazes an obstacle.
fn assert_in_free_space(world: &World, traj: &Trajectory, clearance_m: f64) {
    let period = traj.period_secs().unwrap();
    let dt = 0.02;
    let dirs = around();
    for k in 0..(period / dt).ceil() as usize {
        let t = k as f64 * dt;
        let (p, q) = (
            traj.pose_at(t).translation.vector,
            traj.pose_at(t + dt).translation.vector,
        );
        assert!(
            !world.contains(&p, t),
            "{} at t = {t}: inside an obstacle at {p:?}",
            world.name()
        );
        let step = q - p;
        if step.norm() > 0.0 {
            let hit = world.raycast(&p, &step, step.norm(), t);
            assert!(
                hit.is_none(),
                "{} at t = {t}: the path crosses a surface at {p:?}",
                world.name()
            );
        }
        for d in &dirs {
            let near = world.raycast(&p, d, clearance_m, t);
            assert!(
                near.is_none(),
                "{} at t = {t}: {near:?} m from an obstacle at {p:?}",
                world.name()
            );
        }
    }
}

#[test]
fn flights_and_drives_stay_in_free_space() {
    for name in World::NAMES {
        let world = World::by_name(name).unwrap();
        for seed in 0..3 {
            assert_in_free_space(&world, &Trajectory::mav_flight(name, seed).unwrap(), 0.3);
        }
    }
    for seed in 0..3 {
        assert_in_free_space(&World::outdoor(), &Trajectory::ground_vehicle(seed), 0.3);
    }
    for name in ["indoor", "mixed"] {
        let world = World::by_name(name).unwrap().with_walking_people();
        assert_in_free_space(&world, &Trajectory::mav_flight(name, 0).unwrap(), 0.3);
    }
}

#[test]
fn flights_move_like_a_multicopter() {
    for name in World::NAMES {
        let traj = Trajectory::mav_flight(name, 1).unwrap();
        let dt = 0.01;
        let (mut max_yaw_rate, mut max_accel, mut hover_time) = (0.0f64, 0.0f64, 0.0);
        let steps = (traj.period_secs().unwrap() / dt) as usize;
        for k in 1..steps {
            let t = k as f64 * dt;
            let (a, b, c) = (traj.pose_at(t - dt), traj.pose_at(t), traj.pose_at(t + dt));
            let yaw_rate = (c.rotation * b.rotation.inverse()).scaled_axis().z / dt;
            max_yaw_rate = max_yaw_rate.max(yaw_rate.abs());
            let (pa, pb, pc) = (
                a.translation.vector,
                b.translation.vector,
                c.translation.vector,
            );
            max_accel = max_accel.max(((pc - 2.0 * pb + pa) / (dt * dt)).norm());
            if (pc - pb).norm() / dt < 1e-6 {
                hover_time += dt;
            }
        }
        let yaw_deg = max_yaw_rate.to_degrees();
        println!(
            "{name}: max yaw rate {yaw_deg:.1}°/s, max acceleration {max_accel:.2} m/s², hover {hover_time:.1} s"
        );
        assert!(
            (60.0..=91.0).contains(&yaw_deg),
            "{name}: max yaw rate {yaw_deg}°/s"
        );
        assert!(max_accel < 4.0, "{name}: max acceleration {max_accel} m/s²");
        assert!(hover_time > 1.0, "{name}: hovers {hover_time} s per loop");
    }
}

#[test]
fn spinning_lidars_have_their_rings_and_columns() {
    let car = Trajectory::ground_vehicle(0);
    for (kind, rings, columns) in [
        (ScannerKind::Vlp16, 16, 1800),
        (ScannerKind::Os1_64, 64, 1024),
    ] {
        let sim = Simulation::new(
            World::outdoor(),
            ScannerModel::new(kind),
            car.clone(),
            OdometryModel::default(),
            0,
        );
        let frame = sim.scan_at(1.0, 10);
        let scan = &frame.scan;
        assert_eq!(
            scan.points.len() + scan.no_returns.len(),
            rings * columns,
            "{kind}"
        );
        assert!(scan.points.iter().all(|p| (p.ring as usize) < rings));
        assert!(
            scan.points.len() > rings * columns / 3,
            "{kind}: {} returns",
            scan.points.len()
        );
        assert!((sim.scanner().scan_period_secs() - 0.1).abs() < 1e-12);
        let duration = sim.scan_duration_secs();
        assert!((duration - 0.1 * (columns - 1) as f64 / columns as f64).abs() < 1e-9);
    }
}

#[test]
fn moving_obstacles_move() {
    let mut world = World::from_shapes("empty", []);
    world.add_moving(egomap::sim::MovingObstacle {
        shape: Shape::Box(OrientedBox::axis_aligned(
            v(4.0, -1.0, -1.0),
            v(5.0, 1.0, 1.0),
        )),
        amplitude: v(2.0, 0.0, 0.0),
        period_secs: 4.0,
        reflectivity: 0.5,
    });
    let cast = |t: f64| world.raycast(&Vector3::zeros(), &v(1.0, 0.0, 0.0), 50.0, t);
    assert!((cast(0.0).unwrap() - 4.0).abs() < 1e-9);
    assert!((cast(1.0).unwrap() - 6.0).abs() < 1e-9);
    assert!((cast(3.0).unwrap() - 2.0).abs() < 1e-9);
}

#[test]
fn mixed_pixels_put_ranges_between_surfaces_at_edges() {
    let near = OrientedBox::axis_aligned(v(3.0, -20.0, -20.0), v(3.5, 0.0, 20.0));
    let far = Plane::new(v(-1.0, 0.0, 0.0), v(8.0, 0.0, 0.0));
    let world = World::from_shapes("edge", [Shape::Box(near), Shape::Plane(far)]);
    let scanner = ScannerModel {
        mixed_pixel_probability: 1.0,
        beam_divergence_rad: 0.01,
        ..noiseless(ScannerKind::Vlp16)
    };
    let frame = static_sim(world, scanner, at(0.0, 0.0, 0.0), 0).scan_at(0.0, 0);
    let between = frame
        .scan
        .points
        .iter()
        .filter(|p| (3.05..7.95).contains(&p.position.x))
        .count();
    assert!(between >= 8, "{between} mixed pixels");
    let off = static_sim(
        closed_room(),
        noiseless(ScannerKind::Vlp16),
        at(0.0, 0.0, 0.0),
        0,
    );
    assert!(
        off.scan_at(0.0, 0)
            .scan
            .points
            .iter()
            .all(|p| p.position.amax() > 9.99)
    );
}

#[test]
fn dataset_folder_has_frames_ground_truth_and_odometry() {
    let out = std::env::temp_dir().join(format!("egomap-sim-test-{}", std::process::id()));
    let options = DatasetOptions {
        seconds: 2.0,
        seed: 4,
        ..DatasetOptions::default()
    };
    let summary = egomap::sim::write_dataset(&out, &options).unwrap();
    assert_eq!(
        summary.frames, 4,
        "scans at 0, 0.5, 1, 1.5 s end before 2 s"
    );
    let gt = std::fs::read_to_string(out.join("gt.tum")).unwrap();
    let data = |text: &str| text.lines().filter(|l| !l.starts_with('#')).count();
    assert_eq!(data(&gt), 4);
    let rows = gt.lines().filter(|l| !l.starts_with('#'));
    assert!(rows.clone().all(|l| l.split_whitespace().count() == 8));
    let odom = std::fs::read_to_string(out.join("odom.tum")).unwrap();
    assert_eq!(data(&odom), summary.odom_samples);
    let mut total = 0;
    for k in 0..4 {
        let bytes = std::fs::read(out.join(format!("frames/{k:06}.pcd"))).unwrap();
        let text = String::from_utf8_lossy(&bytes);
        let points: usize = text
            .lines()
            .find_map(|l| l.strip_prefix("POINTS "))
            .and_then(|n| n.trim().parse().ok())
            .unwrap();
        // x y z intensity t (f32) and ring (u16): 22 bytes a point after the header.
        let header = egomap::io::pcd::Header::parse(&bytes).unwrap();
        assert_eq!(header.point_size(), 5 * 4 + 2);
        assert_eq!(bytes.len(), header.data_start + points * (5 * 4 + 2));
        total += points;
    }
    assert_eq!(total, summary.points);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("dataset.json")).unwrap()).unwrap();
    assert_eq!(json["frames"], 4);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn dataset_options_are_checked() {
    assert!("mcap".parse::<DatasetFormat>().is_err());
    assert!("lidar9000".parse::<ScannerKind>().is_err());
    assert!("boat".parse::<Platform>().is_err());
    let bad = [
        DatasetOptions {
            seconds: -1.0,
            ..DatasetOptions::default()
        },
        DatasetOptions {
            seconds: f64::NAN,
            ..DatasetOptions::default()
        },
        DatasetOptions {
            world: "moon".into(),
            ..DatasetOptions::default()
        },
        DatasetOptions {
            platform: Platform::Car,
            ..DatasetOptions::default()
        },
        DatasetOptions {
            world: "outdoor".into(),
            walking_people: true,
            ..DatasetOptions::default()
        },
    ];
    for options in bad {
        assert!(options.simulation().is_err(), "{options:?}");
    }
    for name in ScannerKind::NAMES {
        assert_eq!(name.parse::<ScannerKind>().unwrap().to_string(), name);
    }
}

#[test]
fn dataset_files_read_back_with_the_io_readers() {
    use egomap::io::poses::{PoseFormat, read_poses};
    let out = std::env::temp_dir().join(format!("egomap-sim-readback-{}", std::process::id()));
    let options = DatasetOptions {
        seconds: 1.0,
        seed: 9,
        world: "outdoor".into(),
        scanner: ScannerKind::Vlp16,
        platform: Platform::Car,
        ..DatasetOptions::default()
    };
    let summary = egomap::sim::write_dataset(&out, &options).unwrap();
    assert_eq!(summary.frames, 10);
    let sim = options.simulation().unwrap();
    for k in [0u64, 7] {
        let expected = sim.scan_at(k as f64 * 0.1, k).scan;
        let cloud = egomap::io::pcd::read_pcd(&out.join(format!("frames/{k:06}.pcd"))).unwrap();
        let positions: Vec<_> = expected.points.iter().map(|p| p.position).collect();
        assert_eq!(cloud.positions, positions);
        let times: Vec<f32> = expected.points.iter().map(|p| p.time_offset_secs).collect();
        assert_eq!(cloud.time.as_deref(), Some(&times[..]));
        let rings: Vec<u16> = expected.points.iter().map(|p| p.ring).collect();
        assert_eq!(cloud.ring.as_deref(), Some(&rings[..]));
    }
    let gt = read_poses(&out.join("gt.tum"), PoseFormat::Tum).unwrap();
    assert_eq!(gt.len(), 10);
    for (k, p) in gt.iter().enumerate() {
        let stamp = p.stamp_secs.unwrap();
        assert!((stamp - 0.1 * k as f64).abs() < 1e-9);
        let error = sim.trajectory().pose_at(stamp).inverse() * p.world_from_sensor;
        assert!(error.translation.vector.norm() < 1e-8 && error.rotation.angle() < 1e-8);
    }
    let odom = read_poses(&out.join("odom.tum"), PoseFormat::Tum).unwrap();
    assert_eq!(odom.len(), summary.odom_samples);
    std::fs::remove_dir_all(&out).unwrap();
}

/// A hovering MAV wobbles around its centre within the amplitudes, and does move.
#[test]
fn a_hover_wobbles_within_its_amplitudes() {
    let centre = Pose::from_parts(
        Translation3::new(1.0, 2.0, 3.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.4),
    );
    let hover = Trajectory::hover(centre, 0.03, 0.005, 7);
    let (mut max_offset_m, mut max_angle_rad, mut moved_m) = (0.0_f64, 0.0_f64, 0.0_f64);
    let first = hover.pose_at(0.0);
    for k in 0..=300 {
        let pose = hover.pose_at(k as f64 * 0.01);
        let offset = centre.inverse() * pose;
        max_offset_m = max_offset_m.max(offset.translation.vector.norm());
        max_angle_rad = max_angle_rad.max(offset.rotation.angle());
        moved_m = moved_m.max((pose.translation.vector - first.translation.vector).norm());
    }
    // Each axis within its amplitude: at most √3 times it in all (plus the exp's coupling).
    assert!(max_offset_m <= 0.03 * 3f64.sqrt() * 1.01, "{max_offset_m}");
    assert!(
        max_angle_rad <= 0.005 * 3f64.sqrt() * 1.01,
        "{max_angle_rad}"
    );
    assert!(moved_m > 0.01, "the hover does not move: {moved_m}");
    assert_eq!(hover.period_secs(), None);
    let again = Trajectory::hover(centre, 0.03, 0.005, 7);
    assert_eq!(again.pose_at(1.234), hover.pose_at(1.234));
}
