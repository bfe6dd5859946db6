//! [`Slam`]: keyframes in, loop closures found and verified, the pose graph optimised on
//! demand, the corrected trajectory out.
//!
//! The mapping thread only decides ([`Slam::wants_keyframe`]) and copies
//! ([`Keyframe::capture`]); [`Slam::add_keyframe`], [`Slam::close_loops`] and
//! [`Slam::optimise`] take `&mut self` and own all their data, so a `Slam` can live on its own
//! thread fed keyframes through a bounded channel (the server does: `server::slam`).

use serde::Serialize;

use super::edge::{Edge, EdgeKind, information_of, isotropic_covariance, right_covariance};
use super::graph::{GraphError, OptimiseReport, OptimiseSettings, PoseGraph};
use super::loops::{
    KeyframeMatch, LoopRejection, check_match, register_keyframes, register_keyframes_globally,
};
use super::{Keyframe, KeyframeError, SlamConfig};
use crate::config::ConfigError;
use crate::map::MapConfig;
use crate::math::{Pose, se3};
use crate::registration::RegistrationConfig;
use crate::registration::features::voxel_centroids;
use crate::trajectory::StampedPose;

/// Why a keyframe or an optimisation failed; the graph is unchanged by it.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SlamError {
    /// The keyframe was refused.
    #[error("keyframe refused: {0}")]
    Keyframe(#[from] KeyframeError),
    /// The graph refused an input or could not be optimised.
    #[error("pose graph: {0}")]
    Graph(#[from] GraphError),
}

/// Counters and times of the layer (the `slam` section of `metrics.json`).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SlamStats {
    /// Keyframes in the graph.
    pub keyframes: usize,
    /// Keyframes refused (too few points, NaN covariance, non-finite pose).
    pub keyframes_rejected: usize,
    /// Keyframes thinned for the memory bound (a keyframe may count more than once).
    pub keyframes_thinned: usize,
    /// Points held over all keyframes.
    pub points_in_memory: usize,
    /// Edges in the graph (odometry and loops, active or not).
    pub edges: usize,
    /// Loop candidates registered.
    pub loop_candidates: usize,
    /// Loop closures verified and added.
    pub loop_closures_accepted: usize,
    /// Candidates refused by verification (registration, inliers, consistency, covariance).
    pub loop_closures_rejected: usize,
    /// Added loops the graph later switched off as inconsistent (χ² above the limit).
    pub loop_closures_switched_off: usize,
    /// Optimisations run.
    pub optimisations: usize,
    /// Total optimisation time (ms).
    pub optimisation_ms_total: f64,
    /// The longest optimisation (ms).
    pub optimisation_ms_max: f64,
    /// Total time of loop-candidate registrations (ms).
    pub loop_registration_ms_total: f64,
    /// Odometry edges whose relative pose came from registering the new keyframe against the
    /// previous one (`slam.odometry_registration`); the others keep the egocentric one.
    pub odometry_edges_registered: usize,
    /// Total time of those registrations (ms).
    pub odometry_registration_ms_total: f64,
    /// Global registrations of loop candidates (`slam.loop_global_registration`).
    pub loop_global_registrations: usize,
    /// Loop closures accepted from a global registration (also in `loop_closures_accepted`).
    pub loop_closures_global: usize,
    /// Total time of the global registrations (ms).
    pub loop_global_registration_ms_total: f64,
    /// Rounds of re-registering edges after an optimisation (`slam.refine_rounds`).
    pub refine_rounds: usize,
    /// Edges re-registered from an optimised estimate.
    pub edges_reregistered: usize,
    /// Of those, edges whose measurement and information were replaced (the match verified).
    pub edges_remeasured: usize,
    /// Total time of the re-registrations (ms).
    pub reregistration_ms_total: f64,
}

/// One loop candidate registered, and what became of it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoopAttempt {
    /// The earlier keyframe (the edge's `from`).
    pub from: usize,
    /// The newer keyframe (the edge's `to`).
    pub to: usize,
    /// `from_from_to` as registration found it; `None` when it could not run.
    pub registered: Option<Pose>,
    /// The loop edge's index in the graph when accepted, else why it was refused.
    pub outcome: Result<usize, LoopRejection>,
}

