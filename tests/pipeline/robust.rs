//! Verified registration and the wider basin (issue 12 items 1–2): BALM without a prior at
//! every 2nd and 3rd frame, the full sequence unchanged, a scan from elsewhere refused.

use egomap::Config;
use egomap::io::frames::read_frame;
use egomap::io::poses::{PoseFormat, read_poses};
use egomap::math::{Pose, se3};
use egomap::pipeline::{LocalMapper, PoseSource, ProcessError};
use egomap::sim::{OdometryModel, ScannerKind, ScannerModel, Simulation, Trajectory, World};
use egomap::wire::proto;

use super::metrics::{ate_rmse, median, rpe};
use super::sim_runs::mav;
use crate::support::test_data;

/// One BALM run: per step `(translation m, rotation deg)` error of the relative motion, scans
/// refused.
struct BalmRun {
    steps: Vec<(f64, f64)>,
    refused: usize,
}

fn balm(step: usize, config: &Config) -> Option<BalmRun> {
    let dir = test_data("balm_realworld")?;
    let poses = read_poses(&dir.join("alidarPose.csv"), PoseFormat::Balm).expect("poses");
    let mut mapper = LocalMapper::new(config);
    let (mut truth, mut est, mut refused) = (Vec::new(), Vec::new(), 0);
    for i in (24..=41usize).step_by(step) {
        let cloud = read_frame(&dir.join(format!("full{i}.pcd"))).expect("frame");
        let stamp = poses[i].stamp_secs.expect("BALM stamps");
        match mapper.process(&cloud.into_scan(i as u64, stamp), &[]) {
            Ok(e) => {
                truth.push(poses[i].world_from_sensor);
                est.push(e.world_from_sensor);
            }
            Err(e) => {
                println!("  {i}: {e}");
                refused += 1;
            }
        }
    }
    let steps = rpe(&truth, &est)
        .into_iter()
        .map(|(t, r)| (t, r.to_degrees()))
        .collect();
    Some(BalmRun { steps, refused })
}

/// Steps within 5 cm and 0.5° of the reference.
fn within(run: &BalmRun) -> usize {
    run.steps
        .iter()
        .filter(|(t, r)| *t <= 0.05 && *r <= 0.5)
        .count()
}

fn subsampled(step: usize) {
    let Some(run) = balm(step, &Config::default()) else {
        return;
    };
    for (k, (t, r)) in run.steps.iter().enumerate() {
        println!("every {step}: step {k}: {t:.4} m {r:.3}°");
    }
    println!(
        "every {step}: {} of {} steps within 5 cm / 0.5°, {} refused",
        within(&run),
        run.steps.len(),
        run.refused
    );
    assert_eq!(run.refused, 0);
    assert_eq!(within(&run), run.steps.len());
}

/// BALM 24–41 at every 2nd frame (1 s apart, 0.3–1.1 m and up to ~30° a step), no prior:
/// every step right (1 of 8 before verification and retries).
#[test]
fn balm_every_second_frame_without_prior() {
    subsampled(2);
}

/// Every 3rd frame (up to 1.5 m / 43° a step): 1 of 5 before.
#[test]
fn balm_every_third_frame_without_prior() {
    subsampled(3);
}

/// The full sequence keeps its accuracy: every frame verified at the first attempt or after
/// retries, RPE median ≤ 5 mm / 0.06°.
#[test]
fn balm_full_sequence_unchanged() {
    let Some(run) = balm(1, &Config::default()) else {
        return;
    };
    let t = median(run.steps.iter().map(|s| s.0).collect());
    let r = median(run.steps.iter().map(|s| s.1).collect());
    println!("full: refused {} RPE median {t:.4} m {r:.3}°", run.refused);
    assert_eq!(run.refused, 0);
    assert!(t <= 0.005 && r <= 0.06, "RPE {t} m {r}°");
}

/// Without retries (the first attempt only verified; nothing refused) the 2nd-frame run is as
/// before: the wider basin is what fixes it.
#[test]
fn balm_every_second_frame_needs_the_retries() {
    let mut config = Config::default();
    config.pipeline.retry = false;
    config.pipeline.min_inlier_fraction = 0.0;
    config.pipeline.max_seen_through_fraction = 1.0;
    let Some(run) = balm(2, &config) else {
        return;
    };
    println!(
        "every 2 without retries: {} of {} within, {} refused",
        within(&run),
        run.steps.len(),
        run.refused
    );
    assert!(within(&run) < run.steps.len());
}

