//! Runs of a simulation through the offline runner with the allocentric layer, and what the
//! simulator's ground truth says about the loops it closed: the revisits (keyframe pairs whose
//! scans overlap) and the false closures.

use std::collections::HashMap;

use egomap::Config;
use egomap::app::{GroundTruth, RunOptions, RunSummary, ScanInput, run_offline};
use egomap::math::{Pose, se3};
use egomap::scan::ImuSample;
use egomap::sim::Simulation;
use egomap::slam::{EdgeKind, Keyframe, Slam};
use egomap::trajectory::StampedPose;
use nalgebra::{Point3, Vector3};

/// What the pipeline gets with the scans.
pub enum Prior<'a> {
    /// The simulation's odometry samples.
    Odometry,
    /// These IMU samples (time order) and no odometry: each scan gets those up to its end.
    Imu(&'a [ImuSample]),
}

/// A run of `seconds` of `sim`, every `every`-th scan fed (with the odometry samples since the
/// last one fed, or the IMU samples), with its ground truth per scan fed.
pub struct SimRun {
    pub summary: RunSummary,
    pub truth: Vec<StampedPose>,
    pub wall_secs: f64,
}

impl SimRun {
    pub fn new(
        sim: &Simulation,
        seconds: f64,
        every: usize,
        options: &RunOptions,
        config: &Config,
    ) -> Self {
        Self::with_prior(sim, seconds, every, Prior::Odometry, options, config)
    }

    pub fn with_prior(
        sim: &Simulation,
        seconds: f64,
        every: usize,
        prior: Prior,
        options: &RunOptions,
        config: &Config,
    ) -> Self {
        let start = std::time::Instant::now();
        let period = sim.scanner().scan_period_secs();
        let count = ((seconds - sim.scan_duration_secs()) / period + 1.0).floor() as u64;
        let mut truth = Vec::new();
        let (mut last_stamp, mut imu_fed) = (0.0, 0);
        let inputs: Vec<Result<ScanInput, egomap::app::RunError>> = (0..count)
            .step_by(every)
            .map(|k| {
                let mut frame = sim.scan_at(k as f64 * period, k);
                let end = frame.scan.stamp_secs + sim.scan_duration_secs();
                if every > 1 {
                    frame.odom = sim.odom_samples(last_stamp, end);
                }
                last_stamp = frame.scan.stamp_secs;
                let mut imu = Vec::new();
                if let Prior::Imu(samples) = prior {
                    frame.odom.clear();
                    let rest = &samples[imu_fed..];
                    let upto = rest.partition_point(|s| s.stamp_secs <= end);
                    imu = rest[..upto].to_vec();
                    imu_fed += upto;
                }
                truth.push(StampedPose {
                    stamp_secs: Some(frame.scan.stamp_secs),
                    world_from_sensor: frame.gt_world_from_sensor,
                });
                Ok(ScanInput {
                    scan: frame.scan,
                    odom: frame.odom,
                    imu,
                    name: format!("scan {k}"),
                })
            })
            .collect();
        let gt = GroundTruth::from(truth.clone());
        let summary = run_offline(config, inputs.into_iter(), Some(&gt), options, |_| {}).unwrap();
        Self {
            summary,
            truth,
            wall_secs: start.elapsed().as_secs_f64(),
        }
    }

    pub fn slam(&self) -> &Slam {
        self.summary.slam_layer.as_ref().expect("the layer ran")
    }

    /// The true `world_from_keyframe` of every keyframe (the scan it was taken at).
    pub fn keyframe_truth(&self) -> Vec<Pose> {
        let by_stamp: HashMap<u64, Pose> = (self.truth.iter())
            .map(|p| (p.stamp_secs.unwrap().to_bits(), p.world_from_sensor))
            .collect();
        (self.slam().keyframes().iter())
            .map(|k| by_stamp[&k.stamp_secs.to_bits()])
            .collect()
    }

