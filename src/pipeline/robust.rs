//! Verified registration with a wider basin (DESIGN.md §8): the cheap attempt first, more only
//! when it is doubtful.
//!
//! Every attempt is verified ([`crate::registration::verify`]): the fraction of the scan's
//! points lying on the map's surfels at its pose, and (when that passes) the fraction that the
//! map's occupied cells say cannot have been seen from there ([`seen_through`]). The first attempt (the configured method from
//! the prediction) is kept when it is usable, verified above
//! [`PipelineConfig::retry_inlier_fraction`], converged, and its mixture and refinement stages
//! agree. Otherwise it is doubtful, and further attempts start from the prediction coarse to
//! fine over the map's levels, from zero motion (the last pose), and from yaw samples around
//! the prediction (each plain and coarse to fine); the first confident one ends the search,
//! else the best verified one (highest inlier fraction) wins. Under an odometry prediction with
//! the odometry gate on, only the first attempt runs: the gate would overrule any other.

use nalgebra::{UnitQuaternion, Vector3};

use super::{PipelineConfig, Prediction};
use crate::map::{MapView, MultiResMap};
use crate::math::{Pose, se3};
use crate::registration::verify::verify_with;
use crate::registration::{LineBeam, Registration, RegistrationResult, Termination, Verification};

/// One verified registration attempt.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Attempt {
    /// The registration.
    pub result: RegistrationResult,
    /// Verification at its pose.
    pub verification: Verification,
    /// How far the refinement moved the mixture's pose (m, rad); zero without refinement.
    pub disagreement: (f64, f64),
    /// `true` when the pose left the IMU's prediction by more than its gate
    /// ([`Prediction::imu_gate`]).
    pub outside_imu_gate: bool,
}

impl Attempt {
    /// A usable termination inside the IMU's gate, verified above
    /// [`PipelineConfig::min_inlier_fraction`] and seen through the map at most
    /// [`PipelineConfig::max_seen_through_fraction`].
    pub fn passes(&self, config: &PipelineConfig) -> bool {
        self.result.termination.is_usable()
            && !self.outside_imu_gate
            && verification_passes(&self.verification, config)
    }

    /// Passes, converged, verified above [`PipelineConfig::retry_inlier_fraction`], and the
    /// two stages agree within the retry bounds.
    pub fn is_confident(&self, config: &PipelineConfig) -> bool {
        let (dt, dr) = self.disagreement;
        self.passes(config)
            && self.result.termination != Termination::MaxIterations
            && self.verification.inlier_fraction() >= config.retry_inlier_fraction
            && dt <= config.retry_disagreement_m
            && dr <= config.retry_disagreement_deg.to_radians()
    }

    /// Ranks attempts: passing first, then the higher inlier fraction.
    fn better_than(&self, other: &Attempt, config: &PipelineConfig) -> bool {
        let key = |a: &Attempt| (a.passes(config), a.verification.inlier_fraction());
        let (a, b) = (key(self), key(other));
        a.0 && !b.0 || (a.0 == b.0 && a.1 > b.1)
    }
}

/// Verified above [`PipelineConfig::min_inlier_fraction`] and seen through the map at most
/// [`PipelineConfig::max_seen_through_fraction`].
pub fn verification_passes(v: &Verification, config: &PipelineConfig) -> bool {
    v.inlier_fraction() >= config.min_inlier_fraction
        && v.seen_through_fraction() <= config.max_seen_through_fraction
}

/// What verified registration reached.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Verified {
    /// The best attempt (the first one when no other passed).
    pub best: Attempt,
    /// Registrations run.
    pub attempts: usize,
    /// Verification at the odometry prediction itself, when no attempt passed under it.
    pub at_prediction: Option<Verification>,
}

impl Verified {
    /// One more attempt, kept when it passes and is better than the best so far.
    fn consider(&mut self, attempt: Attempt, config: &PipelineConfig) {
        self.attempts += 1;
        if attempt.passes(config) && attempt.better_than(&self.best, config) {
            self.best = attempt;
        }
    }
}

