//! A recorder killed with SIGKILL: the file is read back up to its last closed chunk.
//!
//! The test re-executes its own binary, running only [`recorder_child`] with
//! `EGOMAP_RECORDER_CHILD` set to the output path; the child records until it is killed.

use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use egomap::io::mcap::read::{self as mcap_read, McapReadError, ReadOptions};
use egomap::io::mcap::record::{Recorder, RecorderConfig};

use super::scratch;
use crate::wire::random_scan;

const CHILD_ENV: &str = "EGOMAP_RECORDER_CHILD";
/// The child's chunk interval: at most this much is lost.
const CHUNK_INTERVAL_SECS: f64 = 0.25;
/// Scheduling slack on a loaded machine, on top of the interval.
const SLACK_SECS: f64 = 1.0;

fn now_secs() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
}

/// Not a test on its own: records scans stamped with the wall clock every 10 ms, for at most
/// 60 s, when started by [`sigkill_loses_at_most_one_chunk_interval`].
#[test]
fn recorder_child() {
    let Some(path) = std::env::var_os(CHILD_ENV) else {
        return;
    };
    let config = RecorderConfig {
        chunk_interval_secs: CHUNK_INTERVAL_SECS,
        chunk_bytes: 64 << 20,
        ..Default::default()
    };
    let recorder = Recorder::create(Path::new(&path), &config).unwrap();
    let start = Instant::now();
    let mut seq = 0;
    while start.elapsed() < Duration::from_secs(60) {
        let mut scan = random_scan(seq, 2000);
        scan.seq = seq;
        scan.stamp_secs = now_secs();
        recorder.record_scan(Arc::new(scan), "lidar");
        seq += 1;
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn sigkill_loses_at_most_one_chunk_interval() {
    let path = scratch("killed.mcap");
    let _ = std::fs::remove_file(&path);
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "mcap::crash::recorder_child", "--nocapture"])
        .env(CHILD_ENV, &path)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    // Let it record for a while: several chunk intervals.
    let deadline = Instant::now() + Duration::from_secs(20);
    while std::fs::metadata(&path).map_or(0, |m| m.len()) < 200_000 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(1500));
    child.kill().unwrap(); // SIGKILL on Unix
    let killed_at = now_secs();
    child.wait().unwrap();

    let read = mcap_read::read_recording(&path, ReadOptions::default()).unwrap();
    assert!(read.errors.is_empty(), "{:?}", read.errors);
    assert!(
        matches!(read.warning, Some(McapReadError::Damaged { .. })),
        "a killed recording has no footer: {:?}",
        read.warning
    );
    let scans: Vec<_> = read.scans().collect();
    assert!(scans.len() > 10, "only {} scans recovered", scans.len());
    for (i, scan) in scans.iter().enumerate() {
        assert_eq!(
            scan.seq, i as u64,
            "recovered scans are the first ones, in order"
        );
        let mut expected = random_scan(i as u64, 2000);
        expected.seq = i as u64;
        expected.stamp_secs = scan.stamp_secs;
        assert_eq!(**scan, expected);
    }
    let lost_secs = killed_at - scans.last().unwrap().stamp_secs;
    assert!(
        lost_secs <= CHUNK_INTERVAL_SECS + SLACK_SECS,
        "lost the last {lost_secs:.3} s"
    );
}
