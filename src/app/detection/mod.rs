//! The seed's obstacle-detection experiment (issue 14, item 5; Droeschel et al., "Omnidirectional
//! Perception for Lightweight MAVs using a Continuously Rotating 3D Laser Scanner": aggregating
//! scans over short periods in the egocentric map raises the probability of detecting an
//! obstacle without making its position inaccurate).
//!
//! One obstacle per trial in an otherwise open world, at a nominal horizontal distance from
//! the sensor: a wall, poles of 10 cm and 2 cm, a cable of 1 cm, a tree crown, a person (see
//! [`ObstacleKind`] for their sizes). The world holds the ground plane `z = 0` and three
//! landmark walls 12 m away at 100°, 180° and 260° from the obstacle's bearing
//! ([`DetectionOptions::landmarks`]): the ground alone leaves x, y and yaw to the odometry
//! prior, and a registration with nothing to hold on to is not what a MAV flies with. The MAV
//! carries the simulator's rotating Hokuyo-like laser
//! ([`crate::sim::ScannerKind::Rotating2d`]: 1080 beams of 0.25° a line over 270°, 40 lines/s,
//! one half-rotation scan of 20 lines 9° apart every 0.5 s, 0.1–30 m, σ 1.5 cm, 0.5 %
//! dropouts) 3 m above the ground, and either
//! - **hovers** ([`Motion::Hover`]): wobbling by ±3 cm and ±0.3° (six sines, seeded phases),
//!   the obstacle at a bearing uniform within ±120° of the heading (the laser's 270° turned
//!   about the forward axis never sees a cone of 45° half-angle behind the MAV); or
//! - **passes** ([`Motion::Passing`]): flies straight and level at 1.5 m/s, the obstacle on a
//!   random side, abeam (at the nominal distance) in the middle of the 3 s; at the start and
//!   end the distance is `√(d² + 2.25²)`. Walls and cables run parallel to the path (flying
//!   along a wall, or along a power line: the worst case for a cable, which then lies in at
//!   most one of the rotating laser's planes).
//!
//! The simulator's rotator turns at 1 Hz with 40 lines/s, so every half-rotation scan puts
//! its 20 lines in the same 20 planes as the last one: a hovering MAV re-samples the same
//! directions, moved only by its wobble. [`DetectionOptions::rotator_hz`] changes that (the
//! bench also runs a hover at 0.9875 Hz, whose planes move 2.25° a scan).
//!
//! Every trial draws the heading, the bearing or side and the rotator's phase at the first
//! scan from its own seed, and runs the scans through a fresh
//! [`LocalMapper`](crate::pipeline::LocalMapper) with the given [`Config`] (default: the
//! shipped MAV profile) and the simulator's drifting odometry prior (2 % scale, 0.5°/s yaw),
//! exactly as `egomap run` maps a simulated flight: registration, deskew, occupancy by ray
//! casting with free-space clearing ([`DetectionOptions::registration`] `= false` inserts the
//! scans at the odometry's poses instead). The map is examined after 1 scan (0.5 s), 2 scans
//! (1 s) and 6 scans (3 s), see [`CHECKPOINT_SCANS`]: the state at that moment, not "ever
//! seen", so a thin obstacle that later rays clear again counts as missed.
//!
//! **Detected** means: among the cells occupied as the queries answer (each level for the
//! cells its window holds that no finer window holds, [`MapView::occupied_on_level`](crate::map::MapView::occupied_on_level), log-odds
//! above `occupied_above`), there is one that is not ground (its cube reaches no lower than
//! 0.15 m above the true ground) and whose centre lies within one edge of its own level of the
//! true obstacle solid. One edge is the gate because a cell containing a surface point has its
//! centre within √3/2 of an edge of it. The map is compared with the truth in the map's world
//! frame (the sensor at the first scan), the truth carried into it by the true first pose, so
//! registration errors count against the map.
//!
//! **Position error**: of the obstacle's cells, the one nearest to the (true) sensor, the one an
//! avoider reacts to: the distance from its centre to the true solid (0 inside it). It is
//! bounded by the gate (one edge), so it is reported with the edge; the range error (distance
//! from the sensor to that cell's cube minus the true distance to the obstacle) and the count of
//! spurious cells (occupied, not ground, outside the gate: smear from registration errors or
//! motion) are reported as well, so that inaccuracy that the gate would hide still shows.
//!
//! The simulator's beams are rays: a beam hits a thin obstacle only if its centre line meets it
//! (the 3 mrad footprint of a real Hokuyo is used for mixed pixels and second echoes only), so
//! the thin obstacles' figures are those of an ideal thin beam.

mod obstacles;
mod table;
mod trial;

pub use obstacles::ObstacleKind;
pub use table::{DetectionRow, compact_markdown, full_markdown, trials_csv, write_outputs};
pub use trial::{Sighting, TrialResult, run_trial};

use std::fmt;

use crate::Config;

use super::RunError;

/// The map is examined after this many scans (0.5 s each): 1 scan, 1 s, 3 s.
pub const CHECKPOINT_SCANS: [usize; 3] = [1, 2, 6];
/// The checkpoints' names, in the order of [`CHECKPOINT_SCANS`].
pub const CHECKPOINT_NAMES: [&str; 3] = ["1 scan", "1 s", "3 s"];

/// How the MAV moves during a trial.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Motion {
    /// Hovering in place with a small wobble.
    Hover,
    /// Flying straight past the obstacle.
    Passing,
}

impl Motion {
    /// Both, in the table's order.
    pub const ALL: [Motion; 2] = [Motion::Hover, Motion::Passing];

