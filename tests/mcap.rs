//! MCAP recording and reading: round trips, truncation, a killed recorder, foreign files.

mod crash;
mod python;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use egomap::Scan;
use egomap::io::mcap::read::{
    self as mcap_read, McapReadError, ReadOptions, Record, RecordingReader,
};
use egomap::io::mcap::record::{self as mcap_record, Entry, Recorder, RecorderConfig};
use egomap::wire::proto;

use crate::wire::random_scan;

/// A fresh path in the target directory's scratch folder.
pub fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("mcap");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// A pose estimate for scan `scan`, with distinct numbers in every field.
pub fn pose_for(scan: &Scan) -> proto::PoseEstimate {
    let s = scan.seq as f64;
    proto::PoseEstimate {
        scan_seq: scan.seq,
        stamp_secs: scan.stamp_secs,
        world_from_sensor: Some(proto::Pose {
            translation: Some(proto::Vec3 {
                x: s,
                y: -s,
                z: 0.5,
            }),
            rotation: Some(proto::Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.6,
                w: 0.8,
            }),
        }),
        covariance: (0..36).map(|i| i as f64 * 1e-4).collect(),
        world_from_base: None,
        timings: Some(proto::StageTimings {
            registration_ms: 3.5,
            total_ms: 5.0,
            ..Default::default()
        }),
        registration: Some(proto::RegistrationSummary {
            scan_seq: scan.seq,
            iterations: 7,
            termination: proto::Termination::Converged as i32,
            inliers: 1234,
            residual: 0.25,
            candidates: 2000,
            neighbourhoods: proto::Neighbourhoods::Topology as i32,
        }),
        frame_id: "world".into(),
        child_frame_id: "lidar".into(),
    }
}

/// `n` scans of `points` points with increasing seq and stamp.
pub fn scans(n: usize, points: usize) -> Vec<Scan> {
    (0..n)
        .map(|i| {
            let mut s = random_scan(100 + i as u64, points);
            s.seq = i as u64;
            s.stamp_secs = 1_700_000_000.0 + 0.1 * i as f64;
            s
        })
        .collect()
}

/// Records every scan followed by its pose and returns the recorder's statistics.
pub fn record(path: &Path, scans: &[Scan], config: &RecorderConfig) -> mcap_record::RecorderStats {
    let recorder = Recorder::create(path, config).unwrap();
    for scan in scans {
        assert!(
            recorder.record_scan(Arc::new(scan.clone()), "lidar"),
            "dropped"
        );
        assert!(
            recorder.record(Entry::Pose(Box::new(pose_for(scan)))),
            "dropped"
        );
    }
    recorder.finish().unwrap()
}

fn roomy() -> RecorderConfig {
    RecorderConfig {
        queue_len: 10_000,
        chunk_bytes: 16 << 10,
        ..Default::default()
    }
}

#[test]
fn recording_round_trips_scans_and_poses() {
    let path = scratch("round_trip.mcap");
    let written = scans(20, 500);
    let stats = record(&path, &written, &roomy());
    assert_eq!(stats.dropped, 0);
    assert_eq!(stats.messages[mcap_record::TOPIC_SCAN], 20);
    assert_eq!(stats.messages[mcap_record::TOPIC_POSE], 20);
    let read = mcap_read::read_recording(&path, ReadOptions::default()).unwrap();
    assert!(read.warning.is_none(), "{:?}", read.warning);
    assert!(read.errors.is_empty(), "{:?}", read.errors);
    let back: Vec<Scan> = read.scans().cloned().collect();
    assert_eq!(back, written);
    let poses: Vec<_> = written.iter().map(pose_for).collect();
    assert_eq!(read.poses, poses);
    let log_times: Vec<u64> = read
        .scans
        .iter()
        .map(|r| match r {
            Record::Scan { log_time_ns, .. } => *log_time_ns,
            _ => unreachable!(),
        })
        .collect();
    assert_eq!(log_times[1], mcap_record::nanos(written[1].stamp_secs));
}

