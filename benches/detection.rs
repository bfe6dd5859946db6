//! The seed's obstacle-detection experiment (issue 14 item 5), one command:
//! `cargo bench --no-default-features --bench detection`.
//!
//! Every obstacle type (wall, poles of 10 and 2 cm, a 1 cm cable, a tree crown, a person) at
//! 1, 2, 5, 10, 20 and 30 m from a hovering and a passing MAV with the rotating 2D laser,
//! mapped through the real pipeline; P(detected) after 1 scan, 1 s and 3 s and the position
//! error (see `egomap::app::detection` for every definition); then the same with the scans
//! inserted at the odometry prior's poses (no registration: the map's own effect, without the
//! registration's errors); then the hovering MAV again with a rotator at 0.9875 Hz instead of
//! 1 Hz, whose scans' lines do not repeat the last scan's planes. `EGOMAP_DETECTION_TRIALS` sets the trials a cell (default 12). Writes `table.md`,
//! `trials.csv` and `detection.png` into `detection/`, `detection/odometry/` and
//! `detection/precessing/` under the target directory and prints the tables.
#![allow(clippy::unwrap_used)] // a benchmark that cannot set up fails loudly
#![allow(missing_docs)]

use std::path::PathBuf;
use std::time::Instant;

use egomap::app::detection::{DetectionOptions, Motion, run_detection, write_outputs};

fn out_dir() -> PathBuf {
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/target")));
    target.join("detection")
}

fn main() {
    // `cargo bench` passes `--bench`; a filter argument (as criterion takes) is not supported.
    let mut options = DetectionOptions::default();
    if let Some(trials) = std::env::var_os("EGOMAP_DETECTION_TRIALS") {
        let trials = trials.to_string_lossy();
        options.trials = trials
            .parse()
            .unwrap_or_else(|_| panic!("EGOMAP_DETECTION_TRIALS={trials}: not a count"));
    }
    run("registration, 1 Hz rotator", &options, out_dir());
    let odometry = DetectionOptions {
        registration: false,
        ..options.clone()
    };
    run(
        "odometry poses, 1 Hz rotator",
        &odometry,
        out_dir().join("odometry"),
    );
    let precessing = DetectionOptions {
        motions: vec![Motion::Hover],
        rotator_hz: 0.9875,
        ..options
    };
    run(
        "registration, 0.9875 Hz rotator, hovering",
        &precessing,
        out_dir().join("precessing"),
    );
}

fn run(name: &str, options: &DetectionOptions, dir: PathBuf) {
    let started = Instant::now();
    let report = run_detection(options, |done, total| {
        if done % 50 == 0 || done == total {
            eprintln!(
                "detection ({name}): {done} / {total} trials, {:.0} s",
                started.elapsed().as_secs_f64()
            );
        }
    })
    .unwrap();
    let markdown = write_outputs(&dir, &report).unwrap();
    println!("## {name}\n\n{markdown}");
    let refused: usize = report.trials.iter().map(|t| t.scans_refused).sum();
    println!(
        "{name}: {} trials, {} scans refused, {:.0} s; written to {}\n",
        report.trials.len(),
        refused,
        started.elapsed().as_secs_f64(),
        dir.display()
    );
}