    /// The name in tables.
    pub fn name(self) -> &'static str {
        match self {
            Motion::Hover => "hover",
            Motion::Passing => "passing",
        }
    }
}

impl fmt::Display for Motion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// What the experiment runs.
#[derive(Clone, Debug)]
pub struct DetectionOptions {
    /// Obstacle types.
    pub kinds: Vec<ObstacleKind>,
    /// Nominal horizontal distances from the sensor to the obstacle's nearest surface (m).
    pub distances_m: Vec<f64>,
    /// Hovering, passing or both.
    pub motions: Vec<Motion>,
    /// Trials per type, distance and motion.
    pub trials: usize,
    /// Speed of the passing MAV (m/s).
    pub speed_mps: f64,
    /// Height of the sensor above the ground (m).
    pub altitude_m: f64,
    /// Turns of the laser's rotator per second. The simulator's default, 1 Hz with 40 lines/s,
    /// puts every half-rotation scan's 20 lines in the same 20 planes (9° apart) as the last
    /// one; a rotator a little slower (e.g. 0.9875 Hz: the planes move 2.25° a scan) samples
    /// the gaps between them over the following scans.
    pub rotator_hz: f64,
    /// Three pillars 12 m away, away from the obstacle, that give the registration walls
    /// (`false`: the ground plane only, which leaves x, y and yaw to the odometry prior).
    pub landmarks: bool,
    /// Register every scan to the map (`true`, as `egomap run`), or insert it at the odometry
    /// prior's pose (`false`, [`LocalMapper::odometry_only`](crate::pipeline::LocalMapper::odometry_only)):
    /// the same map and occupancy without the registration's errors (or corrections).
    pub registration: bool,
    /// Base seed of every trial's seed.
    pub seed: u64,
    /// The pipeline's configuration.
    pub config: Config,
}

impl Default for DetectionOptions {
    /// The full experiment: every type at 1, 2, 5, 10, 20 and 30 m, hovering and passing at
    /// 1.5 m/s, 3 m above the ground, the simulator's 1 Hz rotator, with landmarks, 12 trials a
    /// cell, the default configuration.
    fn default() -> Self {
        Self {
            kinds: ObstacleKind::ALL.to_vec(),
            distances_m: vec![1.0, 2.0, 5.0, 10.0, 20.0, 30.0],
            motions: Motion::ALL.to_vec(),
            trials: 12,
            speed_mps: 1.5,
            altitude_m: 3.0,
            rotator_hz: 1.0,
            landmarks: true,
            registration: true,
            seed: 0,
            config: Config::default(),
        }
    }
}

impl DetectionOptions {
    /// The length of a trial (s): up to the last checkpoint.
    pub fn duration_secs(&self) -> f64 {
        let last = CHECKPOINT_SCANS.iter().copied().max().unwrap_or(0);
        last as f64 * 0.5
    }

    /// Refuses options the experiment cannot run (with the reason).
    pub fn validate(&self) -> Result<(), RunError> {
        let bad = |what: String| Err(RunError::BadInput(format!("detection experiment: {what}")));
        if self.kinds.is_empty() || self.distances_m.is_empty() || self.motions.is_empty() {
            return bad("needs at least one obstacle type, distance and motion".into());
        }
        if self.trials == 0 {
            return bad("trials must be at least 1".into());
        }
        if let Some(d) = self
            .distances_m
            .iter()
            .find(|d| !(d.is_finite() && **d >= 0.5 && **d <= 100.0))
        {
            return bad(format!("distance {d} m is not in 0.5..=100 m"));
        }
        if !(self.speed_mps.is_finite() && self.speed_mps > 0.0 && self.speed_mps <= 20.0) {
            return bad(format!("speed {} m/s is not in (0, 20]", self.speed_mps));
        }
        // The ground band and the cable 0.5 m above the sensor need the sensor well above ground.
        if !(self.altitude_m.is_finite() && (1.0..=50.0).contains(&self.altitude_m)) {
            return bad(format!("altitude {} m is not in 1..=50 m", self.altitude_m));
        }
        if !(self.rotator_hz.is_finite() && (0.1..=10.0).contains(&self.rotator_hz)) {
            return bad(format!(
                "rotator {} Hz is not in 0.1..=10 Hz",
                self.rotator_hz
            ));
        }
        self.config.validate().map_err(RunError::from)
    }
}

/// The whole experiment: every trial, and per type, distance and motion the table row.
#[derive(Clone, Debug)]
pub struct DetectionReport {
    /// One row per type × distance × motion, in the options' order.
    pub rows: Vec<DetectionRow>,
    /// Every trial.
    pub trials: Vec<TrialResult>,
}

/// Runs every trial of `options` (single thread), calling `progress(done, total)` after each.
pub fn run_detection(
    options: &DetectionOptions,
    mut progress: impl FnMut(usize, usize),
) -> Result<DetectionReport, RunError> {
    options.validate()?;
    let cells: Vec<(ObstacleKind, f64, Motion)> = options
        .kinds
        .iter()
        .flat_map(|&k| {
            options
                .distances_m
                .iter()
                .flat_map(move |&d| options.motions.iter().map(move |&m| (k, d, m)))
        })
        .collect();
    let total = cells.len() * options.trials;
    let mut trials = Vec::with_capacity(total);
    let mut rows = Vec::with_capacity(cells.len());
    for (kind, distance_m, motion) in cells {
        let first = trials.len();
        for trial in 0..options.trials {
            trials.push(run_trial(kind, distance_m, motion, trial, options)?);
            progress(trials.len(), total);
        }
        rows.push(DetectionRow::of(&trials[first..]));
    }
    Ok(DetectionReport { rows, trials })
}