fn map_points(mapper: &LocalMapper) -> usize {
    (0..mapper.map().num_levels())
        .map(|l| mapper.map().points_unsorted(l).len())
        .sum()
}

/// The simulated indoor flight (seed 4, odometry prior) for 8 s, with frame `inject` (if any)
/// replaced by a scan of the outdoor world seen from the flight's pose at that time: the
/// refusals, and per tracked frame `(ground truth, estimate)`.
fn flight_with_injection(inject: Option<usize>) -> (Vec<String>, Vec<(Pose, Pose)>) {
    flight_with_injection_under(inject, &Config::default())
}

fn flight_with_injection_under(
    inject: Option<usize>,
    config: &Config,
) -> (Vec<String>, Vec<(Pose, Pose)>) {
    let sim = mav("indoor", 4);
    let mut mapper = LocalMapper::new(config);
    let (mut refused, mut tracked) = (Vec::new(), Vec::new());
    for (k, frame) in sim.frames(8.0).enumerate() {
        let mut scan = frame.scan.clone();
        if Some(k) == inject {
            let elsewhere = Simulation::new(
                World::outdoor(),
                ScannerModel::new(ScannerKind::Rotating2d),
                Trajectory::stationary(frame.gt_world_from_sensor),
                OdometryModel::perfect(50.0),
                11,
            );
            scan = elsewhere.scan_at(0.0, frame.scan.seq).scan;
            scan.stamp_secs = frame.scan.stamp_secs;
        }
        let before = map_points(&mapper);
        match mapper.process(&scan, &frame.odom) {
            Ok(e) => tracked.push((frame.gt_world_from_sensor, e.world_from_sensor)),
            Err(e) => {
                assert!(
                    matches!(
                        e,
                        ProcessError::Unverified { .. } | ProcessError::Registration { .. }
                    ),
                    "{e}"
                );
                assert_eq!(
                    map_points(&mapper),
                    before,
                    "a refused scan changed the map"
                );
                refused.push(format!("{k}: {e}"));
            }
        }
    }
    (refused, tracked)
}

/// A scan from elsewhere injected into a simulated flight is refused by verification, not
/// inserted, and the flight is tracked as well as without it (the map stays intact).
#[test]
fn a_scan_from_elsewhere_is_refused_and_the_map_stays_intact() {
    let (clean_refused, clean) = flight_with_injection(None);
    let (refused, injected) = flight_with_injection(Some(8));
    println!("clean refused {clean_refused:?}; injected refused {refused:?}");
    assert!(clean_refused.is_empty());
    assert_eq!(refused.len(), 1);
    assert!(refused[0].starts_with("8: "), "{}", refused[0]);
    let ate = |run: &[(Pose, Pose)]| {
        let (truth, est): (Vec<Pose>, Vec<Pose>) = run.iter().copied().unzip();
        ate_rmse(&truth, &est)
    };
    let (ate_clean, ate_injected) = (ate(&clean), ate(&injected));
    println!(
        "ATE clean {ate_clean:.4} m over {} scans, with the injected scan {ate_injected:.4} m over {}",
        clean.len(),
        injected.len()
    );
    // The frames after the injection: the same poses as the clean run, to a centimetre.
    for ((_, a), (_, b)) in clean[9..].iter().zip(&injected[8..]) {
        let (dt, dr) = se3::magnitude(&(a.inverse() * b));
        println!("  {dt:.4} m {:.3}° from the clean run", dr.to_degrees());
        assert!(dt <= 0.01 && dr.to_degrees() <= 0.1);
    }
    assert!(ate_injected <= ate_clean + 0.005);
}

/// The injected scan's ground matches the storey's floor: it verifies on the inlier fraction
/// alone (0.53 of its points, 0.5 required) and is refused only because it sees through the
/// map's walls (`pipeline.max_seen_through_fraction`).
#[test]
fn a_scan_from_elsewhere_is_refused_by_what_it_sees_through() {
    let mut config = Config::default();
    config.pipeline.max_seen_through_fraction = 1.0;
    let (refused, _) = flight_with_injection_under(Some(8), &config);
    println!("without the seen-through check: refused {refused:?}");
    assert!(refused.is_empty(), "{refused:?}");
}