/// Loop attempts kept for inspection ([`Slam::loop_attempts`]); older ones are dropped.
const LOOP_ATTEMPTS_KEPT: usize = 10_000;

/// The allocentric layer: keyframes, pose graph, loop closure.
#[derive(Clone)]
pub struct Slam {
    config: SlamConfig,
    map: MapConfig,
    registration: RegistrationConfig,
    keyframes: Vec<Keyframe>,
    graph: PoseGraph,
    /// Path length (m) of the egocentric trajectory up to each keyframe.
    path_m: Vec<f64>,
    /// Path length at the last accepted closure.
    closure_path_m: f64,
    /// The newest keyframe a global registration of a loop candidate ran for (one a keyframe).
    global_tried_for: Option<usize>,
    stats: SlamStats,
    attempts: std::collections::VecDeque<LoopAttempt>,
}

impl std::fmt::Debug for Slam {
    /// The counters only (the keyframes' points would fill pages).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Slam")
            .field("stats", &self.stats())
            .finish_non_exhaustive()
    }
}

impl Slam {
    /// An empty layer; keyframes are registered with `map`'s geometry and `registration`.
    pub fn new(
        config: &SlamConfig,
        map: &MapConfig,
        registration: &RegistrationConfig,
    ) -> Result<Self, ConfigError> {
        config.validate()?;
        Ok(Self {
            config: config.clone(),
            map: map.clone(),
            registration: registration.clone(),
            keyframes: Vec::new(),
            graph: PoseGraph::new(),
            path_m: Vec::new(),
            closure_path_m: 0.0,
            global_tried_for: None,
            stats: SlamStats::default(),
            attempts: std::collections::VecDeque::new(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &SlamConfig {
        &self.config
    }

    /// `true` when the robot at `world_from_sensor` (egocentric estimate) moved or turned
    /// enough since the last keyframe, or there is none yet.
    pub fn wants_keyframe(&self, world_from_sensor: &Pose) -> bool {
        let last = self.keyframes.last().map(|k| &k.world_from_keyframe);
        self.config.keyframe_due(last, world_from_sensor)
    }

    /// The keyframes, in the order added.
    pub fn keyframes(&self) -> &[Keyframe] {
        &self.keyframes
    }

    /// The pose graph.
    pub fn graph(&self) -> &PoseGraph {
        &self.graph
    }

    /// The last loop candidates registered (at most 10 000), oldest first: which pair, what
    /// registration found and whether the edge was added.
    pub fn loop_attempts(&self) -> impl Iterator<Item = &LoopAttempt> {
        self.attempts.iter()
    }

    /// Counters and times so far.
    pub fn stats(&self) -> SlamStats {
        SlamStats {
            keyframes: self.keyframes.len(),
            edges: self.graph.edges().len(),
            points_in_memory: self.points_in_memory(),
            ..self.stats.clone()
        }
    }

    fn points_in_memory(&self) -> usize {
        self.keyframes
            .iter()
            .map(|k| k.points_in_keyframe.len())
            .sum()
    }

    /// Counts a keyframe that could not be captured ([`Keyframe::capture`] failed).
    pub fn count_rejected(&mut self) {
        self.stats.keyframes_rejected += 1;
    }

    /// Adds a keyframe as a node, with an odometry edge from the previous one; its index.
    /// A keyframe whose input is bad is refused and counted, the graph unchanged.
    pub fn add_keyframe(&mut self, keyframe: Keyframe) -> Result<usize, SlamError> {
        let checked = Keyframe::from_points(
            keyframe.stamp_secs,
            keyframe.world_from_keyframe,
            keyframe.covariance,
            keyframe.points_in_keyframe,
            self.config.min_keyframe_points,
        );
        let keyframe = match checked {
            Ok(k) => k,
            Err(e) => {
                self.stats.keyframes_rejected += 1;
                return Err(e.into());
            }
        };
        let edge = match self.keyframes.last() {
            None => None,
            Some(last) => match self.odometry_edge(last, &keyframe) {
                Ok(prior) => {
                    let (edge, ms, registered) = self.register_odometry(prior, last, &keyframe);
                    self.stats.odometry_registration_ms_total += ms;
                    self.stats.odometry_edges_registered += registered as usize;
                    Some(edge)
                }
                Err(e) => {
                    self.stats.keyframes_rejected += 1;
                    return Err(e.into());
                }
            },
        };
        // The graph's estimate of the previous keyframe, moved by the edge.
        let world_from_new = match (&edge, self.keyframes.len().checked_sub(1)) {
            (Some(edge), Some(prev)) => self.graph.poses()[prev] * edge.from_from_to,
            _ => keyframe.world_from_keyframe,
        };
        let index = match self.graph.add_node_with_edge(world_from_new, edge) {
            Ok(index) => index,
            Err(e) => {
                self.stats.keyframes_rejected += 1;
                return Err(e.into());
            }
        };
        let travelled = self.keyframes.last().map_or(0.0, |last| {
            (last.world_from_keyframe.inverse() * keyframe.world_from_keyframe)
                .translation
                .vector
                .norm()
        });
        self.path_m
            .push(self.path_m.last().copied().unwrap_or(0.0) + travelled);
        self.keyframes.push(keyframe);
        self.enforce_memory_bound();
        Ok(index)
    }

    /// The odometry edge `last → new`: the egocentric relative motion, its covariance the
    /// drift model over the distance plus the registrations' (where finite).
    fn odometry_edge(&self, last: &Keyframe, new: &Keyframe) -> Result<Edge, GraphError> {
        let z = last.world_from_keyframe.inverse() * new.world_from_keyframe;
        let c = &self.config;
        let d = z.translation.vector.norm();
        let mut covariance = isotropic_covariance(
            c.odometry_sigma_floor_m + c.odometry_sigma_fraction * d,
            (c.odometry_sigma_floor_deg + c.odometry_sigma_deg_per_m * d).to_radians(),
        );
        let (ca, cb) = (&last.covariance, &new.covariance);
        if ca.iter().chain(cb.iter()).all(|v| v.is_finite()) {
            let inv_b = new.world_from_keyframe.inverse();
            let ad = super::edge::adjoint(&inv_b);
            covariance += ad * (ca + cb) * ad.transpose();
        }
        let information = information_of(&covariance).ok_or(GraphError::BadInformation)?;
        Ok(Edge {
            from: self.keyframes.len() - 1,
            to: self.keyframes.len(),
            from_from_to: z,
            information,
            kind: EdgeKind::Odometry,
            active: true,
        })
    }

    /// The odometry edge `prior` from `last` to `new`, its relative pose replaced by the
    /// registration of `new` against `last` from it when `slam.odometry_registration` is on,
    /// the keyframes' poses carry no registration covariance (the egocentric poses are an
    /// odometry prior's: a registered egocentric relative pose, scan to map, is the better
    /// one) and the match converges, verifies and corrects the prior by at most 3σ of its
    /// drift model (else `prior`). Mapping at a drifting prior, the keyframes' own geometry
    /// then gives the graph its relative motion instead of the prior's scale and yaw drift.
    /// Also the registration's time (ms) and whether the match was used.
    fn register_odometry(&self, prior: Edge, last: &Keyframe, new: &Keyframe) -> (Edge, f64, bool) {
        if !self.odometry_registrable(last, new) {
            return (prior, 0.0, false);
        }
        let guess = prior.from_from_to;
        let Ok(found) = register_keyframes(last, new, &guess, &self.map, &self.registration) else {
            return (prior, 0.0, false);
        };
        let ms = found.secs * 1e3;
        let (bound_m, bound_deg) = self.config.drift_bounds(guess.translation.vector.norm());
        let min_inliers = self.config.loop_min_inlier_fraction;
        if check_match(&found, &guess, min_inliers, bound_m, bound_deg).is_err() {
            return (prior, ms, false);
        }
        match self.match_information(&found) {
            Some(information) => {
                let edge = Edge {
                    from_from_to: found.target_from_source,
                    information,
                    ..prior
                };
                (edge, ms, true)
            }
            None => (prior, ms, false),
        }
    }

    /// `true` when the odometry edge `last → new` is registered keyframe to keyframe
    /// (`slam.odometry_registration` on, and neither pose carries a registration covariance).
    fn odometry_registrable(&self, last: &Keyframe, new: &Keyframe) -> bool {
        self.config.odometry_registration && !registered_poses(last, new)
    }

    /// The information of a registered keyframe pair's edge: the registration's covariance
    /// moved to the right-hand twist plus the loop σ floor; `None` when not positive definite.
    fn match_information(&self, found: &KeyframeMatch) -> Option<nalgebra::Matrix6<f64>> {
        let c = &self.config;
        let floor = isotropic_covariance(c.loop_sigma_floor_m, c.loop_sigma_floor_deg.to_radians());
        let z = &found.target_from_source;
        information_of(&(right_covariance(z, &found.covariance) + floor))
    }

    /// Thins the keyframe with the most points (never the newest) until the bound holds.
    fn enforce_memory_bound(&mut self) {
        while self.points_in_memory() > self.config.max_points_total {
            let newest = self.keyframes.len() - 1;
            let Some(fattest) = (0..newest)
                .filter(|&i| !self.keyframes[i].points_in_keyframe.is_empty())
                .max_by_key(|&i| self.keyframes[i].points_in_keyframe.len())
            else {
                self.keyframes[newest].thin(self.config.min_keyframe_points);
                self.stats.keyframes_thinned += 1;
                continue;
            };
            self.keyframes[fattest].thin(self.config.min_keyframe_points);
            self.stats.keyframes_thinned += 1;
        }
    }

    /// The loop search radius now (m): grows with the path since the last closure.
    pub fn search_radius_m(&self) -> f64 {
        let path = self.path_m.last().copied().unwrap_or(0.0) - self.closure_path_m;
        self.config.loop_search_radius_m + self.config.loop_radius_growth * path
    }

    /// Looks for loop closures of the newest keyframe: candidates near it in the current
    /// estimate and far enough back along the path, nearest first, each registered, checked and
    /// added. Returns how many were added.
    pub fn close_loops(&mut self) -> usize {
        let Some(newest) = self.keyframes.len().checked_sub(1) else {
            return 0;
        };
        let radius = self.search_radius_m();
        let poses = self.graph.poses();
        let here = poses[newest].translation.vector;
        let mut candidates: Vec<(f64, usize)> = (0..newest)
            .filter(|&i| self.path_m[newest] - self.path_m[i] >= self.config.loop_min_path_m)
            .filter(|&i| !self.keyframes[i].points_in_keyframe.is_empty())
            .map(|i| ((poses[i].translation.vector - here).norm(), i))
            .filter(|&(d, _)| d <= radius)
            .collect();
        candidates.sort_by(|a, b| a.0.total_cmp(&b.0));
        candidates.truncate(self.config.loop_max_candidates);
        let mut added = 0;
        for (_, i) in candidates {
            if self.try_loop(i, newest).is_ok() {
                added += 1;
            }
        }
        added
    }

    /// Registers keyframe `to` against keyframe `from` from the current estimate and adds the
    /// loop edge when it passes the checks (counted either way).
    pub fn try_loop(&mut self, from: usize, to: usize) -> Result<usize, LoopRejection> {
        let n = self.keyframes.len();
        if from >= n || to >= n || from == to {
            return Err(LoopRejection::NoPoints);
        }
        self.stats.loop_candidates += 1;
        let found = self.register(from, to);
        let mut registered = found.as_ref().ok().map(|(f, _)| f.target_from_source);
        let bounds = (self.search_radius_m(), self.config.loop_max_correction_deg);
        let mut outcome =
            found.and_then(|(found, guess)| self.add_loop(from, to, &found, &guess, bounds));
        if outcome.is_err() && self.global_due(from, to) {
            let (global, attempt) = self.try_global_loop(from, to);
            registered = global.or(registered);
            outcome = attempt;
            self.stats.loop_closures_global += outcome.is_ok() as usize;
        }
        match outcome {
            Ok(_) => {
                self.stats.loop_closures_accepted += 1;
                self.closure_path_m = self.path_m[to.max(from)];
            }
            Err(e) => {
                tracing::debug!("slam: loop {from} → {to} refused: {e}");
                self.stats.loop_closures_rejected += 1;
            }
        }
        if self.attempts.len() == LOOP_ATTEMPTS_KEPT {
            self.attempts.pop_front();
        }
        self.attempts.push_back(LoopAttempt {
            from,
            to,
            registered,
            outcome,
        });
        outcome
    }

    /// Path (m) over which the drift model explains a correction of the pair's relative pose:
    /// the path between them, at most the path of the newer since the last closure.
    fn drift_path_m(&self, from: usize, to: usize) -> f64 {
        let (older, newer) = (from.min(to), from.max(to));
        let between = self.path_m[newer] - self.path_m[older];
        between
            .min(self.path_m[newer] - self.closure_path_m)
            .max(0.0)
    }

    /// `true` when a refused candidate should be registered globally: on, none yet for this
    /// keyframe, the newer keyframe's pose an odometry prior's (registered poses drift far less
    /// than the drift model says; the first keyframe's pose has no registration covariance
    /// either way) and the drift model over the pair's path allows a larger turn than the local
    /// registration is trusted with.
    fn global_due(&self, from: usize, to: usize) -> bool {
        let c = &self.config;
        let newer = from.max(to);
        let (_, bound_deg) = c.drift_bounds(self.drift_path_m(from, to));
        c.loop_global_registration
            && self.global_tried_for != Some(newer)
            && !registered_poses(&self.keyframes[newer], &self.keyframes[newer])
            && bound_deg > c.loop_max_correction_deg
    }

    /// Registers keyframe `to` against `from` without a guess and adds the loop edge when it
    /// verifies and its correction of the current estimate lies within 3σ of the drift model
    /// over the pair's path (a place that only looks alike lies farther). What registration
    /// found, and the outcome.
    fn try_global_loop(
        &mut self,
        from: usize,
        to: usize,
    ) -> (Option<Pose>, Result<usize, LoopRejection>) {
        self.global_tried_for = Some(from.max(to));
        self.stats.loop_global_registrations += 1;
        let found = register_keyframes_globally(
            &self.keyframes[from],
            &self.keyframes[to],
            &self.map,
            &self.registration,
        );
        let found = match found {
            Ok(found) => found,
            Err(e) => return (None, Err(e)),
        };
        self.stats.loop_global_registration_ms_total += found.secs * 1e3;
        let poses = self.graph.poses();
        let guess = poses[from].inverse() * poses[to];
        let bounds = self.config.drift_bounds(self.drift_path_m(from, to));
        let outcome = self.add_loop(from, to, &found, &guess, bounds);
        tracing::debug!("slam: global loop {from} → {to}: {outcome:?}");
        (Some(found.target_from_source), outcome)
    }

    /// Registers keyframe `to` against `from` from the current estimate: the match and the
    /// guess it started from.
    fn register(&mut self, from: usize, to: usize) -> Result<(KeyframeMatch, Pose), LoopRejection> {
        let poses = self.graph.poses();
        let guess = poses[from].inverse() * poses[to];
        let found = register_keyframes(
            &self.keyframes[from],
            &self.keyframes[to],
            &guess,
            &self.map,
            &self.registration,
        )?;
        self.stats.loop_registration_ms_total += found.secs * 1e3;
        Ok((found, guess))
    }

    /// Checks a registered candidate (a correction of `guess` within `bounds`: metres,
    /// degrees) and adds it as a loop edge; the edge's index.
    fn add_loop(
        &mut self,
        from: usize,
        to: usize,
        found: &KeyframeMatch,
        guess: &Pose,
        bounds: (f64, f64),
    ) -> Result<usize, LoopRejection> {
        let min_inliers = self.config.loop_min_inlier_fraction;
        check_match(found, guess, min_inliers, bounds.0, bounds.1)?;
        let information = self
            .match_information(found)
            .ok_or(LoopRejection::BadCovariance)?;
        let edge = Edge {
            from,
            to,
            from_from_to: found.target_from_source,
            information,
            kind: EdgeKind::Loop,
            active: true,
        };
        self.graph
            .add_edge(edge)
            .map_err(|_| LoopRejection::BadCovariance)
    }

    /// Optimises the graph (switching off the loop edge of largest χ² while one exceeds
    /// `loop_reject_chi2`, optimising again each time); then, for up to `refine_rounds` rounds,
    /// re-registers the edges the optimisation moved and optimises again, until no edge's
    /// measurement changed by more than the loop σ floor. The report sums the iterations and
    /// times of the optimisations (not of the re-registrations, counted apart).
    pub fn optimise(&mut self) -> Result<OptimiseReport, SlamError> {
        let mut before = self.graph.poses().to_vec();
        let mut total = self.optimise_graph()?;
        for _ in 0..self.config.refine_rounds {
            if self.refine_round(&before) == 0 {
                break;
            }
            before = self.graph.poses().to_vec();
            let next = self.optimise_graph()?;
            total = OptimiseReport {
                iterations: total.iterations + next.iterations,
                secs: total.secs + next.secs,
                initial_cost: total.initial_cost,
                ..next
            };
        }
        self.stats.optimisations += 1;
        let ms = total.secs * 1e3;
        self.stats.optimisation_ms_total += ms;
        self.stats.optimisation_ms_max = self.stats.optimisation_ms_max.max(ms);
        Ok(total)
    }

    /// One optimisation with the switch-off of inconsistent loops.
    fn optimise_graph(&mut self) -> Result<OptimiseReport, SlamError> {
        let settings = OptimiseSettings {
            max_iterations: self.config.max_iterations,
            loop_kernel_scale: self.config.loop_kernel_scale,
        };
        let (report, switched) = self
            .graph
            .optimise_switching(&settings, self.config.loop_reject_chi2)?;
        self.stats.loop_closures_switched_off += switched.len();
        Ok(report)
    }

    /// `true` when a change (m, rad) exceeds the loop σ floor.
    fn beyond_floor(&self, (translation_m, rotation_rad): (f64, f64)) -> bool {
        let c = &self.config;
        translation_m > c.loop_sigma_floor_m || rotation_rad > c.loop_sigma_floor_deg.to_radians()
    }

    /// Re-registers every active registered edge (loops, and odometry edges that
    /// `odometry_registration` registers) whose keyframes moved relative to each other by more
    /// than the loop σ floor since `before`; how many measurements changed by more than it.
    fn refine_round(&mut self, before: &[Pose]) -> usize {
        let poses = self.graph.poses();
        let moved: Vec<usize> = (self.graph.edges().iter().enumerate())
            .filter(|(_, e)| e.active && self.refinable(e))
            .filter(|(_, e)| {
                let was = before[e.from].inverse() * before[e.to];
                let now = poses[e.from].inverse() * poses[e.to];
                self.beyond_floor(se3::magnitude(&(was.inverse() * now)))
            })
            .map(|(i, _)| i)
            .collect();
        self.stats.refine_rounds += 1;
        let changes: Vec<(f64, f64)> = moved
            .into_iter()
            .filter_map(|i| self.reregister(i))
            .collect();
        changes
            .into_iter()
            .filter(|&c| self.beyond_floor(c))
            .count()
    }

    /// `true` for the edges a registration made: loops, and the odometry edges between
    /// keyframes that `odometry_registration` registers.
    fn refinable(&self, edge: &Edge) -> bool {
        match edge.kind {
            EdgeKind::Loop => true,
            EdgeKind::Odometry => {
                self.odometry_registrable(&self.keyframes[edge.from], &self.keyframes[edge.to])
            }
        }
    }

    /// Re-registers edge `index` from the current estimate with the checks it was added with
    /// (loops: the search bounds; odometry: 3σ of the drift model); when the match passes, its
    /// measurement and information replace the edge's. The change of the measurement (m, rad)
    /// when replaced, else `None` (the edge is kept).
    fn reregister(&mut self, index: usize) -> Option<(f64, f64)> {
        let edge = self.graph.edges()[index];
        let poses = self.graph.poses();
        let guess = poses[edge.from].inverse() * poses[edge.to];
        let (target, source) = (&self.keyframes[edge.from], &self.keyframes[edge.to]);
        let found = register_keyframes(target, source, &guess, &self.map, &self.registration);
        let found = found.ok()?;
        self.stats.edges_reregistered += 1;
        self.stats.reregistration_ms_total += found.secs * 1e3;
        let c = &self.config;
        let (bound_m, bound_deg) = match edge.kind {
            EdgeKind::Loop => (self.search_radius_m(), c.loop_max_correction_deg),
            EdgeKind::Odometry => c.drift_bounds(guess.translation.vector.norm()),
        };
        let min_inliers = c.loop_min_inlier_fraction;
        check_match(&found, &guess, min_inliers, bound_m, bound_deg).ok()?;
        let information = self.match_information(&found)?;
        let z = found.target_from_source;
        self.graph.remeasure(index, z, information).ok()?;
        self.stats.edges_remeasured += 1;
        Some(se3::magnitude(&(edge.from_from_to.inverse() * z)))
    }

    /// The global map: every keyframe's points in the world frame, at the graph's estimate
    /// (`optimised`) or at the egocentric poses they were taken at.
    pub fn global_points(&self, optimised: bool) -> Vec<nalgebra::Vector3<f64>> {
        (self.keyframes.iter().zip(self.graph.poses()))
            .flat_map(|(k, graph_pose)| {
                let pose = if optimised {
                    *graph_pose
                } else {
                    k.world_from_keyframe
                };
                k.points_in_keyframe
                    .iter()
                    .map(move |p| (pose * nalgebra::Point3::from(p.cast::<f64>())).coords)
            })
            .collect()
    }

    /// The global map: [`Slam::global_points`] at the optimised poses, fused into the centroid
    /// of each voxel of edge `voxel_m` (sorted by voxel).
    pub fn global_map(&self, voxel_m: f64) -> Vec<nalgebra::Vector3<f64>> {
        voxel_centroids(&self.global_points(true), voxel_m)
    }

    /// `world_from_keyframe` of every keyframe in the current estimate.
    pub fn keyframe_poses(&self) -> &[Pose] {
        self.graph.poses()
    }

    /// The egocentric `trajectory` corrected by the graph: each pose moved by the correction
    /// `C = T_graph · T_ego⁻¹` of its keyframes, interpolated by stamp between the keyframe
    /// before and after it (the first or last keyframe's outside them).
    pub fn correct(&self, trajectory: &[StampedPose]) -> Vec<StampedPose> {
        let corrections: Vec<(f64, Pose)> = (self.keyframes.iter().zip(self.graph.poses()))
            .map(|(k, p)| (k.stamp_secs, p * k.world_from_keyframe.inverse()))
            .collect();
        trajectory
            .iter()
            .map(|p| StampedPose {
                stamp_secs: p.stamp_secs,
                world_from_sensor: correction_at(&corrections, p.stamp_secs) * p.world_from_sensor,
            })
            .collect()
    }
}

/// `true` when both keyframes' poses carry a registration covariance (registered egocentric
/// poses, scan to map), `false` when either is an odometry prior's (infinite covariance).
fn registered_poses(a: &Keyframe, b: &Keyframe) -> bool {
    (a.covariance.iter())
        .chain(b.covariance.iter())
        .all(|v| v.is_finite())
}

/// The correction at `stamp` between the keyframes around it.
fn correction_at(corrections: &[(f64, Pose)], stamp: Option<f64>) -> Pose {
    let (Some(first), Some(last)) = (corrections.first(), corrections.last()) else {
        return Pose::identity();
    };
    let Some(t) = stamp else { return last.1 };
    let after = corrections.partition_point(|(s, _)| *s <= t);
    if after == 0 {
        return first.1;
    }
    if after == corrections.len() {
        return last.1;
    }
    let ((t0, c0), (t1, c1)) = (corrections[after - 1], corrections[after]);
    let s = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
    se3::interpolate(&c0, &c1, s)
}
