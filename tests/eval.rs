//! Trajectory metrics against known transforms, known drift and hand-computed cases.

use crate::support::test_data;
use egomap::eval::{self, Accuracy, Matched, Metrics, RpeDelta};
use egomap::io::poses::{self, PoseFormat, StampedPose};
use egomap::math::se3::{exp, log};
use egomap::math::{Pose, Twist};
use nalgebra::{Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};

/// A smooth, non-planar 3D trajectory of `n` poses, 0.1 s apart.
fn wavy(n: usize) -> Vec<Pose> {
    (0..n)
        .map(|i| {
            let s = i as f64 * 0.1;
            exp(&Twist::new(
                3.0 * s,
                (2.0 * s).sin(),
                0.3 * (0.7 * s).cos(),
                0.05 * s.sin(),
                0.1 * s.cos(),
                0.4 * s,
            ))
        })
        .collect()
}

fn translation(x: f64, y: f64, z: f64) -> Pose {
    Pose::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity())
}

fn yaw(deg: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), deg.to_radians())
}

#[test]
fn a_moved_copy_aligns_back_exactly() {
    let gt = wavy(60);
    let moved = exp(&Twist::new(4.0, -2.0, 1.5, 0.3, -0.8, 2.5));
    let est: Vec<Pose> = gt.iter().map(|p| moved * p).collect();
    let gt_from_est = eval::align_umeyama(&est, &gt);
    assert!(log(&(gt_from_est * moved)).norm() < 1e-9, "{gt_from_est}");
    assert!(eval::ate_rmse(&est, &gt) < 1e-9);
    let rpe = eval::rpe(&est, &gt, RpeDelta::Frames(1)).unwrap();
    assert!(rpe.trans_m.max < 1e-9 && rpe.rot_deg.max < 1e-6, "{rpe:?}");
    assert_eq!(rpe.pairs, 59);
}

#[test]
fn a_constant_offset_gives_zero_ate_and_zero_rpe() {
    let gt = wavy(40);
    let est: Vec<Pose> = gt.iter().map(|p| translation(0.5, -1.0, 2.0) * p).collect();
    assert!(eval::ate_rmse(&gt, &gt) < 1e-12);
    assert!(eval::ate_rmse(&est, &gt) < 1e-9);
    for delta in [
        RpeDelta::Frames(1),
        RpeDelta::Frames(7),
        RpeDelta::Meters(2.0),
    ] {
        let rpe = eval::rpe(&est, &gt, delta).unwrap();
        assert!(
            rpe.trans_m.rmse < 1e-9 && rpe.rot_deg.rmse < 1e-6,
            "{delta:?}"
        );
    }
    // Without alignment the offset is the whole error.
    let raw: f64 = est
        .iter()
        .zip(&gt)
        .map(|(e, g): (&Pose, &Pose)| (e.translation.vector - g.translation.vector).norm())
        .sum::<f64>()
        / 40.0;
    let offset: f64 = Vector3::new(0.5, -1.0, 2.0).norm();
    assert!((raw - offset).abs() < 1e-9);
}

#[test]
fn a_hand_computed_rpe() {
    let gt = [
        Pose::identity(),
        translation(1.0, 0.0, 0.0),
        translation(2.0, 0.0, 0.0),
    ];
    let est = [
        Pose::identity(),
        translation(1.0, 0.1, 0.0),
        Pose::from_parts(Translation3::new(2.0, 0.1, 0.0), yaw(10.0)),
    ];
    // Step 0→1: est moved (1, 0.1, 0), truth (1, 0, 0): 0.1 m, 0°.
    // Step 1→2: est moved (1, 0, 0) and turned 10°, truth (1, 0, 0): 0 m, 10°.
    let rpe = eval::rpe(&est, &gt, RpeDelta::Frames(1)).unwrap();
    let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
    assert!(
        close(rpe.trans_m.median, 0.05)
            && close(rpe.trans_m.max, 0.1)
            && close(rpe.trans_m.mean, 0.05)
    );
    assert!(close(rpe.trans_m.rmse, (0.01f64 / 2.0).sqrt()));
    assert!(close(rpe.rot_deg.median, 5.0) && close(rpe.rot_deg.max, 10.0));
    // Over two frames: est_0⁻¹·est_2 = (2, 0.1, 0) with 10° against (2, 0, 0).
    let two = eval::rpe(&est, &gt, RpeDelta::Frames(2)).unwrap();
    assert_eq!(two.pairs, 1);
    assert!(close(two.trans_m.max, 0.1) && close(two.rot_deg.max, 10.0));
    assert!(eval::rpe(&est, &gt, RpeDelta::Frames(3)).is_none());
    assert!(
        eval::rpe(&est, &gt, RpeDelta::Seconds(0.1)).is_none(),
        "no stamps"
    );
}

