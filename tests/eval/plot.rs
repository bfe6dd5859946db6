//! Pictures: drawn with and without text, from real KITTI ground truth with a made-up drift
//! and from a synthetic map. They are kept under the target folder to look at.

use crate::support::test_data;
use egomap::io::poses::{self, PoseFormat, StampedPose};
use egomap::math::Pose;
use egomap::plot::{self, MapCell, PlotError, PlotOptions};
use nalgebra::{Translation3, UnitQuaternion, Vector3};
use std::path::PathBuf;

fn out(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("pictures");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn assert_png(path: &PathBuf) {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", path.display());
    assert!(
        bytes.len() > 10_000,
        "{}: {} bytes",
        path.display(),
        bytes.len()
    );
}

/// The ground truth re-integrated with a 0.5 % scale error and a 0.01° yaw bias per step.
fn drifted(gt: &[StampedPose]) -> Vec<StampedPose> {
    let bias = Pose::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_euler_angles(0.0, 0.0, 0.01f64.to_radians()),
    );
    let mut est = vec![gt[0]];
    for w in gt.windows(2) {
        let mut step = w[0].world_from_sensor.inverse() * w[1].world_from_sensor;
        step.translation.vector *= 1.005;
        let pose = est.last().unwrap().world_from_sensor * step * bias;
        est.push(StampedPose {
            stamp_secs: w[1].stamp_secs,
            world_from_sensor: pose,
        });
    }
    est
}

/// A spiral climb: synthetic stamped poses.
fn spiral(n: usize) -> Vec<StampedPose> {
    (0..n)
        .map(|i| {
            let a = i as f64 * 0.05;
            let pose = Pose::from_parts(
                Translation3::new(5.0 * a.cos(), 5.0 * a.sin(), 0.02 * i as f64),
                UnitQuaternion::from_euler_angles(0.0, 0.0, a),
            );
            StampedPose {
                stamp_secs: Some(100.0 + 0.5 * i as f64),
                world_from_sensor: pose,
            }
        })
        .collect()
}

#[test]
fn trajectory_pictures_with_and_without_text() {
    let gt = spiral(200);
    let est = drifted(&gt);
    for labels in [true, false] {
        let path = out(&format!("trajectory_spiral_labels_{labels}.png"));
        let options = PlotOptions {
            labels,
            size: (1200, 600),
        };
        plot::trajectory_png_with(&path, &est, Some(&gt), &options).unwrap();
        assert_png(&path);
    }
    let alone = out("trajectory_no_gt.png");
    plot::trajectory_png(&alone, &est, None).unwrap();
    assert_png(&alone);
    assert!(matches!(
        plot::trajectory_png(&alone, &[], None),
        Err(PlotError::Empty { .. })
    ));
    let unwritable = PathBuf::from("/nonexistent-dir/x.png");
    assert!(matches!(
        plot::trajectory_png(&unwritable, &est, None),
        Err(PlotError::Draw { .. })
    ));
}

#[test]
fn kitti_trajectory_picture() {
    let Some(dir) = test_data("kitti00_groundtruth") else {
        return;
    };
    let mut cam = poses::read_poses(&dir.join("KITTI_00_gt.txt"), PoseFormat::Kitti).unwrap();
    poses::attach_kitti_times(&mut cam, &dir.join("KITTI_00_gt_times.txt")).unwrap();
    let gt = poses::kitti_velodyne_poses_in_velo0(&cam, &poses::kitti00_cam0_from_velo());
    let path = out("trajectory_kitti00_drifted.png");
    plot::trajectory_png(&path, &drifted(&gt), Some(&gt)).unwrap();
    assert_png(&path);
}

/// Cells of a synthetic yard: a sloped ground, two buildings and a row of poles.
fn yard() -> Vec<MapCell> {
    let mut cells = Vec::new();
    let size = 0.5;
    for i in -40..40 {
        for j in -40..40 {
            let (x, y) = (i as f64 * size, j as f64 * size);
            let building =
                (x > 5.0 && x < 12.0 && y > -8.0 && y < 3.0) || (x < -8.0 && y > 6.0 && y < 15.0);
            let pole = (x - (-4.0)).abs() < 0.3 && (y.rem_euclid(4.0) < 0.3);
            let top = if building {
                6.0
            } else if pole {
                4.0
            } else {
                0.03 * x
            };
            cells.push(MapCell {
                center: Vector3::new(x, y, top),
                size,
            });
        }
    }
    cells
}

#[test]
fn map_pictures_with_and_without_text() {
    let path: Vec<Pose> = spiral(150).iter().map(|p| p.world_from_sensor).collect();
    for labels in [true, false] {
        let file = out(&format!("map_yard_labels_{labels}.png"));
        let options = PlotOptions {
            labels,
            size: (1000, 900),
        };
        plot::map_png_with(&file, &yard(), &path, &options).unwrap();
        assert_png(&file);
        // map_global.png: the same drawing with the drifted path under the true one.
        let drifted: Vec<Pose> = drifted(&spiral(150))
            .iter()
            .map(|p| p.world_from_sensor)
            .collect();
        let file = out(&format!("map_global_yard_labels_{labels}.png"));
        plot::global_map_png_with(&file, &yard(), &path, &drifted, &options).unwrap();
        assert_png(&file);
    }
    assert!(matches!(
        plot::global_map_png(&out("map_global_empty.png"), &[], &[], &[]),
        Err(PlotError::Empty { .. })
    ));
    let flat = [MapCell {
        center: Vector3::new(1.0, 2.0, 0.0),
        size: 1.0,
    }];
    plot::map_png(&out("map_one_cell.png"), &flat, &[]).unwrap();
    assert!(matches!(
        plot::map_png(&out("map_empty.png"), &[], &[]),
        Err(PlotError::Empty { .. })
    ));
}