/// The indoor flight (seed 4, odometry prior) for 12 s, frames `gap` skipped with their
/// odometry (a blackout of sensor and odometry, the stamp window off so the gap is taken as it
/// is: the prediction over it is constant velocity) and frames `inject` replaced by scans of the
/// outdoor world: per frame, `(k, outcome, error to the truth m / deg)` where outcome is the
/// pose source or the refusal.
fn lost_flight(
    gap: std::ops::Range<usize>,
    inject: &[usize],
) -> (Vec<(usize, String, f64, f64)>, LocalMapper) {
    let sim = mav("indoor", 4);
    let mut config = Config::default();
    config.pipeline.stamp_window_secs = None;
    let mut mapper = LocalMapper::new(&config);
    let mut first: Option<Pose> = None;
    let mut out = Vec::new();
    for (k, frame) in sim.frames(12.0).enumerate() {
        if gap.contains(&k) {
            continue;
        }
        let mut scan = frame.scan.clone();
        if inject.contains(&k) {
            let elsewhere = Simulation::new(
                World::outdoor(),
                ScannerModel::new(ScannerKind::Rotating2d),
                Trajectory::stationary(frame.gt_world_from_sensor),
                OdometryModel::perfect(50.0),
                11 + k as u64,
            );
            scan = elsewhere.scan_at(0.0, frame.scan.seq).scan;
            scan.stamp_secs = frame.scan.stamp_secs;
        }
        let truth =
            first.get_or_insert(frame.gt_world_from_sensor).inverse() * frame.gt_world_from_sensor;
        let before = map_points(&mapper);
        match mapper.process(&scan, &frame.odom) {
            Ok(e) => {
                let (dt, dr) = se3::magnitude(&(truth.inverse() * e.world_from_sensor));
                // A client sees how the pose was found in the pose message's termination.
                let termination = egomap::wire::pose_to_proto(&e)
                    .registration
                    .map(|r| r.termination());
                if e.source == PoseSource::Relocalised {
                    assert_eq!(termination, Some(proto::Termination::Relocalised));
                } else {
                    assert_ne!(termination, Some(proto::Termination::Relocalised));
                }
                out.push((k, e.source.name().to_owned(), dt, dr.to_degrees()));
            }
            Err(e) => {
                assert_eq!(
                    map_points(&mapper),
                    before,
                    "a refused scan changed the map"
                );
                out.push((k, format!("refused: {e}"), f64::NAN, f64::NAN));
            }
        }
    }
    for (k, outcome, dt, dr) in &out {
        println!("  {k}: {dt:.3} m {dr:.2}° {outcome}");
    }
    (out, mapper)
}

/// Every accepted pose within 15 cm / 1° of the truth in the world of the first scan (the clean
/// flight is ~5 cm / 0.3° off there from its first scans on; a scan from elsewhere placed in the
/// map would be metres off), and after frame `from` the first accepted frame comes within
/// `within` frames, all later ones accepted.
fn tracked_again(out: &[(usize, String, f64, f64)], from: usize, within: usize) {
    for (k, outcome, dt, dr) in out {
        if !outcome.starts_with("refused") {
            assert!(
                *dt <= 0.15 && *dr <= 1.0,
                "frame {k}: {dt} m {dr}° ({outcome})"
            );
        }
    }
    let after: Vec<_> = out.iter().filter(|o| o.0 >= from).collect();
    let first_ok = after.iter().position(|o| !o.1.starts_with("refused"));
    assert!(
        first_ok.is_some_and(|p| p < within),
        "not tracked within {within} frames of {from}"
    );
    assert!(
        after[first_ok.unwrap_or(0)..]
            .iter()
            .all(|o| !o.1.starts_with("refused"))
    );
}

/// Two scans from elsewhere in a row (1 s of garbage): both refused, the map unchanged by
/// them, and the flight tracked again within 3 scans.
#[test]
fn scans_from_elsewhere_are_refused_and_tracking_resumes_within_three() {
    let (out, _) = lost_flight(0..0, &[8, 9]);
    assert!(
        out.iter()
            .filter(|o| o.0 == 8 || o.0 == 9)
            .all(|o| o.1.starts_with("refused"))
    );
    tracked_again(&out, 10, 3);
}

/// A blackout of 6 s (12 scans and their odometry): the prediction over it is constant velocity
/// from before it; the flight is tracked again within 3 scans (by the local retries or global
/// registration against the map, whichever verifies) and nothing wrong is inserted.
#[test]
fn a_lost_flight_is_tracked_again_within_three_scans() {
    let (out, mapper) = lost_flight(8..20, &[]);
    println!(
        "relocalisations (run, accepted): {:?}",
        mapper.relocalisations()
    );
    tracked_again(&out, 20, 3);
}
