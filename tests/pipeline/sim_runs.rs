//! Simulated flights (rotating 2D scanner) and drives (VLP-16-like) with a 2 % drifting prior.

use egomap::Config;
use egomap::pipeline::LocalMapper;
use egomap::sim::{OdometryModel, ScannerKind, ScannerModel, Simulation, Trajectory, World};

use super::metrics::{ate_rmse, median, rpe};

/// What one simulated run reached.
#[derive(Debug)]
pub struct RunStats {
    pub scans: usize,
    pub failed: usize,
    pub ate_m: f64,
    pub rpe_trans_median_m: f64,
    pub rpe_rot_median_deg: f64,
    pub time_median_ms: f64,
}

pub fn run(sim: &Simulation, seconds: f64, config: &Config) -> RunStats {
    let mut mapper = LocalMapper::new(config);
    let (mut truth, mut estimate, mut times) = (Vec::new(), Vec::new(), Vec::new());
    let mut failed = 0;
    let mut reg_times = Vec::new();
    let mut scans = 0;
    for frame in sim.frames(seconds) {
        scans += 1;
        match mapper.process(&frame.scan, &frame.odom) {
            Ok(e) => {
                truth.push(frame.gt_world_from_sensor);
                estimate.push(e.world_from_sensor);
                times.push((e.timings.register_secs + e.timings.update_map_secs) * 1e3);
                reg_times.push(e.timings.register_secs * 1e3);
            }
            Err(e) => {
                eprintln!("{e}");
                failed += 1;
            }
        }
    }
    eprintln!("registration median {:.2} ms", median(reg_times));
    let errors = rpe(&truth, &estimate);
    for (k, e) in errors.iter().enumerate() {
        if e.0 > 0.05 || e.1.to_degrees() > 0.5 {
            eprintln!("step {k}: {:.3} m {:.2}°", e.0, e.1.to_degrees());
        }
    }
    RunStats {
        scans,
        failed,
        ate_m: ate_rmse(&truth, &estimate),
        rpe_trans_median_m: median(errors.iter().map(|e| e.0).collect()),
        rpe_rot_median_deg: median(errors.iter().map(|e| e.1.to_degrees()).collect()),
        time_median_ms: median(times),
    }
}

fn mav(world: World, seed: u64) -> Simulation {
    let name = world.name().to_owned();
    Simulation::new(
        world,
        ScannerModel::new(ScannerKind::Rotating2d),
        Trajectory::mav_flight(&name, seed).expect("known world"),
        OdometryModel::default(),
        seed,
    )
}

#[test]
fn mav_indoor_probe() {
    let mut config = Config::default();
    if std::env::var_os("P2P").is_some() {
        config.registration.method = egomap::registration::Method::PointToPlane;
        config.pipeline.registration_voxel_m =
            std::env::var("VOXEL").ok().map(|v| v.parse().unwrap());
    }
    if std::env::var_os("C2F").is_some() {
        config.registration.coarse_to_fine = true;
    }
    if std::env::var_os("NOREFINE").is_some() {
        config.registration.refine_with_points = false;
    }
    config.pipeline.registration_voxel_m = std::env::var("VOXEL").ok().map(|v| v.parse().unwrap());
    let world = std::env::var("WORLD").unwrap_or("indoor".into());
    let seeds: u64 = std::env::var("SEEDS")
        .ok()
        .map(|v| v.parse().unwrap())
        .unwrap_or(1);
    for seed in 0..seeds {
        let stats = run(&mav(World::by_name(&world).unwrap(), seed), 60.0, &config);
        println!("{world} seed {seed}: {stats:?}");
    }
}

#[test]
fn probe_steps() {
    use egomap::math::se3;
    let sim = if std::env::var_os("PERFECT").is_some() {
        Simulation::new(
            World::indoor(),
            ScannerModel::new(ScannerKind::Rotating2d),
            Trajectory::mav_flight("indoor", 0).unwrap(),
            OdometryModel::perfect(50.0),
            0,
        )
    } else {
        mav(World::indoor(), 0)
    };
    let mut config = Config::default();
    if std::env::var_os("P2P").is_some() {
        config.registration.method = egomap::registration::Method::PointToPlane;
        config.pipeline.registration_voxel_m =
            std::env::var("VOXEL").ok().map(|v| v.parse().unwrap());
    }
    if std::env::var_os("NOC2F").is_some() {
        config.registration.coarse_to_fine = false;
    }
    if std::env::var_os("NODESKEW").is_some() {
        config.pipeline.deskew = false;
    }
    if std::env::var_os("NORAY").is_some() {
        config.pipeline.ray_cast = false;
    }
    let mut mapper = LocalMapper::new(&config);
    let mut prev: Option<(egomap::math::Pose, egomap::math::Pose)> = None;
    for frame in sim.frames(6.0) {
        let e = mapper.process(&frame.scan, &frame.odom).unwrap();
        let r = &e.registration;
        if let Some((g0, e0)) = prev {
            let gt = g0.inverse() * frame.gt_world_from_sensor;
            let est = e0.inverse() * e.world_from_sensor;
            let (dt, dr) = se3::magnitude(&(gt.inverse() * est));
            let (mt, mr) = se3::magnitude(&gt);
            let (pt, pr) = se3::magnitude(&(gt.inverse() * (e0.inverse() * e.predicted)));
            println!("   prediction err {pt:.4} m {:.3}°", pr.to_degrees());
            println!(
                "seq {} pts {} feats {} inl {} it {} {:?} motion {:.3} m {:.2}° err {:.4} m {:.3}° cond {:.2e} reg {:.1} ms map {:.1} ms",
                e.seq,
                e.input_points,
                r.features,
                r.inliers,
                r.iterations,
                r.termination,
                mt,
                mr.to_degrees(),
                dt,
                dr.to_degrees(),
                r.condition,
                e.timings.register_secs * 1e3,
                e.timings.update_map_secs * 1e3
            );
        }
        prev = Some((frame.gt_world_from_sensor, e.world_from_sensor));
    }
}

