//! Readers on the shared real data (documented counts) and on malformed input.

use crate::support::test_data;
use egomap::io::frames::{frame_index, list_frames, natural_cmp, read_frame};
use egomap::io::kitti::{self, BinLayout};
use egomap::io::pcd::{self, Encoding};
use egomap::io::poses::{self, PoseFormat};
use egomap::io::{FormatError, IoError, PointCloud};
use nalgebra::Vector3;
use std::path::Path;

/// The byte length of a PCD header, found independently of the reader.
fn header_len(bytes: &[u8]) -> usize {
    let key = b"DATA binary\n";
    bytes.windows(key.len()).position(|w| w == key).unwrap() + key.len()
}

#[test]
fn balm_frames_have_the_documented_counts() {
    let Some(dir) = test_data("balm_realworld") else {
        return;
    };
    let frames = list_frames(&dir).unwrap();
    let names: Vec<u64> = frames.iter().map(|f| frame_index(f).unwrap()).collect();
    assert_eq!(names, (24..=41).collect::<Vec<u64>>());
    let mut counts = Vec::new();
    for frame in &frames {
        let cloud = read_frame(frame).unwrap();
        cloud.assert_well_formed();
        assert!(cloud.intensity.is_some() && cloud.time.is_none() && cloud.ring.is_none());
        assert_eq!(cloud.non_finite_count(), 0, "{}", frame.display());
        counts.push(cloud.len());
    }
    assert_eq!(counts.iter().min(), Some(&76_294));
    assert_eq!(counts.iter().max(), Some(&90_252));
    let bytes = std::fs::read(dir.join("full24.pcd")).unwrap();
    assert_eq!(counts[0], (bytes.len() - header_len(&bytes)) / 32);
}

#[test]
fn fast_gicp_pair_has_the_documented_counts() {
    let Some(dir) = test_data("fast_gicp_pair") else {
        return;
    };
    for (name, count) in [("251370668.pcd", 69_088), ("251371071.pcd", 69_792)] {
        let cloud = pcd::read_pcd(&dir.join(name)).unwrap();
        assert_eq!(cloud.len(), count);
        assert_eq!(cloud.non_finite_count(), 0);
        let (scan, dropped) = cloud.into_scan_counted(3, 1.5);
        assert_eq!((scan.points.len(), dropped, scan.seq), (count, 0, 3));
    }
}

#[test]
fn kitti_labelled_pair_is_read_as_xyz() {
    let Some(dir) = test_data("kitti_labelled_pair") else {
        return;
    };
    // 000000.bin is 1,496,016 bytes: a multiple of 48, so the layout is decided by the data.
    for (name, count) in [("000000.bin", 124_668), ("000001.bin", 124_605)] {
        let cloud = kitti::read_bin(&dir.join(name)).unwrap();
        assert_eq!(cloud.len(), count, "{name}");
        assert!(cloud.intensity.is_none());
        let median_z = median(cloud.positions.iter().map(|p| p.z as f64).collect());
        assert!(
            (-2.0..0.0).contains(&median_z),
            "ground below the sensor: {median_z}"
        );
    }
}

#[test]
fn newer_college_raw_deskewed_and_times_agree() {
    let Some(dir) = test_data("newer_college_06") else {
        return;
    };
    for (i, count) in [25_109, 20_061, 24_649].into_iter().enumerate() {
        let raw = dir.join(format!("raw_{i:02}.bin"));
        let cloud =
            kitti::read_bin_with_times(&raw, &dir.join(format!("times_{i:02}.bin"))).unwrap();
        assert_eq!(cloud.len(), count);
        let times = cloud.time.as_ref().unwrap();
        assert!(times.iter().all(|t| (0.0..0.11).contains(t)));
        let deskewed =
            kitti::read_bin_as(&dir.join(format!("deskewed_{i:02}.bin")), BinLayout::Xyz);
        assert_eq!(deskewed.unwrap().len(), count);
    }
}

#[test]
fn balm_poses_carry_the_time_bottom_right() {
    let Some(dir) = test_data("balm_realworld") else {
        return;
    };
    let poses = poses::read_poses(&dir.join("alidarPose.csv"), PoseFormat::Balm).unwrap();
    assert_eq!(poses.len(), 177);
    assert_eq!(poses[0].stamp_secs, Some(1_630_577_758.569_49));
    assert!(
        (poses[0].world_from_sensor.translation.vector
            - Vector3::new(-0.005801, -0.005146, -0.003052))
        .norm()
            < 1e-9
    );
    let stamps: Vec<f64> = poses.iter().map(|p| p.stamp_secs.unwrap()).collect();
    assert!(stamps.windows(2).all(|w| w[1] > w[0]));
}

