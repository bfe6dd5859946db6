//! The obstacle-detection experiment (issue 14, item 5) on a small instance: two obstacle
//! types at three distances, hovering and passing, three trials a cell.

use egomap::app::detection::{
    CHECKPOINT_SCANS, DetectionOptions, DetectionReport, DetectionRow, Motion, ObstacleKind,
    compact_markdown, full_markdown, run_detection, run_trial, trials_csv, write_outputs,
};

const TRIALS: usize = 3;

fn small() -> DetectionOptions {
    DetectionOptions {
        kinds: vec![ObstacleKind::Wall, ObstacleKind::Cable1cm],
        distances_m: vec![2.0, 5.0, 30.0],
        trials: TRIALS,
        ..DetectionOptions::default()
    }
}

fn row(
    report: &DetectionReport,
    kind: ObstacleKind,
    distance_m: f64,
    motion: Motion,
) -> &DetectionRow {
    report
        .rows
        .iter()
        .find(|r| r.kind == kind && r.distance_m == distance_m && r.motion == motion)
        .expect("every row is in the table")
}

#[test]
fn detection_experiment_small_instance() {
    let options = small();
    let mut calls = 0;
    let report = run_detection(&options, |_, _| calls += 1).unwrap();
    assert_eq!(calls, 2 * 3 * 2 * TRIALS);
    assert_eq!(report.trials.len(), 2 * 3 * 2 * TRIALS);
    assert_eq!(report.rows.len(), 2 * 3 * 2, "type × distance × motion");
    let last = CHECKPOINT_SCANS.len() - 1;
    for r in &report.rows {
        assert_eq!(r.trials, TRIALS);
        for c in 0..CHECKPOINT_SCANS.len() {
            let p = r.probability(c);
            assert!((0.0..=1.0).contains(&p), "{r:?}");
            assert!(r.detected[c] <= r.trials);
            // An error exactly when something was detected.
            assert_eq!(r.centre_error_m[c].is_some(), r.detected[c] > 0, "{r:?}");
            // The gate: the nearest obstacle cell's centre lies within one edge of the truth.
            if let (Some(e), Some(edge)) = (r.centre_error_m[c], r.cell_m[c]) {
                assert!((0.0..=edge).contains(&e), "{r:?}");
            }
        }
    }
    for t in &report.trials {
        assert_eq!(t.sightings.len(), CHECKPOINT_SCANS.len());
    }
    for motion in Motion::ALL {
        // A wall at 5 m is seen after 1 s and after 3 s in every trial, its nearest cell's
        // centre within half a fine cell plus the registration's error of the truth, the fine
        // level answering, and (nearly) nothing else occupied.
        let wall = row(&report, ObstacleKind::Wall, 5.0, motion);
        assert_eq!(wall.detected[1], TRIALS, "{wall:?}");
        assert_eq!(wall.detected[last], TRIALS, "{wall:?}");
        assert_eq!(wall.cell_m[last], Some(0.5), "{wall:?}");
        assert!(wall.centre_error_m[last].unwrap() < 0.5, "{wall:?}");
        // The map puts the wall at most one cell diagonal closer than it is, never farther
        // than half a cell.
        let range = wall.range_error_m[last].unwrap();
        assert!(
            (-0.5 * 3f64.sqrt() - 0.3..0.25).contains(&range),
            "{wall:?}"
        );
        assert!(wall.spurious_mean[last] <= 1.0, "{wall:?}");
        // A 1 cm cable is not seen more often at 30 m than at 2 m, and a wall at the laser's
        // 30 m range not more often after one scan than at 5 m.
        let (near, far) = (
            row(&report, ObstacleKind::Cable1cm, 2.0, motion),
            row(&report, ObstacleKind::Cable1cm, 30.0, motion),
        );
        assert!(
            far.detected[last] <= near.detected[last],
            "{near:?} {far:?}"
        );
        let far_wall = row(&report, ObstacleKind::Wall, 30.0, motion);
        assert!(far_wall.detected[0] <= wall.detected[0], "{far_wall:?}");
    }
    // Hovering 2 m from a cable across the line of sight (bearing within the field of view),
    // the cable is seen after 3 s.
    let cable = row(&report, ObstacleKind::Cable1cm, 2.0, Motion::Hover);
    assert!(cable.detected[last] >= 1, "{cable:?}");

    // The tables and the CSV hold every row and trial.
    let compact = compact_markdown(&report);
    assert_eq!(
        compact.lines().filter(|l| l.starts_with("| wall")).count(),
        3
    );
    assert_eq!(
        compact
            .lines()
            .filter(|l| l.starts_with("| cable-1cm"))
            .count(),
        3
    );
    let full = full_markdown(&report);
    assert_eq!(
        full.lines().filter(|l| l.starts_with("| wall |")).count(),
        6
    );
    let csv = trials_csv(&report);
    assert_eq!(
        csv.lines().count(),
        1 + report.trials.len() * CHECKPOINT_SCANS.len()
    );
    let dir = tempfile::tempdir().unwrap();
    let markdown = write_outputs(dir.path(), &report).unwrap();
    assert!(markdown.contains(&compact));
    for name in ["table.md", "trials.csv", "detection.png"] {
        let len = std::fs::metadata(dir.path().join(name)).unwrap().len();
        assert!(len > 100, "{name}: {len} bytes");
    }
}

#[test]
fn detection_trials_repeat_for_a_seed() {
    let options = small();
    let a = run_trial(ObstacleKind::Cable1cm, 5.0, Motion::Passing, 1, &options).unwrap();
    let b = run_trial(ObstacleKind::Cable1cm, 5.0, Motion::Passing, 1, &options).unwrap();
    assert_eq!(a, b);
    let error = run_trial(ObstacleKind::Wall, f64::NAN, Motion::Hover, 0, &options);
    assert!(error.unwrap_err().to_string().contains("distance"));
}

#[test]
fn detection_options_are_checked() {
    type Spoil = fn(&mut DetectionOptions);
    let cases: [(&str, Spoil); 6] = [
        ("trials", |o| o.trials = 0),
        ("distance", |o| o.distances_m = vec![5.0, f64::NAN]),
        ("distance", |o| o.distances_m = vec![0.1]),
        ("at least one", |o| o.kinds.clear()),
        ("speed", |o| o.speed_mps = -1.0),
        ("rotator", |o| o.rotator_hz = 0.0),
    ];
    for (needle, spoil) in cases {
        let mut options = small();
        spoil(&mut options);
        let error = run_detection(&options, |_, _| {}).unwrap_err().to_string();
        assert!(error.contains(needle), "{needle}: {error}");
    }
    assert_eq!(
        "cable-1cm".parse::<ObstacleKind>(),
        Ok(ObstacleKind::Cable1cm)
    );
    let error = "rope".parse::<ObstacleKind>().unwrap_err();
    assert!(error.contains("wall, pole-10cm"), "{error}");
}