/// A straight line along x at 1 m per frame, and an estimate that overshoots by `scale` and
/// turns `yaw_deg` per frame about its own z.
fn line_with_drift(n: usize, scale: f64, yaw_deg: f64) -> (Vec<Pose>, Vec<Pose>) {
    let gt: Vec<Pose> = (0..n).map(|i| translation(i as f64, 0.0, 0.0)).collect();
    let step = Pose::from_parts(Translation3::new(scale, 0.0, 0.0), yaw(yaw_deg));
    let mut est = vec![Pose::identity()];
    for _ in 1..n {
        est.push(est.last().unwrap() * step);
    }
    (est, gt)
}

#[test]
fn a_known_scale_drift_gives_known_numbers() {
    let n = 1000;
    let (est, gt) = line_with_drift(n, 1.02, 0.0);
    let rpe = eval::rpe(&est, &gt, RpeDelta::Frames(1)).unwrap();
    assert!((rpe.trans_m.median - 0.02).abs() < 1e-9 && (rpe.trans_m.max - 0.02).abs() < 1e-9);
    // Rigid alignment of a stretched line leaves 0.02·(i − mean): RMSE 0.02·sqrt((n²−1)/12).
    let expected_ate = 0.02 * (((n * n - 1) as f64) / 12.0).sqrt();
    assert!((eval::ate_rmse(&est, &gt) - expected_ate).abs() < 1e-6);
    // The devkit's segment ends at the first frame beyond `len`: len + 1 frames, 0.02·(len+1) m.
    let mut expected = Vec::new();
    for first in (0..n).step_by(10) {
        for len in eval::SEGMENT_LENGTHS_M {
            if first + len as usize + 1 < n {
                expected.push(2.0 * (len + 1.0) / len);
            }
        }
    }
    let drift = eval::kitti_drift(&est, &gt).unwrap();
    assert_eq!(drift.segments, expected.len());
    let mean = expected.iter().sum::<f64>() / expected.len() as f64;
    assert!(
        (drift.trans_percent - mean).abs() < 1e-9,
        "{} vs {mean}",
        drift.trans_percent
    );
    assert!(drift.rot_deg_per_100m.abs() < 1e-6);
}

#[test]
fn a_known_heading_drift_gives_known_rotation_numbers() {
    let (est, gt) = line_with_drift(300, 1.0, 0.01);
    let rpe = eval::rpe(&est, &gt, RpeDelta::Frames(1)).unwrap();
    assert!((rpe.rot_deg.median - 0.01).abs() < 1e-9);
    let ten = eval::rpe(&est, &gt, RpeDelta::Meters(10.0)).unwrap();
    assert!((ten.rot_deg.max - 0.1).abs() < 1e-9, "{ten:?}");
    // Segments of 100 and 200 m fit: 101 / 201 frames, 0.01° each.
    let drift = eval::kitti_drift(&est, &gt).unwrap();
    let mut expected = Vec::new();
    for first in (0..300).step_by(10) {
        for len in [100.0, 200.0] {
            if first + len as usize + 1 < 300 {
                expected.push(100.0 * 0.01 * (len + 1.0) / len);
            }
        }
    }
    let mean = expected.iter().sum::<f64>() / expected.len() as f64;
    assert!(
        (drift.rot_deg_per_100m - mean).abs() < 1e-9,
        "{} vs {mean}",
        drift.rot_deg_per_100m
    );
    assert!(
        eval::kitti_drift(&est[..90], &gt[..90]).is_none(),
        "under 100 m"
    );
}