    /// The position error of the egocentric trajectory's last pose relative to its first (m):
    /// the drift accumulated over the run. Relative, because an IMU-only pipeline starts its
    /// world at its first scan and not at the truth's origin (an odometry prior starts at the
    /// true pose, where both measures agree).
    pub fn final_drift_m(&self) -> f64 {
        let trajectory = &self.summary.trajectory;
        let ends = |poses: &[StampedPose]| (poses.first().cloned(), poses.last().cloned());
        let ((Some(first), Some(last)), (Some(first_truth), Some(last_truth))) =
            (ends(trajectory), ends(&self.truth))
        else {
            panic!("no pose");
        };
        assert_eq!(
            first.stamp_secs, first_truth.stamp_secs,
            "the first scan got a pose"
        );
        assert_eq!(
            last.stamp_secs, last_truth.stamp_secs,
            "the last scan got a pose"
        );
        let moved = first.world_from_sensor.inverse() * last.world_from_sensor;
        let truly = first_truth.world_from_sensor.inverse() * last_truth.world_from_sensor;
        (moved.translation.vector - truly.translation.vector).norm()
    }
}

/// The points of a keyframe hashed into cubes of edge `radius_m`, for "is a point within
/// `radius_m`" (the 27 cubes around it).
struct PointHash {
    radius_m: f64,
    cells: HashMap<[i64; 3], Vec<Vector3<f64>>>,
}

impl PointHash {
    fn new(keyframe: &Keyframe, radius_m: f64) -> Self {
        let mut cells: HashMap<[i64; 3], Vec<Vector3<f64>>> = HashMap::new();
        for p in keyframe.points_f64() {
            cells.entry(Self::key(&p, radius_m)).or_default().push(p);
        }
        Self { radius_m, cells }
    }

    fn key(p: &Vector3<f64>, edge: f64) -> [i64; 3] {
        [0, 1, 2].map(|i| (p[i] / edge).floor() as i64)
    }

    fn near(&self, p: &Vector3<f64>) -> bool {
        let k = Self::key(p, self.radius_m);
        let r2 = self.radius_m * self.radius_m;
        (0..27).any(|n| {
            let cell = [k[0] + n % 3 - 1, k[1] + (n / 3) % 3 - 1, k[2] + n / 9 - 1];
            (self.cells.get(&cell))
                .is_some_and(|ps| ps.iter().any(|q| (q - p).norm_squared() <= r2))
        })
    }
}

/// The overlap of `later` with `earlier` at the relative pose `earlier_from_later`: the
/// fraction of `later`'s points (every `stride`-th) within the hash's radius of one of
/// `earlier`'s.
fn overlap(earlier: &PointHash, later: &Keyframe, earlier_from_later: &Pose, stride: usize) -> f64 {
    let points: Vec<Vector3<f64>> = later.points_f64().into_iter().step_by(stride).collect();
    let near = (points.iter())
        .filter(|p| earlier.near(&(earlier_from_later * Point3::from(**p)).coords))
        .count();
    near as f64 / points.len().max(1) as f64
}

/// A place the ground truth says the run came back to: keyframe `later` overlaps keyframe
/// `earlier` (≥ 10 m earlier along the true path).
#[derive(Clone, Copy, Debug)]
pub struct Revisit {
    pub earlier: usize,
    pub later: usize,
    pub overlap: f64,
}

/// Overlap radius of the ground truth's revisits (m): twice the keyframes' voxel.
const OVERLAP_RADIUS_M: f64 = 0.25;
/// Least overlap of a revisit.
const MIN_OVERLAP: f64 = 0.5;
/// A revisit lies at least this far back along the true path (m), as loop candidates do.
const MIN_PATH_M: f64 = 10.0;
/// Keyframes farther apart than this (m) are not tried as revisits (their overlap is low).
const MAX_REVISIT_DISTANCE_M: f64 = 2.0;