#[test]
fn probe_deskew() {
    use egomap::registration::deskew::ScanMotion;
    let sim = Simulation::new(
        World::indoor(),
        ScannerModel::new(ScannerKind::Rotating2d),
        Trajectory::mav_flight("indoor", 0).unwrap(),
        OdometryModel::perfect(50.0),
        0,
    );
    let frames: Vec<_> = sim.frames(2.0).collect();
    let f = &frames[1];
    let mut all_odom: Vec<_> = frames[0].odom.clone();
    let last_t = all_odom.last().unwrap().stamp_secs;
    all_odom.extend(f.odom.iter().filter(|s| s.stamp_secs > last_t));
    let motion =
        ScanMotion::from_odometry(&all_odom, f.scan.stamp_secs, f.scan.duration_secs() as f64)
            .unwrap();
    let g0 = f.gt_world_from_sensor;
    println!(
        "gt at stamp vs traj: {:?}",
        egomap::math::se3::magnitude(&(g0.inverse() * sim.trajectory().pose_at(f.scan.stamp_secs)))
    );
    let mut worst: f64 = 0.0;
    for p in f.scan.points.iter().step_by(500) {
        let tau = p.time_offset_secs as f64;
        let truth = g0.inverse()
            * sim.trajectory().pose_at(f.scan.stamp_secs + tau)
            * nalgebra::Point3::from(p.position.cast::<f64>());
        let mine = motion.at(tau) * nalgebra::Point3::from(p.position.cast::<f64>());
        worst = worst.max((truth - mine).norm());
    }
    println!(
        "odom first {} last {} stamp {} dur {}",
        all_odom[0].stamp_secs,
        all_odom.last().unwrap().stamp_secs,
        f.scan.stamp_secs,
        f.scan.duration_secs()
    );
    println!("worst deskew difference {worst}");
}

#[test]
fn probe_map_vs_grid() {
    use egomap::map::{MultiResMap, ScanUpdate};
    use egomap::math::se3;
    use egomap::registration::{Registration, ScanGeometry, deskew::ScanMotion};
    let sim = Simulation::new(
        World::indoor(),
        ScannerModel::new(ScannerKind::Rotating2d),
        Trajectory::mav_flight("indoor", 0).unwrap(),
        OdometryModel::perfect(50.0),
        0,
    );
    let config = Config::default();
    let frames: Vec<_> = sim.frames(2.0).collect();
    let deskewed = |k: usize| {
        let f = &frames[k];
        let traj = sim.trajectory();
        let g0 = f.gt_world_from_sensor;
        let pts: Vec<_> = f
            .scan
            .points
            .iter()
            .map(|p| {
                (g0.inverse()
                    * traj.pose_at(f.scan.stamp_secs + p.time_offset_secs as f64)
                    * nalgebra::Point3::from(p.position.cast::<f64>()))
                .coords
            })
            .collect();
        let _ = ScanMotion::identity();
        pts
    };
    let p0 = deskewed(0);
    let g0 = frames[0].gt_world_from_sensor;
    let world0: Vec<_> = p0
        .iter()
        .map(|p| (g0 * nalgebra::Point3::from(*p)).coords)
        .collect();
    let mut map = MultiResMap::new(config.map.clone());
    map.recenter(&g0.translation.vector);
    let w32: Vec<_> = world0.iter().map(|p| p.cast::<f32>()).collect();
    map.integrate(&ScanUpdate {
        origin: g0.translation.vector,
        points: &w32,
        no_return_dirs: &[],
        scan_id: 0,
        stamp_secs: 0.0,
        ray_cast: false,
    });
    let grid = ScanGeometry::of_map(&config.map)
        .unbounded()
        .surfels(&world0, 10);
    let p1 = deskewed(1);
    let g1 = frames[1].gt_world_from_sensor;
    for voxel in [0.05, 0.1, 0.2, 0.3] {
        let sub = egomap::pipeline::preprocess::voxel_subsample(&p1, voxel);
        let mut rc = config.registration.clone();
        rc.method = egomap::registration::Method::PointToPlane;
        let reg = Registration::new(rc, ScanGeometry::of_map(&config.map));
        let a = reg.register(&map, &sub, &g1);
        println!(
            "voxel {voxel} n {} map: {:?} {:?} it {}",
            sub.len(),
            se3::magnitude(&(g1.inverse() * a.world_from_sensor)),
            a.termination,
            a.iterations
        );
    }
    for method in [
        egomap::registration::Method::SurfelGmm,
        egomap::registration::Method::PointToPlane,
    ] {
        let mut rc = config.registration.clone();
        rc.method = method;
        rc.coarse_to_fine = false;
        let reg = Registration::new(rc, ScanGeometry::of_map(&config.map));
        let a = reg.register(&map, &p1, &g1);
        let b = reg.register(&grid, &p1, &g1);
        println!(
            "{method:?} map: {:?} {:?} it {}; grid: {:?} {:?} it {}",
            se3::magnitude(&(g1.inverse() * a.world_from_sensor)),
            a.termination,
            a.iterations,
            se3::magnitude(&(g1.inverse() * b.world_from_sensor)),
            b.termination,
            b.iterations
        );
    }
}