fn stamped(poses: &[Pose], t0: f64, dt: f64) -> Vec<StampedPose> {
    poses
        .iter()
        .enumerate()
        .map(|(i, &pose)| StampedPose {
            stamp_secs: Some(t0 + dt * i as f64),
            world_from_sensor: pose,
        })
        .collect()
}

#[test]
fn association_takes_the_nearest_time_within_tolerance() {
    let truth = wavy(100);
    let gt = stamped(&truth, 10.0, 0.1);
    // Estimates every 3rd frame, 4 ms late, and one far outside the ground truth.
    let mut est: Vec<StampedPose> = (0..100)
        .step_by(3)
        .map(|i| StampedPose {
            stamp_secs: Some(10.004 + 0.1 * i as f64),
            world_from_sensor: truth[i],
        })
        .collect();
    est.push(StampedPose {
        stamp_secs: Some(99.0),
        world_from_sensor: Pose::identity(),
    });
    let matched = eval::associate(&est, &gt, 0.01);
    assert_eq!(matched.len(), 34);
    assert!(matched.iter().all(|m| m.est == m.gt));
    assert!(eval::associate(&est, &gt, 0.003).is_empty());
    let by_time = eval::rpe_stamped(&matched, RpeDelta::Seconds(0.6)).unwrap();
    assert_eq!(by_time.pairs, 32);
}

#[test]
fn metrics_json_has_the_design_keys() {
    let run = Metrics::from_run(4, 1, &[100, 300, 200, 400], &[10.0, 20.0, 30.0]);
    assert_eq!(run.points_per_scan_median, 250.0);
    assert_eq!(
        (run.time_per_scan_ms.median, run.time_per_scan_ms.max),
        (20.0, 30.0)
    );
    assert!((run.time_per_scan_ms.p95 - 29.0).abs() < 1e-12);
    let json: serde_json::Value = serde_json::to_value(&run).unwrap();
    for key in ["scans", "failed_scans", "points_per_scan_median"] {
        assert!(json[key].is_number(), "{key}");
    }
    for key in ["median", "p95", "max"] {
        assert!(json["time_per_scan_ms"][key].is_number(), "{key}");
    }
    for key in [
        "ate_rmse_m",
        "rpe_trans_median_m",
        "rpe_rot_median_deg",
        "rpe_trans_rmse_m",
        "drift_percent",
    ] {
        assert!(json[key].is_null(), "{key} without ground truth");
    }
    let gt = wavy(30);
    let matched: Vec<Matched> = gt
        .iter()
        .map(|&g| Matched {
            stamp_secs: None,
            est: translation(0.0, 0.0, 1.0) * g,
            gt: g,
        })
        .collect();
    let full = run.with_ground_truth(&matched);
    let json: serde_json::Value = serde_json::to_value(&full).unwrap();
    assert!(json["ate_rmse_m"].as_f64().unwrap() < 1e-9);
    assert!(json["drift_percent"].is_null(), "a 9 m path is too short");
    assert_eq!(json["gt_matched_poses"], 30);
    let back: Metrics = serde_json::from_value(json).unwrap();
    assert_eq!(back, full);
}

#[test]
fn kitti_ground_truth_against_itself_and_a_perturbed_copy() {
    let Some(dir) = test_data("kitti00_groundtruth") else {
        return;
    };
    let cam = poses::read_poses(&dir.join("KITTI_00_gt.txt"), PoseFormat::Kitti).unwrap();
    let velo = poses::kitti_velodyne_poses(&cam, &poses::kitti00_cam0_from_velo());
    let gt: Vec<Pose> = velo.iter().map(|p| p.world_from_sensor).collect();
    let drift = eval::kitti_drift(&gt, &gt).unwrap();
    assert!(drift.trans_percent < 1e-9 && drift.rot_deg_per_100m < 1e-9);
    // A world-frame offset of the whole run changes nothing relative.
    let moved: Vec<Pose> = gt
        .iter()
        .map(|p| exp(&Twist::new(100.0, -50.0, 3.0, 0.0, 0.0, 1.0)) * p)
        .collect();
    let a = Accuracy::of(
        &gt.iter()
            .zip(&moved)
            .map(|(&g, &e)| Matched {
                stamp_secs: None,
                est: e,
                gt: g,
            })
            .collect::<Vec<_>>(),
    );
    assert!(
        a.ate_rmse_m.unwrap() < 1e-6 && a.drift_percent.unwrap() < 1e-9,
        "{a:?}"
    );
    assert_eq!(a.matched_poses, 4541);
}