/// The revisits of a run: for each keyframe and each earlier pass (a run of keyframes
/// ≥ 10 m back along the true path within 2 m of it), the nearest keyframe of that pass, kept
/// when `later`'s points overlap its points by ≥ 50 % at the true relative pose (within
/// 0.25 m, every 4th point). Sorted by `later`.
pub fn revisits(slam: &Slam, truth: &[Pose]) -> Vec<Revisit> {
    let mut path_m = vec![0.0];
    for w in truth.windows(2) {
        let step = (w[1].translation.vector - w[0].translation.vector).norm();
        path_m.push(path_m.last().unwrap() + step);
    }
    let keyframes = slam.keyframes();
    let mut pairs: Vec<(usize, usize)> = Vec::new();
    for later in 0..truth.len() {
        let near: Vec<usize> = (0..later)
            .filter(|&i| path_m[later] - path_m[i] >= MIN_PATH_M)
            .filter(|&i| distance(&truth[i], &truth[later]) <= MAX_REVISIT_DISTANCE_M)
            .collect();
        for pass in near.chunk_by(|a, b| b - a <= 2) {
            let nearest = pass.iter().copied().min_by(|&a, &b| {
                distance(&truth[a], &truth[later]).total_cmp(&distance(&truth[b], &truth[later]))
            });
            pairs.push((nearest.unwrap(), later));
        }
    }
    pairs.sort();
    let mut found = Vec::new();
    for group in pairs.chunk_by(|a, b| a.0 == b.0) {
        let earlier = group[0].0;
        if keyframes[earlier].points_in_keyframe.is_empty() {
            continue;
        }
        let hash = PointHash::new(&keyframes[earlier], OVERLAP_RADIUS_M);
        for &(_, later) in group {
            let relative = truth[earlier].inverse() * truth[later];
            let overlap = overlap(&hash, &keyframes[later], &relative, 4);
            if overlap >= MIN_OVERLAP {
                found.push(Revisit {
                    earlier,
                    later,
                    overlap,
                });
            }
        }
    }
    found.sort_by_key(|r| (r.later, r.earlier));
    found
}

fn distance(a: &Pose, b: &Pose) -> f64 {
    (a.translation.vector - b.translation.vector).norm()
}

/// Revisits (sorted by `later`) grouped into regions: a region is one return to one earlier
/// pass, revisits whose later keyframes lie within 3 of each other and whose earlier ones
/// within 6, the earlier ones all before the region's first later one, at most 20 later
/// keyframes long (a lap repeated makes one diagonal of revisits through all laps: it is cut
/// into stretches of 20 keyframes, each of which must be closed).
pub fn regions(revisits: &[Revisit]) -> Vec<Vec<Revisit>> {
    const MAX_REGION_KEYFRAMES: usize = 20;
    let mut regions: Vec<Vec<Revisit>> = Vec::new();
    for r in revisits {
        let joins = regions.iter_mut().rev().find(|region| {
            r.earlier < region[0].later
                && r.later < region[0].later + MAX_REGION_KEYFRAMES
                && region
                    .iter()
                    .any(|q| r.later.abs_diff(q.later) <= 3 && r.earlier.abs_diff(q.earlier) <= 6)
        });
        match joins {
            Some(region) => region.push(*r),
            None => regions.push(vec![*r]),
        }
    }
    regions
}

/// The active loop edges of the graph: `(from, to, from_from_to)`.
pub fn active_loops(slam: &Slam) -> Vec<(usize, usize, Pose)> {
    (slam.graph().edges().iter())
        .filter(|e| e.kind == EdgeKind::Loop && e.active)
        .map(|e| (e.from, e.to, e.from_from_to))
        .collect()
}

/// A relative pose is false when it disagrees with the truth's by more than this (m, degrees).
pub const FALSE_LOOP_M: f64 = 0.5;
pub const FALSE_LOOP_DEG: f64 = 5.0;

/// How far `from_from_to` is from the truth's relative pose (m, degrees).
pub fn loop_error(truth: &[Pose], from: usize, to: usize, from_from_to: &Pose) -> (f64, f64) {
    let true_relative = truth[from].inverse() * truth[to];
    let (m, rad) = se3::magnitude(&(true_relative.inverse() * from_from_to));
    (m, rad.to_degrees())
}

