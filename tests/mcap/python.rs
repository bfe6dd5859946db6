//! Independent readers and writers: the Python `mcap` packages (what Foxglove relies on).
//!
//! Runs when `EGOMAP_PYTHON` names a Python with `mcap`, `mcap-protobuf-support`,
//! `mcap-ros2-support` and `protobuf` (`.ci/run` creates `target/pyenv`); skips otherwise.

use std::path::{Path, PathBuf};
use std::process::Command;

use egomap::io::mcap::read::{self as mcap_read, ReadOptions, Record};
use egomap::io::mcap::record::{Entry, Recorder};
use egomap::wire::proto;

use super::{pose_for, roomy, scans, scratch};

fn python() -> Option<PathBuf> {
    match std::env::var_os("EGOMAP_PYTHON") {
        Some(p) => Some(PathBuf::from(p)),
        None => {
            eprintln!("SKIPPED: EGOMAP_PYTHON is not set (a Python with the mcap packages)");
            None
        }
    }
}

fn script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/python")
        .join(name)
}

fn run(python: &Path, args: &[&std::ffi::OsStr]) -> String {
    let out = Command::new(python).args(args).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{args:?} failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

/// A delta with one changed cell and its surfel.
fn delta(seq: u64) -> proto::MapDelta {
    let state = proto::MapState {
        scan_seq: seq,
        stamp_secs: seq as f64,
        scans_integrated: seq + 1,
    };
    let change = proto::CellChange {
        index: Some(proto::CellIndex { x: -3, y: 4, z: 0 }),
        state: proto::CellState::Occupied as i32,
        log_odds: 0.85,
        point_count: 12,
        surfel: Some(proto::Surfel {
            covariance_upper: vec![1e-2, 0.0, 0.0, 1e-2, 0.0, 1e-6],
            eigenvalues: vec![1e-6, 1e-2, 1e-2],
            point_count: 12,
            ..Default::default()
        }),
    };
    proto::MapDelta {
        state: Some(state),
        levels: vec![proto::LevelDelta {
            level: 0,
            cell_size_m: 0.5,
            changed: vec![change],
            ..Default::default()
        }],
        ..Default::default()
    }
}

#[test]
fn python_mcap_decodes_every_channel_of_our_recording() {
    let Some(python) = python() else { return };
    let path = scratch("python_check.mcap");
    let written = scans(5, 200);
    let recorder = Recorder::create(&path, &roomy()).unwrap();
    for scan in &written {
        recorder.record(Entry::WireScan(Box::new(egomap::wire::scan_to_proto(
            scan, "lidar",
        ))));
        recorder.record(Entry::Pose(Box::new(pose_for(scan))));
        recorder.record(Entry::MapDelta(Box::new(delta(scan.seq))));
        let odom = egomap::OdomSample {
            stamp_secs: scan.stamp_secs,
            odom_from_sensor: nalgebra::Isometry3::translation(scan.seq as f64, 0.0, 0.0),
        };
        recorder.record(Entry::Odometry(Box::new((&odom).into())));
    }
    recorder.record(Entry::Status(Box::new(proto::Status {
        robot: "r1".into(),
        scans_received: 5,
        scan_time: Some(proto::TimingStats::default()),
        ..Default::default()
    })));
    recorder.record(Entry::MapSnapshot(Box::new(proto::MapSnapshot {
        levels: vec![proto::MapLevel {
            level: 0,
            cell_size_m: 0.5,
            cells_per_axis: 32,
            points_xyz: vec![1.0, 2.0, 3.0],
            ..Default::default()
        }],
        ..Default::default()
    })));
    recorder.finish().unwrap();
    let report = run(
        &python,
        &[script("check_mcap.py").as_os_str(), path.as_os_str()],
    );
    // The script prints `topic schema count` per channel and the first scan's numbers.
    assert!(report.contains("/egomap/scan egomap.v1.Scan 5"), "{report}");
    assert!(
        report.contains("/egomap/pose egomap.v1.PoseEstimate 5"),
        "{report}"
    );
    assert!(
        report.contains("/egomap/map/delta egomap.v1.MapDelta 5"),
        "{report}"
    );
    assert!(
        report.contains("/egomap/map/snapshot egomap.v1.MapSnapshot 1"),
        "{report}"
    );
    let first = &written[0];
    let expected = format!(
        "first scan seq {} points {} x0 {:.6}",
        first.seq,
        first.points.len(),
        first.points[0].position.x
    );
    assert!(report.contains(&expected), "{expected} not in\n{report}");
}

#[test]
fn ros2_pointcloud2_from_python_writer_is_read() {
    let Some(python) = python() else { return };
    let path = scratch("ros2_pointcloud2.mcap");
    let truth = scratch("ros2_pointcloud2.json");
    run(
        &python,
        &[
            script("write_ros2_pointcloud2.py").as_os_str(),
            path.as_os_str(),
            truth.as_os_str(),
        ],
    );
    let truth: serde_json::Value = serde_json::from_slice(&std::fs::read(&truth).unwrap()).unwrap();
    let (topics, _) = mcap_read::list_topics(&path).unwrap();
    assert!(
        topics
            .iter()
            .all(|t| t.schema_name == "sensor_msgs/msg/PointCloud2")
    );
    let read = mcap_read::read_recording(&path, ReadOptions::default()).unwrap();
    assert!(
        read.warning.is_none() && read.errors.is_empty(),
        "{:?}",
        read.errors
    );
    let clouds = truth["clouds"].as_array().unwrap();
    assert_eq!(read.scans.len(), clouds.len());
    for (record, cloud) in read.scans.iter().zip(clouds) {
        let Record::Scan { topic, scan, .. } = record else {
            unreachable!()
        };
        assert_eq!(topic, cloud["topic"].as_str().unwrap());
        let points = cloud["points"].as_array().unwrap();
        assert_eq!(scan.points.len(), points.len(), "{topic}");
        let first = cloud["first_point_time"].as_f64().unwrap();
        assert!(
            (scan.stamp_secs - first).abs() < 1e-6,
            "{topic}: stamp {} vs {first}",
            scan.stamp_secs
        );
        for (p, q) in scan.points.iter().zip(points) {
            let q: Vec<f64> = q
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            assert_eq!(p.position.cast::<f64>().as_slice(), &q[..3], "{topic}");
            let t_abs = scan.stamp_secs + f64::from(p.time_offset_secs);
            assert!(
                (t_abs - q[3]).abs() < 1e-6,
                "{topic}: time {t_abs} vs {}",
                q[3]
            );
            assert_eq!(f64::from(p.intensity), q[4], "{topic}");
            assert_eq!(f64::from(p.ring), q[5], "{topic}");
        }
    }
}

/// Issue 16: every `egomap run` writes a `recording.mcap` with the Foxglove channels and the
/// metadata record, whatever the input (a folder of frames, an MCAP file); with `--save-map`
/// also `map.ply`, read back by `plyfile`.
#[test]
fn every_run_records_foxglove_channels_and_metadata_read_by_python() {
    let Some(python) = python() else { return };
    let dir = scratch("run-recording");
    let options = egomap::sim::DatasetOptions {
        seconds: 3.0,
        ..Default::default()
    };
    let dataset = dir.join("dataset");
    egomap::sim::write_dataset(&dataset, &options).unwrap();
    let flight = dir.join("flight.mcap");
    egomap::app::write_sim_mcap(&flight, &options, &Default::default()).unwrap();
    let config = egomap::Config::default();
    // The folder with its odometry: without a prior the simulated MAV's yaw (up to 45° a scan)
    // leaves half of these six scans unregistered (issue 12), which is not this test's subject.
    for (input, out) in [(dataset, "folder"), (flight, "mcap")] {
        let mut run = egomap::app::RunOptions::new(&dir.join(out));
        run.save_map = Some(dir.join(out).join("map"));
        let source = egomap::app::SourceOptions::default();
        let summary = egomap::app::run(&config, &input, &source, &run, |_| {}).unwrap();
        assert!(summary.accepted() >= 4, "{summary}");
        let recording = dir.join(out).join("recording.mcap");
        let listing = self::run(
            &python,
            &[
                script("check_recording.py").as_os_str(),
                recording.as_os_str(),
            ],
        );
        for line in [
            "channel /foxglove/map/level0 foxglove.VoxelGrid",
            "channel /foxglove/scan foxglove.PointCloud",
            "channel /foxglove/odometry foxglove.Odometry",
            "channel /foxglove/path foxglove.PosesInFrame",
            "channel /tf foxglove.FrameTransform",
            "metadata egomap config version",
        ] {
            assert!(listing.contains(line), "{out}: no `{line}` in\n{listing}");
        }
        assert!(
            listing.contains(&format!("version {}", env!("CARGO_PKG_VERSION"))),
            "{listing}"
        );
        let ply = dir.join(out).join("map").join("map.ply");
        let read = self::run(
            &python,
            &[script("read_ply.py").as_os_str(), ply.as_os_str()],
        );
        let vertices = read
            .lines()
            .filter(|l| !l.starts_with("properties"))
            .count();
        assert!(vertices > 100, "{out}: {vertices} vertices");
        assert!(
            read.starts_with("properties x y z nx ny nz level value"),
            "{read}"
        );
    }
}
