//! Recordings at the system level: simulated MCAP datasets with ground truth, offline runs and
//! replays through the pipeline, Foxglove channels, foreign and damaged inputs at `run` level.

use std::path::{Path, PathBuf};
use std::process::Command;

use egomap::app::{
    McapScans, RunOptions, TOPIC_GT_POSE, read_ground_truth, run_offline, write_sim_mcap,
};
use egomap::io::mcap::read::{ReadOptions, list_topics, read_recording};
use egomap::sim::DatasetOptions;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("egomap-record-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A short simulated flight through the mixed world.
fn flight(seconds: f64) -> DatasetOptions {
    DatasetOptions {
        seconds,
        world: "mixed".into(),
        ..DatasetOptions::default()
    }
}

fn sim_file(dir: &Path, seconds: f64) -> PathBuf {
    let path = dir.join("sim.mcap");
    write_sim_mcap(&path, &flight(seconds), &Default::default()).unwrap();
    path
}

fn offline(input: &Path, out: &Path) -> egomap::app::RunSummary {
    let (gt, _) = read_ground_truth(input).unwrap();
    let mut scans = McapScans::open(input, ReadOptions::default()).unwrap();
    let summary = run_offline(
        &egomap::Config::default(),
        scans.by_ref(),
        Some(&gt),
        &RunOptions::new(out),
    )
    .unwrap();
    assert!(scans.warning().is_none(), "{:?}", scans.warning());
    summary
}

#[test]
fn simulated_recording_reads_back_identical_scans_odometry_and_ground_truth() {
    let dir = scratch("roundtrip");
    let path = sim_file(&dir, 3.0);
    let sim = flight(3.0).simulation().unwrap();
    let frames: Vec<_> = sim.frames(3.0).collect();
    let read = read_recording(&path, ReadOptions::default()).unwrap();
    assert!(read.errors.is_empty() && read.warning.is_none());
    let scans: Vec<_> = read.scans().cloned().collect();
    assert_eq!(scans.len(), frames.len());
    for (got, frame) in scans.iter().zip(&frames) {
        assert_eq!(got, &frame.scan);
    }
    let mut odom: Vec<_> = frames.iter().flat_map(|f| f.odom.iter().copied()).collect();
    odom.dedup_by(|a, b| a.stamp_secs <= b.stamp_secs);
    assert_eq!(read.odometry, odom);
    let (gt, bad) = read_ground_truth(&path).unwrap();
    assert_eq!((gt.len(), bad), (frames.len(), 0));
    for (g, f) in gt.iter().zip(&frames) {
        assert!((g.stamp_secs.unwrap() - f.scan.stamp_secs).abs() < 1e-9);
        let d = g.world_from_sensor.inverse() * f.gt_world_from_sensor;
        assert!(d.translation.vector.norm() < 1e-12 && d.rotation.angle() < 1e-12);
    }
}

#[test]
fn offline_run_tracks_the_simulated_flight_and_its_replay_gives_the_same_trajectory() {
    let dir = scratch("replay");
    let input = sim_file(&dir, 8.0);
    let first = offline(&input, &dir.join("run"));
    let m = &first.outputs.metrics;
    assert!(m.failed_scans * 5 < m.scans, "{m:?}");
    // A plumbing bound (poses, times and ground truth paired right), not the pipeline's target.
    let ate = m.ate_rmse_m.expect("ground truth matched");
    assert!(ate < 1.0, "ATE {ate} m");
    for path in [
        &first.outputs.trajectory,
        &first.outputs.metrics_path,
        &first.outputs.trajectory_png,
        &first.outputs.map_png,
    ] {
        assert!(path.is_file(), "{}", path.display());
    }
    // The run's own recording holds the scans and odometry: replaying it reproduces the run.
    let recording = dir.join("run/recording.mcap");
    let second = offline(&recording, &dir.join("replay"));
    assert_eq!(second.trajectory.len(), first.trajectory.len());
    for (a, b) in first.trajectory.iter().zip(&second.trajectory) {
        assert_eq!(a.stamp_secs, b.stamp_secs);
        assert!(
            (a.world_from_sensor.inverse() * b.world_from_sensor)
                .translation
                .vector
                .norm()
                < 1e-9
        );
    }
}

#[test]
fn run_recording_carries_foxglove_map_trajectory_and_ground_truth() {
    let dir = scratch("foxglove");
    let input = sim_file(&dir, 3.0);
    offline(&input, &dir.join("run"));
    let (input_topics, _) = list_topics(&input).unwrap();
    assert!(
        input_topics
            .iter()
            .any(|t| t.topic == TOPIC_GT_POSE && t.schema_name == "foxglove.PoseInFrame")
    );
    let (topics, warning) = list_topics(&dir.join("run/recording.mcap")).unwrap();
    assert!(warning.is_none());
    let schema = |topic: &str| {
        topics
            .iter()
            .find(|t| t.topic == topic)
            .map(|t| t.schema_name.as_str())
    };
    assert_eq!(schema("/tf"), Some("foxglove.FrameTransform"));
    assert_eq!(schema("/foxglove/pose"), Some("foxglove.PoseInFrame"));
    assert_eq!(schema("/foxglove/map/level0"), Some("foxglove.PointCloud"));
    assert_eq!(schema("/egomap/pose"), Some("egomap.v1.PoseEstimate"));
    assert_eq!(schema("/egomap/scan"), Some("egomap.v1.Scan"));
    let poses = topics.iter().find(|t| t.topic == "/tf").unwrap().messages;
    let scans = topics
        .iter()
        .find(|t| t.topic == "/egomap/scan")
        .unwrap()
        .messages;
    assert_eq!(poses, scans);
}

fn egomap(args: &[&std::ffi::OsStr]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_egomap"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn run_on_a_truncated_recording_processes_the_scans_before_the_damage() {
    let dir = scratch("truncated");
    // Small chunks, so that the cut leaves complete chunks before it however fast the writer
    // runs (with the default 1 s interval a fast release build writes a single chunk).
    let input = dir.join("sim.mcap");
    let small_chunks = egomap::io::mcap::record::RecorderConfig {
        chunk_bytes: 256 * 1024,
        ..Default::default()
    };
    write_sim_mcap(&input, &flight(4.0), &small_chunks).unwrap();
    let bytes = std::fs::read(&input).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let mut scans = McapScans::open(&cut, ReadOptions::default()).unwrap();
    let summary = run_offline(
        &egomap::Config::default(),
        scans.by_ref(),
        None,
        &RunOptions::new(&dir.join("out")),
    )
    .unwrap();
    assert!(scans.warning().is_some(), "a truncated file warns");
    let whole = read_recording(&input, ReadOptions::default())
        .unwrap()
        .scans
        .len();
    assert!(summary.outputs.metrics.scans > 0 && summary.outputs.metrics.scans < whole);
}

#[test]
fn run_rejects_a_file_that_is_no_mcap_and_a_topic_with_an_unknown_schema() {
    let dir = scratch("bad");
    let junk = dir.join("junk.mcap");
    std::fs::write(&junk, b"not an mcap file at all").unwrap();
    let out = egomap(&[
        "run".as_ref(),
        junk.as_os_str(),
        "--out".as_ref(),
        dir.join("o1").as_os_str(),
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("not an MCAP file"));
    let input = sim_file(&dir, 2.0);
    let out = egomap(&[
        "run".as_ref(),
        input.as_os_str(),
        "--topic".as_ref(),
        TOPIC_GT_POSE.as_ref(),
        "--out".as_ref(),
        dir.join("o2").as_os_str(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("unsupported schema `foxglove.PoseInFrame`"),
        "{stderr}"
    );
}

#[test]
fn run_on_the_real_ros2_bag_without_point_clouds_lists_its_topics() {
    let Some(dir) = crate::support::test_data("mcap_sim") else {
        return;
    };
    let file = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .expect("an .mcap in mcap_sim");
    let out_dir = scratch("mcap_sim");
    let out = egomap(&[
        "run".as_ref(),
        file.as_os_str(),
        "--out".as_ref(),
        out_dir.as_os_str(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("no scans; topics:") && stderr.contains('/'),
        "{stderr}"
    );
}

#[test]
fn run_reads_a_foreign_ros2_pointcloud2_recording() {
    let Some(python) = std::env::var_os("EGOMAP_PYTHON") else {
        eprintln!("SKIPPED: EGOMAP_PYTHON is not set (a Python with the mcap packages)");
        return;
    };
    let dir = scratch("ros2");
    let file = dir.join("ros2.mcap");
    let script =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/write_ros2_pointcloud2.py");
    let status = Command::new(python)
        .arg(script)
        .arg(&file)
        .arg(dir.join("truth.json"))
        .status()
        .unwrap();
    assert!(status.success());
    let out = egomap(&[
        "run".as_ref(),
        file.as_os_str(),
        "--topic".as_ref(),
        "/ouster/points".as_ref(),
        "--out".as_ref(),
        dir.join("out").as_os_str(),
        "--no-recording".as_ref(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let metrics: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("out/metrics.json")).unwrap()).unwrap();
    assert_eq!(metrics["scans"], 3);
}