pub fn is_false(truth: &[Pose], from: usize, to: usize, from_from_to: &Pose) -> bool {
    let (m, deg) = loop_error(truth, from, to, from_from_to);
    m > FALSE_LOOP_M || deg > FALSE_LOOP_DEG
}

/// One revisit region: its later and earlier keyframes (first, last), its revisits, closed.
#[derive(Debug)]
#[allow(dead_code)] // printed
pub struct RegionSpan {
    pub later: (usize, usize),
    pub earlier: (usize, usize),
    pub revisits: usize,
    pub closed: bool,
}

/// What the ground truth says of a run's loops.
#[derive(Debug)]
pub struct LoopReport {
    /// Revisits (keyframe pairs overlapping ≥ 50 %).
    pub revisits: usize,
    /// Revisits with an active loop edge between the same keyframes, ±1 keyframe.
    pub revisits_with_edge: usize,
    /// Revisit regions; those joined to their earlier pass by an active loop edge directly;
    /// those joined directly or through a pass in between at the same place.
    pub regions: usize,
    pub regions_closed_directly: usize,
    pub regions_closed: usize,
    /// Every region: later keyframes, earlier keyframes (first, last), revisits, closed.
    pub region_spans: Vec<RegionSpan>,
    /// The least overlap of a revisit.
    pub min_overlap: f64,
    /// Active loop edges, and those of them that are false.
    pub active_loops: usize,
    pub false_active_loops: usize,
}

impl LoopReport {
    pub fn new(slam: &Slam, truth: &[Pose]) -> Self {
        let revisits = revisits(slam, truth);
        let loops = active_loops(slam);
        let links = |r: &Revisit, slack: usize| {
            loops.iter().any(|(from, to, _)| {
                from.abs_diff(r.earlier) <= slack && to.abs_diff(r.later) <= slack
            })
        };
        let regions = regions(&revisits);
        // Directly: a loop edge joins the region's later keyframes (±2) to its earlier pass
        // (±2). Through a pass in between: a loop edge joins them to a keyframe between the
        // two passes that the truth places within 2 m of the edge's later keyframe (the same
        // place, visited in between; its own region joins it to the earlier pass).
        let closes = |region: &[Revisit], direct: bool| {
            let (lo, hi) = span(region.iter().map(|r| r.later));
            let (elo, ehi) = span(region.iter().map(|r| r.earlier));
            loops.iter().any(|(from, to, _)| {
                let later = (lo.saturating_sub(2)..=hi + 2).contains(to);
                let earlier = (elo.saturating_sub(2)..=ehi + 2).contains(from);
                let between = *from > ehi + 2
                    && *from < lo
                    && distance(&truth[*from], &truth[*to]) <= MAX_REVISIT_DISTANCE_M;
                later && (earlier || (!direct && between))
            })
        };
        Self {
            revisits: revisits.len(),
            min_overlap: revisits.iter().map(|r| r.overlap).fold(1.0, f64::min),
            revisits_with_edge: revisits.iter().filter(|r| links(r, 1)).count(),
            regions: regions.len(),
            regions_closed_directly: regions.iter().filter(|g| closes(g, true)).count(),
            regions_closed: regions.iter().filter(|g| closes(g, false)).count(),
            region_spans: (regions.iter())
                .map(|g| RegionSpan {
                    later: span(g.iter().map(|r| r.later)),
                    earlier: span(g.iter().map(|r| r.earlier)),
                    revisits: g.len(),
                    closed: closes(g, false),
                })
                .collect(),
            active_loops: loops.len(),
            false_active_loops: (loops.iter())
                .filter(|(from, to, z)| is_false(truth, *from, *to, z))
                .count(),
        }
    }
}

fn span(values: impl Iterator<Item = usize>) -> (usize, usize) {
    values.fold((usize::MAX, 0), |(lo, hi), v| (lo.min(v), hi.max(v)))
}
