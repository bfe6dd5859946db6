//! Recordings at the system level: simulated MCAP datasets with ground truth, offline runs and
//! replays through the pipeline, Foxglove channels, foreign and damaged inputs at `run` level.

use std::path::{Path, PathBuf};
use std::process::Command;

use egomap::app::{
    GroundTruth, McapScans, RunOptions, RunSummary, SourceOptions, TOPIC_GT_POSE,
    read_ground_truth, run_offline, write_sim_mcap,
};
use egomap::io::mcap::read::{ReadOptions, list_topics, read_recording};
use egomap::sim::DatasetOptions;

mod imu;

pub(crate) fn scratch(name: &str) -> PathBuf {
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
    let gt = GroundTruth::from(read_ground_truth(input).unwrap().poses);
    let mut scans = McapScans::open(input, ReadOptions::default()).unwrap();
    let summary = run_offline(
        &egomap::Config::default(),
        scans.by_ref(),
        Some(&gt),
        &RunOptions::new(out),
        |_| {},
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
    let truth = read_ground_truth(&path).unwrap();
    let (gt, bad) = (truth.poses, truth.malformed);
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
    assert_eq!(schema("/foxglove/map/level0"), Some("foxglove.VoxelGrid"));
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

pub(crate) fn egomap(args: &[&std::ffi::OsStr]) -> std::process::Output {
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
        |_| {},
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

/// The summary without the lines that hold times.
pub(crate) fn untimed(summary: &RunSummary) -> Vec<String> {
    let timed = ["  time/scan", "  stage medians", "  wall"];
    (summary.to_string().lines())
        .filter(|l| !timed.iter().any(|t| l.starts_with(t)))
        .map(str::to_owned)
        .collect()
}

/// `a` equals `b`, numbers to a relative 1e-9.
pub(crate) fn assert_same_json(a: &serde_json::Value, b: &serde_json::Value, path: &str) {
    use serde_json::Value;
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!(
                (x - y).abs() <= 1e-9 * x.abs().max(y.abs()),
                "{path}: {x} != {y}"
            );
        }
        (Value::Object(x), Value::Object(y)) => {
            let keys = |o: &serde_json::Map<String, Value>| o.keys().cloned().collect::<Vec<_>>();
            assert_eq!(keys(x), keys(y), "{path}");
            for (k, v) in x {
                assert_same_json(v, &y[k], &format!("{path}.{k}"));
            }
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{path}");
            for (i, (u, v)) in x.iter().zip(y).enumerate() {
                assert_same_json(u, v, &format!("{path}[{i}]"));
            }
        }
        _ => assert_eq!(a, b, "{path}"),
    }
}

/// `metrics.json` without the times.
pub(crate) fn untimed_metrics(summary: &RunSummary) -> serde_json::Value {
    let text = std::fs::read_to_string(&summary.outputs.metrics_path).unwrap();
    let mut json: serde_json::Value = serde_json::from_str(&text).unwrap();
    let keys = json.as_object_mut().unwrap();
    for timed in ["time_per_scan_ms", "register_and_update_ms"] {
        assert!(keys.remove(timed).is_some(), "{timed}");
    }
    json
}

#[test]
fn folder_and_mcap_runs_of_the_same_flight_give_the_same_outputs_and_summary() {
    // Issue 11 item 2: one runner for every source.
    let dir = scratch("same-flight");
    let options = flight(6.0);
    let dataset = dir.join("dataset");
    egomap::sim::write_dataset(&dataset, &options).unwrap();
    let recording = dir.join("flight.mcap");
    write_sim_mcap(&recording, &options, &Default::default()).unwrap();
    let config = egomap::Config::default();
    let run = |input: &Path, out: &str| {
        let mut options = RunOptions::new(&dir.join(out));
        options.record = false;
        let source = SourceOptions::default();
        egomap::app::run(&config, input, &source, &options, |_| {}).unwrap()
    };
    let (folder, mcap) = (run(&dataset, "folder"), run(&recording, "mcap"));
    let m = &folder.outputs.metrics;
    assert!(folder.accepted() >= 10, "{folder}");
    assert_eq!(m.gt_matched_poses, Some(folder.accepted()), "{folder}");
    assert!(m.ate_rmse_m.is_some() && m.gt_reason.is_none(), "{folder}");
    let tum = |s: &RunSummary| std::fs::read_to_string(&s.outputs.trajectory).unwrap();
    assert_eq!(tum(&folder), tum(&mcap));
    // Stamps travel as decimal text in a folder and as nanoseconds in MCAP, so derived figures
    // may part in the last bits; the trajectories above are the same to the printed digit.
    assert_same_json(
        &untimed_metrics(&folder),
        &untimed_metrics(&mcap),
        "metrics",
    );
    assert_eq!(untimed(&folder), untimed(&mcap));
}

#[test]
fn ground_truth_that_cannot_be_used_is_reported_in_the_metrics_and_the_summary() {
    let dir = scratch("gt-reason");
    let input = sim_file(&dir, 3.0);
    let shifted: Vec<_> = read_ground_truth(&input)
        .unwrap()
        .poses
        .into_iter()
        .map(|mut p| {
            p.stamp_secs = p.stamp_secs.map(|t| t + 100.0);
            p
        })
        .collect();
    let mut options = RunOptions::new(&dir.join("out"));
    options.record = false;
    let scans = McapScans::open(&input, ReadOptions::default()).unwrap();
    let gt = GroundTruth::from(shifted);
    let summary = run_offline(
        &egomap::Config::default(),
        scans,
        Some(&gt),
        &options,
        |_| {},
    )
    .unwrap();
    let m = &summary.outputs.metrics;
    assert_eq!(m.gt_matched_poses, Some(0));
    assert!(m.ate_rmse_m.is_none());
    let reason = m.gt_reason.as_deref().expect("a reason");
    assert!(reason.contains("no estimate within"), "{reason}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary.outputs.metrics_path).unwrap())
            .unwrap();
    assert_eq!(json["gt_reason"], reason);
    let text = summary.to_string();
    assert!(
        text.contains("ground truth: 0 of") && text.contains(reason),
        "{text}"
    );
}

/// Runs `egomap` with its whole address space limited to `bytes` (`RLIMIT_AS`), killed after
/// 60 s (a process short of memory can deadlock in its allocation-error hook: it did, when
/// `main` returned the error and anyhow symbolised a backtrace under `RUST_BACKTRACE=1`).
fn egomap_within(bytes: u64, program: &str, args: &[&std::ffi::OsStr]) -> std::process::Output {
    use std::os::unix::process::CommandExt;
    let mut command = Command::new(program);
    command
        .args(args)
        .env("RUST_BACKTRACE", "1")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped());
    // SAFETY: only async-signal-safe `setrlimit` runs between fork and exec.
    unsafe {
        command.pre_exec(move || {
            let limit = libc::rlimit {
                rlim_cur: bytes,
                rlim_max: bytes,
            };
            match libc::setrlimit(libc::RLIMIT_AS, &limit) {
                0 => Ok(()),
                _ => Err(std::io::Error::last_os_error()),
            }
        });
    }
    let mut child = command.spawn().unwrap();
    let started = std::time::Instant::now();
    while child.try_wait().unwrap().is_none() {
        if started.elapsed() > std::time::Duration::from_secs(60) {
            child.kill().unwrap();
            panic!("{program} {args:?} hung for 60 s within {bytes} bytes");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

#[test]
fn regression_issue18_damaged_mcap_files_warn_within_64_mib_in_run_and_replay() {
    // Issue 18 item 1: the ground-truth pre-pass of `run` and offline `replay` panicked or
    // aborted on these files. Now: a clean error that says where reading stopped, in a process
    // whose whole address space (binary, stacks, heap) is limited to 64 MiB.
    const LIMIT: u64 = 64 << 20;
    let shell = egomap_within(LIMIT, "sh", &["-c".as_ref(), "ulimit -v".as_ref()]);
    assert_eq!(
        String::from_utf8_lossy(&shell.stdout).trim(),
        "65536",
        "the limit holds"
    );
    let dir = scratch("damaged");
    let whole = dir.join("whole.mcap");
    write_sim_mcap(&whole, &flight(20.0), &Default::default()).unwrap();
    let mut bytes = std::fs::read(&whole).unwrap();
    bytes[871_379] ^= 0xff;
    let mut inputs = vec![dir.join("flipped.mcap")];
    std::fs::write(&inputs[0], &bytes).unwrap();
    let corpus = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz_corpus/mcap");
    for name in crate::fuzz::ISSUE_18_MCAP {
        let path = dir.join(format!("{name}.mcap"));
        std::fs::copy(corpus.join(name), &path).unwrap();
        inputs.push(path);
    }
    let out = dir.join("out");
    for input in &inputs {
        let run = ["run".as_ref(), input.as_os_str(), "--no-recording".as_ref()];
        let replay = ["replay".as_ref(), input.as_os_str()];
        for args in [&run[..], &replay[..]] {
            let args = [args, &["--out".as_ref(), out.as_os_str()]].concat();
            let output = egomap_within(LIMIT, env!("CARGO_BIN_EXE_egomap"), &args);
            let stderr = String::from_utf8_lossy(&output.stderr);
            assert_eq!(output.status.code(), Some(1), "{args:?}: {stderr}");
            assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
            assert!(stderr.contains("no scans (") && stderr.contains("after 0 messages"));
        }
    }
}

#[test]
fn a_damaged_chunk_keeps_every_scan_and_true_pose_before_it() {
    let dir = scratch("damaged-later");
    let input = dir.join("sim.mcap");
    let small_chunks = egomap::io::mcap::record::RecorderConfig {
        chunk_bytes: 256 * 1024,
        ..Default::default()
    };
    write_sim_mcap(&input, &flight(6.0), &small_chunks).unwrap();
    let whole = read_recording(&input, ReadOptions::default()).unwrap();
    let mut bytes = std::fs::read(&input).unwrap();
    let at = bytes.len() / 2;
    bytes[at] ^= 0xff;
    let damaged = dir.join("damaged.mcap");
    std::fs::write(&damaged, &bytes).unwrap();
    let truth = read_ground_truth(&damaged).unwrap();
    assert!(truth.warning.is_some());
    assert!(!truth.poses.is_empty() && truth.poses.len() < whole.scans.len());
    let mut options = RunOptions::new(&dir.join("out"));
    options.record = false;
    let summary = egomap::app::run(
        &egomap::Config::default(),
        &damaged,
        &SourceOptions::default(),
        &options,
        |_| {},
    )
    .unwrap();
    let scans = summary.outputs.metrics.scans;
    assert!(scans > 0 && scans < whole.scans.len(), "{summary}");
    assert!(summary.warning.is_some() && summary.to_string().contains("warning: "));
    assert!(
        summary
            .outputs
            .metrics
            .gt_reason
            .as_deref()
            .is_some_and(|r| r.contains("damage")),
        "{summary}"
    );
}

#[test]
fn run_on_a_single_frame_says_what_it_takes() {
    // Issue 18 item 8: `egomap run file.pcd` said "Not a directory (os error 20)".
    let dir = scratch("single-frame");
    let frame = dir.join("frame.pcd");
    let cloud = egomap::io::PointCloud::from_positions(vec![nalgebra::Vector3::new(1.0, 2.0, 3.0)]);
    egomap::io::pcd::write_pcd(&frame, &cloud, egomap::io::pcd::Encoding::Binary).unwrap();
    let out = egomap(&[
        "run".as_ref(),
        frame.as_os_str(),
        "--out".as_ref(),
        dir.join("o").as_os_str(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("not a folder of frames or an MCAP file"),
        "{stderr}"
    );
    assert!(!stderr.contains("os error 20"), "{stderr}");
}

#[test]
fn regression_issue18_a_folder_whose_frames_all_fail_ends_with_a_summary_and_reasons() {
    // Issue 18 item 6: it ended with only "trajectory.png: nothing to draw".
    let dir = scratch("all-fail");
    let frames = dir.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    std::fs::write(frames.join("000.pcd"), b"VERSION 0.7\nnot a pcd").unwrap();
    std::fs::write(frames.join("001.bin"), [0u8; 1001]).unwrap();
    std::fs::write(frames.join("002.pcd"), b"").unwrap();
    let out_dir = dir.join("out");
    let out = egomap(&[
        "run".as_ref(),
        frames.as_os_str(),
        "--out".as_ref(),
        out_dir.as_os_str(),
    ]);
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert!(!out.status.success(), "{stdout}");
    assert!(
        stdout.contains("scans 0  failed 0  unreadable 3"),
        "{stdout}"
    );
    for name in ["000.pcd", "001.bin", "002.pcd"] {
        assert!(
            stdout
                .lines()
                .any(|l| l.starts_with("  unreadable: ") && l.contains(name)),
            "{name}: {stdout}"
        );
    }
    // Item 8: a KITTI `.bin` of odd size is no header lie.
    assert!(
        stdout.contains("001.bin: wrong size: 1001 bytes"),
        "{stdout}"
    );
    assert!(!stdout.contains("header lies: 1001"), "{stdout}");
    assert!(stderr.contains("no scan got a pose"), "{stderr}");
    let metrics: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out_dir.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(metrics["scans"], 0);
}
