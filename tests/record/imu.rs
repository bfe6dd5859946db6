//! The simulated IMU in datasets (issue 12 item 4): `egomap sim` writes it into the MCAP file
//! (`/egomap/imu`, the mount in `egomap.imu`) and the folder (`imu.csv`, the mount in
//! `dataset.json`); `egomap run` feeds it to the pipeline from both, to the same trajectory; a
//! malformed or cut `imu.csv` is an error that names its line.

use std::path::Path;

use egomap::app::{RunOptions, RunSummary, SourceOptions, write_sim_mcap};
use egomap::io::mcap::read::{ReadOptions, leading_metadata, read_recording};
use egomap::sim::DatasetOptions;

use super::{assert_same_json, scratch, untimed, untimed_metrics};

/// A short flight through the mixed world with the IMU.
fn imu_flight(seconds: f64) -> DatasetOptions {
    DatasetOptions {
        seconds,
        world: "mixed".into(),
        imu: true,
        ..DatasetOptions::default()
    }
}

fn run(input: &Path, out: &Path) -> Result<RunSummary, egomap::app::RunError> {
    let mut options = RunOptions::new(out);
    options.record = false;
    let config = egomap::Config::default();
    egomap::app::run(&config, input, &SourceOptions::default(), &options, |_| {})
}

fn tum(s: &RunSummary) -> String {
    std::fs::read_to_string(&s.outputs.trajectory).unwrap()
}

#[test]
fn folder_and_mcap_with_the_imu_give_the_same_trajectory_and_use_every_sample() {
    let dir = scratch("imu-same-flight");
    let options = imu_flight(6.0);
    let dataset = dir.join("dataset");
    let written = egomap::sim::write_dataset(&dataset, &options).unwrap();
    let recording = dir.join("flight.mcap");
    let mcap = write_sim_mcap(&recording, &options, &Default::default()).unwrap();
    // 200 Hz over [0, 6 s] and one sample beyond.
    assert_eq!(written.imu_samples, 1202);
    let integrated = format!("imu: {} samples integrated", written.imu_samples);
    assert_eq!(mcap.imu_samples, written.imu_samples);
    let read = read_recording(&recording, ReadOptions::default()).unwrap();
    assert_eq!(read.imu.len(), written.imu_samples);
    let csv = egomap::io::imu_csv::read_imu_csv(&dataset.join("imu.csv")).unwrap();
    assert_eq!(
        read.imu, csv,
        "the folder and the file hold the same numbers"
    );
    let metadata = leading_metadata(&recording).unwrap();
    let mount = egomap::app::imu_mount_of(&metadata).unwrap();
    assert_eq!(mount, options.imu_mount());

    let (folder, file) = (
        run(&dataset, &dir.join("folder")).unwrap(),
        run(&recording, &dir.join("mcap")).unwrap(),
    );
    for s in [&folder, &file] {
        assert_eq!(s.imu.accepted, written.imu_samples as u64, "{s}");
        assert_eq!(s.imu.samples(), s.imu.accepted, "{s}");
        let mount = s.imu_mount.as_deref().unwrap_or_default();
        assert!(mount.starts_with("from the input"), "{s}");
        assert!(s.to_string().contains(&integrated), "{s}");
        assert_eq!(s.outputs.metrics.failed_scans, 0, "{s}");
    }
    assert_eq!(tum(&folder), tum(&file));
    assert_same_json(
        &untimed_metrics(&folder),
        &untimed_metrics(&file),
        "metrics",
    );
    assert_eq!(untimed(&folder), untimed(&file));

    // Without imu.csv the dataset runs as before the IMU: as one written without it.
    std::fs::remove_file(dataset.join("imu.csv")).unwrap();
    let without = run(&dataset, &dir.join("no-imu")).unwrap();
    assert_eq!(without.imu.samples(), 0);
    assert!(without.imu_mount.is_none());
    let plain = dir.join("plain");
    egomap::sim::write_dataset(
        &plain,
        &DatasetOptions {
            imu: false,
            ..options
        },
    )
    .unwrap();
    assert!(!plain.join("imu.csv").exists());
    let before = run(&plain, &dir.join("plain-run")).unwrap();
    assert_eq!(tum(&without), tum(&before));
    println!(
        "ATE with IMU and odometry {:?} m, odometry alone {:?} m",
        folder.outputs.metrics.ate_rmse_m, without.outputs.metrics.ate_rmse_m
    );
    assert_ne!(tum(&folder), tum(&without), "the IMU changes the run");
}