/// Registers `points` (sensor frame) against `map` from `prediction`, verifying and retrying as
/// the module says; `last` is the last accepted pose (zero motion).
pub(super) fn register(
    registration: &Registration,
    map: &MultiResMap,
    points: &[Vector3<f64>],
    lines: Option<&[LineBeam]>,
    prediction: &Prediction,
    last: Option<&Pose>,
    config: &PipelineConfig,
) -> Verified {
    let sigma = registration.config().sigma_cell_fraction;
    let prepared = registration.prepare(points, lines);
    let view = std::cell::OnceCell::new();
    let unexplained = std::cell::RefCell::new(Vec::new());
    let check = |pose: &Pose| {
        let mut unexplained = unexplained.borrow_mut();
        unexplained.clear();
        let mut v = verify_with(map, points, pose, sigma, |q| unexplained.push(q));
        if v.inlier_fraction() >= config.min_inlier_fraction {
            let view = view.get_or_init(|| map.view());
            v.seen_through = seen_through(map, view, &unexplained, pose);
        }
        v
    };
    let attempt = |r: &Registration, guess: &Pose| {
        let (mixture, result) = r.register_prepared(map, &prepared, guess);
        let disagreement = mixture.map_or((0.0, 0.0), |m| {
            se3::magnitude(&(m.inverse() * result.world_from_sensor))
        });
        let outside_imu_gate = prediction
            .imu_gate
            .is_some_and(|g| g.is_outside(&prediction.pose, &result.world_from_sensor));
        Attempt {
            result,
            verification: check(&result.world_from_sensor),
            disagreement,
            outside_imu_gate,
        }
    };
    let first = attempt(registration, &prediction.pose);
    let mut verified = Verified {
        best: first,
        attempts: 1,
        at_prediction: None,
    };
    let gated = prediction.from_odometry
        && (config.odometry_gate_m.is_some() || config.odometry_gate_deg.is_some());
    let hopeless = matches!(
        first.result.termination,
        Termination::EmptyMap | Termination::TooFewPoints
    );
    if first.is_confident(config) || hopeless {
        return verified;
    }
    if config.retry && !gated {
        let mut coarse_config = registration.config().clone();
        coarse_config.coarse_to_fine = true;
        let coarse = Registration::new(coarse_config, registration.geometry().clone());
        // Outside the IMU's gate, first the prediction with the directions the scan does not
        // constrain held there: a degenerate registration slides along them.
        if first.outside_imu_gate && !registration.config().hold_unconstrained {
            let mut held_config = registration.config().clone();
            held_config.hold_unconstrained = true;
            let held = Registration::new(held_config, registration.geometry().clone());
            verified.consider(attempt(&held, &prediction.pose), config);
        }
        for (coarse_to_fine, guess) in hypotheses(prediction, last, config) {
            if verified.best.is_confident(config) {
                break;
            }
            let r = if coarse_to_fine {
                &coarse
            } else {
                registration
            };
            verified.consider(attempt(r, &guess), config);
        }
    }
    if (prediction.from_odometry || prediction.imu_gate.is_some()) && !verified.best.passes(config)
    {
        verified.at_prediction = Some(check(&prediction.pose));
    }
    verified
}

/// The further attempts, in order: `(coarse_to_fine, guess)`.
fn hypotheses(
    prediction: &Prediction,
    last: Option<&Pose>,
    config: &PipelineConfig,
) -> Vec<(bool, Pose)> {
    let coarse = config.retry_coarse_to_fine;
    let mut out = Vec::new();
    if coarse {
        out.push((true, prediction.pose));
    }
    let mut guesses: Vec<Pose> = last.copied().into_iter().collect();
    guesses.extend(config.retry_yaw_deg.iter().map(|deg| {
        let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), deg.to_radians());
        Pose::from_parts(prediction.pose.translation, yaw * prediction.pose.rotation)
    }));
    for guess in guesses {
        out.push((false, guess));
        if coarse {
            out.push((true, guess));
        }
    }
    out
}

/// The points of `unexplained` (world frame: the sampled points at `pose` that no visible map
/// surfel within a cell explains, [`verify_with`]) that lie more than two cells
/// (of the level that answers) beyond the first occupied cell on their ray from the sensor:
/// returns no scan taken there could have measured, as the map's walls are in between.
///
/// Why it is needed beside the inlier fraction: a scan from elsewhere whose ground plane matches
/// the floor verifies on its ground points alone (the outdoor scan injected into the indoor
/// flight, `tests/pipeline/robust.rs`: 0.53 of its points on the map's surfels, 0.50
/// required), but its buildings and trees lie beyond the storey's walls: 34 % of its points are
/// seen through them. Right scans of the simulated flights and of BALM are seen through at most
/// 10 % (rays grazing the ground, through doorways at the cell edges).
pub fn seen_through(
    map: &MultiResMap,
    view: &MapView,
    unexplained: &[Vector3<f64>],
    pose: &Pose,
) -> usize {
    let o = pose.translation.vector;
    let mut n = 0;
    for q in unexplained {
        let range = (q - o).norm();
        if let Some(hit) = view.raycast(&o, &(q - o), range)
            && hit.distance < range - 2.0 * map.cell_size(hit.level)
        {
            n += 1;
        }
    }
    n
}