#[test]
fn topics_of_our_recording_are_listed_with_schemas() {
    let path = scratch("topics.mcap");
    let recorder = Recorder::create(&path, &roomy()).unwrap();
    recorder.record_scan(Arc::new(scans(1, 10)[0].clone()), "lidar");
    recorder.record(Entry::MapDelta(Box::default()));
    recorder.record(Entry::MapSnapshot(Box::default()));
    recorder.finish().unwrap();
    let (topics, warning) = mcap_read::list_topics(&path).unwrap();
    assert!(warning.is_none());
    let names: Vec<(&str, &str, &str)> = topics
        .iter()
        .map(|t| {
            assert_eq!(t.message_encoding, "protobuf");
            assert_eq!(t.schema_encoding, "protobuf");
            (t.topic.as_str(), t.schema_name.as_str(), "")
        })
        .collect();
    assert_eq!(
        names,
        vec![
            ("/egomap/map/delta", "egomap.v1.MapDelta", ""),
            ("/egomap/map/snapshot", "egomap.v1.MapSnapshot", ""),
            ("/egomap/scan", "egomap.v1.Scan", ""),
        ]
    );
}

/// Message counts of the complete chunks of a file, with the byte offset where each ends.
fn chunk_ends(bytes: &[u8]) -> Vec<(u64, usize)> {
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    summary
        .chunk_indexes
        .iter()
        .map(|index| {
            let messages = summary.stream_chunk(bytes, index).unwrap().count();
            (index.chunk_start_offset + index.chunk_length, messages)
        })
        .collect()
}

#[test]
fn truncated_file_is_read_up_to_its_last_complete_chunk() {
    let path = scratch("truncate_src.mcap");
    let written = scans(30, 300);
    record(&path, &written, &roomy());
    let bytes = std::fs::read(&path).unwrap();
    let ends = chunk_ends(&bytes);
    assert!(ends.len() >= 5, "want several chunks, got {}", ends.len());
    let cut_path = scratch("truncated.mcap");
    let step = (bytes.len() / 150).max(1);
    for cut in (8..bytes.len()).step_by(step).chain([bytes.len() - 1]) {
        std::fs::write(&cut_path, &bytes[..cut]).unwrap();
        let read = mcap_read::read_recording(&cut_path, ReadOptions::default()).unwrap();
        assert!(read.errors.is_empty(), "cut {cut}: {:?}", read.errors);
        assert!(
            matches!(read.warning, Some(McapReadError::Damaged { .. })),
            "cut {cut}: no warning"
        );
        let complete: usize = ends
            .iter()
            .filter(|(end, _)| *end as usize <= cut)
            .map(|e| e.1)
            .sum();
        let got = read.scans.len() + read.poses.len();
        assert!(
            got >= complete,
            "cut {cut}: read {got} < {complete} in complete chunks"
        );
        let back: Vec<Scan> = read.scans().cloned().collect();
        assert_eq!(back[..], written[..back.len()], "cut {cut}: not a prefix");
        let poses: Vec<_> = written[..read.poses.len()].iter().map(pose_for).collect();
        assert_eq!(read.poses, poses, "cut {cut}");
    }
}

#[test]
fn corrupt_bytes_lose_only_what_follows_them() {
    let path = scratch("corrupt_src.mcap");
    let written = scans(30, 300);
    record(&path, &written, &roomy());
    let bytes = std::fs::read(&path).unwrap();
    let ends = chunk_ends(&bytes);
    let bad_path = scratch("corrupt.mcap");
    for at in (100..bytes.len()).step_by(bytes.len() / 40) {
        let mut bad = bytes.clone();
        for b in &mut bad[at..(at + 16).min(bytes.len())] {
            *b ^= 0x5a;
        }
        std::fs::write(&bad_path, &bad).unwrap();
        let read = mcap_read::read_recording(&bad_path, ReadOptions::default()).unwrap();
        let before: usize = ends
            .iter()
            .filter(|(end, _)| (*end as usize) <= at)
            .map(|e| e.1)
            .sum();
        let back: Vec<Scan> = read.scans().cloned().collect();
        assert!(back.len() + read.poses.len() >= before, "at {at}");
        assert_eq!(back[..], written[..back.len()], "at {at}: not a prefix");
    }
}

