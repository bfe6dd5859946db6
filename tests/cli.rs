//! The binary as a user runs it: from a folder with no configuration file anywhere (serve,
//! query, record with the built-in configs), offline runs of a folder without stamps
//! (`--frame-period`, unmatched ground truth with a warning and a reason, `--n-scans` /
//! `--skip`, the files a run writes), and what `RUST_LOG`, `-v` and `-q` change.

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn egomap(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_egomap"));
    command
        .current_dir(dir)
        .env_remove("ZENOH_CONFIG")
        .env_remove("EGOMAP_CONFIG")
        .env_remove("RUST_LOG")
        .args(args)
        .stdin(Stdio::null());
    for (k, v) in env {
        command.env(k, v);
    }
    command.output().expect("run egomap")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// A 2 Hz rotating-2D sim dataset of 4 s (8 scans, no IMU) in `dir/sim`, and its frames alone
/// (no stamps, no ground truth, no odometry) in `dir/frames`.
fn two_hz_folder(dir: &Path) {
    let out = egomap(
        dir,
        &[
            "sim",
            "--out",
            "sim",
            "--seconds",
            "4",
            "--world",
            "indoor",
            "--no-imu",
        ],
        &[],
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    std::fs::create_dir(dir.join("frames")).unwrap();
    for entry in std::fs::read_dir(dir.join("sim/frames")).unwrap() {
        let path = entry.unwrap().path();
        std::fs::copy(&path, dir.join("frames").join(path.file_name().unwrap())).unwrap();
    }
    // The dataset run without its odometry prior: the same inputs as the bare frames.
    std::fs::remove_file(dir.join("sim/odom.tum")).unwrap();
}

/// The pose columns of a TUM file.
fn poses(path: &Path) -> Vec<Vec<f64>> {
    (std::fs::read_to_string(path).unwrap().lines())
        .filter(|l| !l.starts_with('#'))
        .map(|l| l.split_whitespace().map(|v| v.parse().unwrap()).collect())
        .collect()
}

#[test]
fn a_folder_without_stamps_runs_with_frame_period_and_warns_on_unmatched_ground_truth() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    two_hz_folder(dir);
    let run = |out: &str, input: &str, extra: &[&str], env: &[(&str, &str)]| {
        let mut args = vec!["run", input, "--out", out, "--no-recording"];
        args.extend_from_slice(extra);
        let output = egomap(dir, &args, env);
        assert!(output.status.success(), "{}", text(&output.stderr));
        output
    };
    let dataset = run("dataset", "sim", &[], &[]);
    let gt = ["--gt", "sim/gt.tum"];
    let periodic = run(
        "periodic",
        "frames",
        &[&gt[..], &["--frame-period", "0.5"]].concat(),
        &[],
    );
    let reference = poses(&dir.join("dataset/trajectory.tum"));
    let same = poses(&dir.join("periodic/trajectory.tum"));
    assert_eq!(reference.len(), 8, "{}", text(&dataset.stdout));
    assert_eq!(same.len(), reference.len());
    for (a, b) in reference.iter().zip(&same) {
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() < 1e-9, "{a:?} vs {b:?}");
        }
    }
    assert!(text(&periodic.stdout).contains("8 of 8 poses matched"));
    // Without --frame-period the frames are taken 10 Hz apart: 2 of 8 match the 2 Hz truth.
    let unmatched = run("unmatched", "frames", &gt, &[]);
    let stderr = text(&unmatched.stderr);
    assert!(
        stderr.contains("WARN") && stderr.contains("--frame-period"),
        "{stderr}"
    );
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("unmatched/metrics.json")).unwrap())
            .unwrap();
    let reason = metrics["gt_reason"].as_str().unwrap_or_default();
    assert!(reason.contains("frame times"), "{metrics}");
    // RUST_LOG=error hides the warning; -v adds egomap's debug messages.
    let silent = run("silent", "frames", &gt, &[("RUST_LOG", "error")]);
    assert!(
        !text(&silent.stderr).contains("WARN"),
        "{}",
        text(&silent.stderr)
    );
    let verbose = run("verbose", "frames", &[&gt[..], &["-v"]].concat(), &[]);
    assert!(
        text(&verbose.stderr).contains("DEBUG"),
        "{}",
        text(&verbose.stderr)
    );
    assert!(!text(&unmatched.stderr).contains("DEBUG"));
    let quiet = run("quiet", "frames", &[&gt[..], &["-qq"]].concat(), &[]);
    assert!(!text(&quiet.stderr).contains("WARN"));
    // --skip / --n-scans, and the files of a run.
    run("window", "frames", &["--skip", "2", "--n-scans", "3"], &[]);
    assert_eq!(poses(&dir.join("window/trajectory.tum")).len(), 3);
    let kitti = std::fs::read_to_string(dir.join("window/trajectory.kitti")).unwrap();
    assert_eq!(kitti.lines().count(), 3);
    assert!(kitti.lines().all(|l| l.split_whitespace().count() == 12));
    let used = std::fs::read_to_string(dir.join("window/config.toml")).unwrap();
    assert_eq!(
        egomap::Config::from_toml_str(&used).unwrap(),
        egomap::Config::default()
    );
    let tum = std::fs::read_to_string(dir.join("window/trajectory.tum")).unwrap();
    assert!(tum.starts_with("# world_from_sensor"), "{tum}");
    assert!(dir.join("window/trajectory_base.tum").is_file());
}

/// A free TCP port on 127.0.0.1.
fn free_port() -> u16 {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    listener.local_addr().unwrap().port()
}

/// Kills the child when the test ends.
struct Reaper(std::process::Child);

impl Drop for Reaper {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn serve_query_and_record_run_from_a_folder_without_config_files() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let serve = Command::new(env!("CARGO_BIN_EXE_egomap"))
        .current_dir(dir)
        .env_remove("ZENOH_CONFIG")
        .env_remove("EGOMAP_CONFIG")
        .args(["serve", "--robot", "anywhere", "--listen", &endpoint])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start egomap serve");
    let _serve = Reaper(serve);
    let status_args = [
        "query",
        "--prefix",
        "egomap/anywhere",
        "--connect",
        &endpoint,
        "status",
    ];
    let started = Instant::now();
    let status = loop {
        let out = egomap(dir, &status_args, &[]);
        if out.status.success() {
            break text(&out.stdout);
        }
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "{}",
            text(&out.stderr)
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    assert!(status.contains("anywhere"), "{status}");
    let record = egomap(
        dir,
        &[
            "record",
            "--out",
            "rec.mcap",
            "--robot",
            "anywhere",
            "--connect",
            &endpoint,
            "--seconds",
            "1",
        ],
        &[],
    );
    assert!(record.status.success(), "{}", text(&record.stderr));
    assert!(dir.join("rec.mcap").is_file());
    let entries: Vec<_> = std::fs::read_dir(dir).unwrap().collect();
    assert_eq!(entries.len(), 1, "only the recording was written");
}