#[test]
fn kitti_ground_truth_has_4541_poses_from_identity() {
    let Some(dir) = test_data("kitti00_groundtruth") else {
        return;
    };
    let path = dir.join("KITTI_00_gt.txt");
    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(PoseFormat::detect(&text), Some(PoseFormat::Kitti));
    let mut cam = poses::read_poses(&path, PoseFormat::Kitti).unwrap();
    assert_eq!(cam.len(), 4541);
    assert!(cam[0].stamp_secs.is_none());
    assert!(egomap::math::se3::log(&cam[0].world_from_sensor).norm() < 1e-9);
    poses::attach_kitti_times(&mut cam, &dir.join("KITTI_00_gt_times.txt")).unwrap();
    assert_eq!(cam[1].stamp_secs, Some(0.1037359));
    // The data README: forward motion 0.859 m from frame 0 to 1 in the velodyne frame.
    let velo = poses::kitti_velodyne_poses_in_velo0(&cam, &poses::kitti00_cam0_from_velo());
    let step = velo[0].world_from_sensor.inverse() * velo[1].world_from_sensor;
    assert!((step.translation.x - 0.859).abs() < 0.01, "{step}");
    let text = std::fs::read_to_string(dir.join("KITTI_00_gt_times.txt")).unwrap();
    let err = poses::parse_poses(&text, PoseFormat::Kitti).unwrap_err();
    assert!(matches!(err, FormatError::BadLine { line: 1, .. }), "{err}");
}

#[test]
fn tum_round_trips() {
    let poses: Vec<poses::StampedPose> = (0..5)
        .map(|i| poses::StampedPose {
            stamp_secs: Some(100.0 + 0.1 * i as f64),
            world_from_sensor: egomap::math::se3::exp(&egomap::math::Twist::new(
                i as f64,
                0.5,
                -0.2,
                0.1,
                0.2 * i as f64,
                0.3,
            )),
        })
        .collect();
    let text = poses::format_tum(&poses);
    assert_eq!(PoseFormat::detect(&text), Some(PoseFormat::Tum));
    let back = poses::parse_poses(&text, PoseFormat::Tum).unwrap();
    for (a, b) in poses.iter().zip(&back) {
        assert!((a.stamp_secs.unwrap() - b.stamp_secs.unwrap()).abs() < 1e-9);
        assert!(
            egomap::math::se3::log(&(a.world_from_sensor.inverse() * b.world_from_sensor)).norm()
                < 1e-8
        );
    }
}

#[test]
fn bad_pose_files_are_errors() {
    let cases = [
        ("1 0 0 0 1 0 0 0 1 0 0\n", PoseFormat::Kitti),
        ("1 0 0 0 0 1 0 0 0 0 1 nan\n", PoseFormat::Kitti),
        ("2 0 0 0 0 2 0 0 0 0 2 0\n", PoseFormat::Kitti),
        ("0 1 2 3 0 0 0 0\n", PoseFormat::Tum),
        ("0 1 2 3 0 0 0 x\n", PoseFormat::Tum),
        ("1,0,0,0,\n0,1,0,0,\n0,0,1,0,\n", PoseFormat::Balm),
        ("1,0,0,0,\n0,1,0,0,\n0,0,1,0,\n1,0,0,5,\n", PoseFormat::Balm),
    ];
    for (text, format) in cases {
        let err = poses::parse_poses(text, format).unwrap_err();
        assert!(!err.to_string().is_empty(), "{text}");
    }
}

#[test]
fn frames_sort_naturally() {
    let dir = std::env::temp_dir().join(format!("egomap-frames-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cloud = PointCloud::from_positions(vec![Vector3::new(1.0, 2.0, 3.0)]);
    for name in ["full10.pcd", "full9.pcd", "full100.pcd", "notes.txt"] {
        pcd::write_pcd(&dir.join(name), &cloud, Encoding::Binary).unwrap();
    }
    let names: Vec<String> = list_frames(&dir)
        .unwrap()
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["full9.pcd", "full10.pcd", "full100.pcd"]);
    assert_eq!(natural_cmp("a07", "a7"), std::cmp::Ordering::Greater);
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(matches!(list_frames(&dir), Err(IoError::Read { .. })));
    assert!(matches!(
        read_frame(Path::new("x.ply")),
        Err(IoError::Format { .. })
    ));
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

mod malformed;

#[test]
fn simulated_pcd_datasets_read_back() {
    let out = std::env::temp_dir().join(format!("egomap-io-sim-{}", std::process::id()));
    let options = egomap::sim::DatasetOptions {
        seconds: 2.0,
        ..Default::default()
    };
    let summary = egomap::sim::write_dataset(&out, &options).unwrap();
    let frames = list_frames(&out.join("frames")).unwrap();
    assert_eq!(frames.len(), summary.frames);
    let mut points = 0;
    for frame in &frames {
        let cloud = read_frame(frame).unwrap();
        cloud.assert_well_formed();
        let times = cloud.time.as_ref().expect("the simulator writes `t`");
        assert!(
            times.iter().all(|t| (0.0..=0.5).contains(t)),
            "{}",
            frame.display()
        );
        assert!(cloud.ring.is_some() && cloud.intensity.is_some());
        points += cloud.len();
    }
    assert_eq!(points, summary.points);
    let gt = poses::read_poses(&out.join("gt.tum"), PoseFormat::Tum).unwrap();
    assert_eq!(gt.len(), summary.frames);
    let odom = poses::read_poses(&out.join("odom.tum"), PoseFormat::Tum).unwrap();
    assert_eq!(odom.len(), summary.odom_samples);
    std::fs::remove_dir_all(&out).unwrap();
}