#[test]
fn a_file_that_is_not_mcap_is_an_error() {
    let path = scratch("not.mcap");
    std::fs::write(&path, b"PCD v0.7 nothing to see").unwrap();
    assert!(matches!(
        RecordingReader::open(&path, ReadOptions::default()),
        Err(McapReadError::NotMcap(_))
    ));
    assert!(mcap_read::list_topics(&path).is_err());
}

#[test]
fn an_unknown_schema_on_the_scan_topic_is_a_clear_error() {
    let path = crate::support::test_data("mcap_sim").map(|d| d.join("nav2_turtlebot.mcap"));
    let Some(path) = path else { return };
    let options = ReadOptions {
        scan_topic: Some("/odom".into()),
        ..Default::default()
    };
    let read = mcap_read::read_recording(&path, options).unwrap();
    assert!(!read.errors.is_empty());
    let message = read.errors[0].to_string();
    assert!(
        message.contains("/odom") && message.contains("nav_msgs/msg/Odometry"),
        "{message}"
    );
}

#[test]
fn foreign_ros2_file_lists_its_topics() {
    let Some(dir) = crate::support::test_data("mcap_sim") else {
        return;
    };
    let path = dir.join("nav2_turtlebot.mcap");
    let (topics, warning) = mcap_read::list_topics(&path).unwrap();
    assert!(warning.is_none(), "{warning:?}");
    let names: Vec<&str> = topics.iter().map(|t| t.topic.as_str()).collect();
    for expected in ["/odom", "/tf", "/tf_static", "/amcl_pose"] {
        assert!(names.contains(&expected), "{expected} not in {names:?}");
    }
    assert!(
        topics
            .iter()
            .all(|t| t.message_encoding == "cdr" && t.messages > 0)
    );
    let read = mcap_read::read_recording(&path, ReadOptions::default()).unwrap();
    assert!(read.warning.is_none() && read.errors.is_empty());
    assert_eq!(read.scans.len(), 0, "the file has no point clouds");
}

#[test]
fn a_full_queue_drops_and_counts_without_blocking() {
    let path = scratch("drops.mcap");
    let config = RecorderConfig {
        queue_len: 1,
        ..Default::default()
    };
    let recorder = Recorder::create(&path, &config).unwrap();
    let scan = Arc::new(scans(1, 20_000)[0].clone());
    let sent = 2000;
    let accepted = (0..sent)
        .filter(|_| recorder.record_scan(scan.clone(), "lidar"))
        .count() as u64;
    assert_eq!(recorder.dropped(), sent - accepted);
    assert!(
        recorder.dropped() > 0,
        "a queue of 1 cannot take {sent} 20k-point scans at once"
    );
    let stats = recorder.finish().unwrap();
    assert_eq!(stats.messages[mcap_record::TOPIC_SCAN], accepted);
    assert_eq!(stats.dropped, sent - accepted);
}

#[test]
fn regression_issue18_a_file_cut_at_100_bytes_says_truncated() {
    // It said "chunk (de)compressed length exceeds limit".
    let path = scratch("cut100-source.mcap");
    record(&path, &scans(5, 2000), &RecorderConfig::default());
    let cut = scratch("cut100.mcap");
    std::fs::write(&cut, &std::fs::read(&path).unwrap()[..100]).unwrap();
    let read = mcap_read::read_recording(&cut, ReadOptions::default()).unwrap();
    assert_eq!(read.scans.len(), 0);
    let warning = read.warning.expect("a warning");
    assert!(warning.to_string().contains("truncated"), "{warning}");
    // A cut inside a chunk larger than the reader's bound is refused before reading it.
    let bytes =
        std::fs::read(crate::fuzz::corpus_dir("mcap").join("regression-issue18-cut-at-100-bytes"))
            .unwrap();
    let mut reader = RecordingReader::with_source_len(
        std::io::Cursor::new(&bytes),
        Path::new("cut"),
        ReadOptions::default(),
        bytes.len() as u64,
    );
    assert_eq!(reader.by_ref().count(), 0);
    let warning = reader.warning().expect("a warning");
    assert!(
        matches!(warning, McapReadError::Truncated { len: 100, .. }),
        "{warning:?}"
    );
    assert!(warning.to_string().contains("truncated"), "{warning}");
}
