//! `egomap demo` as a library call: a short live flight over loopback Zenoh, its outputs, and
//! the offline replay of its recording reproducing the live trajectory.

use egomap::app::demo::{DemoOptions, run_demo};
use egomap::app::{McapScans, RunOptions, run_offline};
use egomap::io::mcap::read::ReadOptions;

#[test]
fn short_demo_flight_writes_its_outputs_tracks_well_and_replays_identically() {
    let out = std::env::temp_dir().join(format!("egomap-demo-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let options = DemoOptions {
        out_dir: out.clone(),
        seconds: 8.0,
        progress: false,
        ..DemoOptions::default()
    };
    let summary = run_demo(&options).unwrap();
    for name in [
        "recording.mcap",
        "trajectory.png",
        "map.png",
        "metrics.json",
        "trajectory.tum",
    ] {
        assert!(out.join(name).is_file(), "{name} missing");
    }
    // Every scan without a pose is one the pipeline refused (none lost on the way).
    assert_eq!(
        summary.scans_without_pose as u64,
        summary.server.scans_failed
    );
    assert!(
        summary.scans_without_pose * 5 < summary.scans_published,
        "{summary:?}"
    );
    assert_eq!(summary.server.scans_dropped, 0);
    let m = &summary.outputs.metrics;
    let ate = m.ate_rmse_m.expect("ground truth");
    assert!(
        ate < 1.0,
        "ATE {ate} m (a plumbing bound, not the pipeline target)"
    );
    assert!(
        summary.queries.answered > 0 && summary.queries.failed == 0,
        "{:?}",
        summary.queries
    );
    // Replay the live recording offline: the same pipeline on the same inputs, same poses.
    let mut scans = McapScans::open(&out.join("recording.mcap"), ReadOptions::default()).unwrap();
    let mut run = RunOptions::new(&out.join("replay"));
    run.record = false;
    let replay = run_offline(&options.config, scans.by_ref(), None, &run, |_| {}).unwrap();
    assert_eq!(replay.outputs.metrics.scans, m.scans);
    let live = std::fs::read_to_string(out.join("trajectory.tum")).unwrap();
    let again = std::fs::read_to_string(out.join("replay/trajectory.tum")).unwrap();
    assert_eq!(live, again);
}