#[test]
fn imu_without_odometry_tracks_the_flight_from_the_folder() {
    let dir = scratch("imu-no-odom");
    let dataset = dir.join("dataset");
    egomap::sim::write_dataset(&dataset, &imu_flight(6.0)).unwrap();
    std::fs::remove_file(dataset.join("odom.tum")).unwrap();
    let s = run(&dataset, &dir.join("run")).unwrap();
    let m = &s.outputs.metrics;
    println!("{s}");
    assert_eq!(m.failed_scans, 0, "{s}");
    assert!(s.imu.accepted > 1000, "{s}");
    // A plumbing bound (samples, mount and clock paired right), not the pipeline's target.
    assert!(m.ate_rmse_m.is_some_and(|a| a < 0.5), "{s}");
}

/// The error `egomap run` gives for a dataset whose `imu.csv` is `text`.
fn csv_error(dir: &Path, name: &str, text: &str) -> String {
    let dataset = dir.join(name);
    egomap::sim::write_dataset(&dataset, &imu_flight(1.0)).unwrap();
    std::fs::write(dataset.join("imu.csv"), text).unwrap();
    match run(&dataset, &dir.join(format!("{name}-run"))) {
        Ok(s) => panic!("{name}: ran: {s}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn a_malformed_or_cut_imu_csv_is_an_error_naming_its_line() {
    let dir = scratch("imu-csv");
    let good = {
        let d = dir.join("good");
        egomap::sim::write_dataset(&d, &imu_flight(1.0)).unwrap();
        std::fs::read_to_string(d.join("imu.csv")).unwrap()
    };
    let mut lines: Vec<&str> = good.lines().collect();
    assert_eq!(lines[0], "stamp_s,wx,wy,wz,ax,ay,az");
    lines[4] = "0.015,0.1,abc,0.0,0.0,0.0,9.81";
    let e = csv_error(&dir, "word", &(lines.join("\n") + "\n"));
    assert!(
        e.contains("imu.csv") && e.contains("line 5") && e.contains("`abc`"),
        "{e}"
    );
    lines[4] = "0.015,0.1,0.2";
    let e = csv_error(&dir, "short", &(lines.join("\n") + "\n"));
    assert!(
        e.contains("line 5") && e.contains("3 numbers, expected 7"),
        "{e}"
    );
    lines[4] = "0.015,0.1,NaN,0.0,0.0,0.0,9.81";
    let e = csv_error(&dir, "nan", &(lines.join("\n") + "\n"));
    assert!(e.contains("line 5"), "{e}");
    // Cut in the middle of its last line: that line has no line end.
    let cut = &good[..good.len() - 7];
    let e = csv_error(&dir, "cut", cut);
    let last = format!("line {}", good.lines().count());
    assert!(e.contains("truncated") && e.contains(&last), "{e}");
    let e = csv_error(&dir, "headless", &good[good.find('\n').unwrap() + 1..]);
    assert!(e.contains("line 1") && e.contains("header"), "{e}");
    let e = csv_error(&dir, "empty", "");
    assert!(e.contains("header"), "{e}");
}

#[test]
fn egomap_sim_mcap_writes_the_imu_and_egomap_run_integrates_it() {
    let dir = scratch("imu-cli");
    let file = dir.join("flight.mcap");
    let os = |s: &str| std::ffi::OsString::from(s);
    let sim = super::egomap(&[
        &os("sim"),
        &os("--format"),
        &os("mcap"),
        &os("--out"),
        file.as_os_str(),
        &os("--seconds"),
        &os("2"),
    ]);
    let text = String::from_utf8_lossy(&sim.stdout).into_owned();
    assert!(
        sim.status.success(),
        "{}",
        String::from_utf8_lossy(&sim.stderr)
    );
    assert!(text.contains("402 IMU samples"), "{text}");
    let out = dir.join("run");
    let run = super::egomap(&[
        &os("run"),
        file.as_os_str(),
        &os("--out"),
        out.as_os_str(),
        &os("--no-recording"),
    ]);
    let text = String::from_utf8_lossy(&run.stdout).into_owned();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(
        text.contains("imu: 402 samples integrated") && text.contains("mount from the input"),
        "{text}"
    );
}