proptest! {
    #![proptest_config(Config { cases: 64, rng_seed: RngSeed::Fixed(7), failure_persistence: None, ..Config::default() })]
    #[test]
    fn alignment_inverts_any_rigid_motion(r in prop::array::uniform3(-20.0..20.0f64), phi in prop::array::uniform3(-3.0..3.0f64)) {
        let gt = wavy(25);
        let moved = exp(&Twist::new(r[0], r[1], r[2], phi[0], phi[1], phi[2]));
        let est: Vec<Pose> = gt.iter().map(|p| moved * p).collect();
        let gt_from_est = eval::align_umeyama(&est, &gt);
        prop_assert!(log(&(gt_from_est * moved)).norm() < 1e-8);
    }
}

mod plot;

#[test]
fn the_eval_command_prints_and_writes_the_metrics() {
    let Some(dir) = test_data("balm_realworld") else {
        return;
    };
    let gt_path = dir.join("alidarPose.csv");
    let gt = poses::read_poses(&gt_path, PoseFormat::Balm).unwrap();
    // The estimate: the BALM poses, 1 cm off in z from pose 100 on, written as TUM.
    let est: Vec<StampedPose> = gt
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let dz = if i >= 100 { 0.01 } else { 0.0 };
            StampedPose {
                stamp_secs: p.stamp_secs,
                world_from_sensor: p.world_from_sensor * translation(0.0, 0.0, dz),
            }
        })
        .collect();
    let tmp = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let (est_path, json_path) = (tmp.join("balm_est.tum"), tmp.join("balm_eval.json"));
    poses::write_tum(&est_path, &est).unwrap();
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_egomap"))
        .args([
            "eval".as_ref(),
            est_path.as_os_str(),
            gt_path.as_os_str(),
            "--json".as_ref(),
            json_path.as_os_str(),
        ])
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let printed = String::from_utf8(output.stdout).unwrap();
    assert!(printed.contains("matched poses      177"), "{printed}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json_path).unwrap()).unwrap();
    assert_eq!(json["matched_poses"], 177);
    // One step of the 176 jumps by 1 cm: the median step error is 0, the largest 1 cm.
    assert!(
        json["rpe_trans_median_m"].as_f64().unwrap() < 1e-6,
        "{json}"
    );
    assert!(
        (json["rpe_trans_max_m"].as_f64().unwrap() - 0.01).abs() < 1e-6,
        "{json}"
    );
    assert!(json["drift_percent"].is_null(), "{json}");
    // A machine without any font: the picture is drawn without text.
    let png = tmp.join("balm_no_font.png");
    let no_font = std::process::Command::new(env!("CARGO_BIN_EXE_egomap"))
        .env("EGOMAP_FONT", "none")
        .args([
            "eval".as_ref(),
            est_path.as_os_str(),
            gt_path.as_os_str(),
            "--png".as_ref(),
            png.as_os_str(),
        ])
        .output()
        .unwrap();
    assert!(
        no_font.status.success(),
        "{}",
        String::from_utf8_lossy(&no_font.stderr)
    );
    assert_eq!(&std::fs::read(&png).unwrap()[..4], b"\x89PNG");
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_egomap"))
        .args([
            "eval".as_ref(),
            est_path.as_os_str(),
            dir.join("full24.pcd").as_os_str(),
        ])
        .output()
        .unwrap();
    assert!(!bad.status.success());
}
