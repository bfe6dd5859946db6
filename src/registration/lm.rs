//! Levenberg–Marquardt on SE(3) with the left update `T ← exp(δ)·T`.
//!
//! Each iteration re-associates and linearises at the current pose (EM-style for the mixture),
//! then tries damped steps against the *frozen* associations until the error decreases.

use super::LinearSystem;
use crate::math::{Pose, se3};

/// A least-squares problem over a pose.
pub trait Objective {
    /// Associates at `pose` and returns the normal equations there.
    fn linearize(&mut self, pose: &Pose) -> LinearSystem;
    /// The error at `pose` with the associations of the last [`Objective::linearize`].
    fn error(&self, pose: &Pose) -> f64;
}

/// What the optimiser reached.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LmOutcome {
    /// The final pose.
    pub pose: Pose,
    /// Number of linearisations.
    pub iterations: usize,
    /// `true` when the last step was below the thresholds.
    pub converged: bool,
    /// The linearisation at the last associated pose.
    pub last: LinearSystem,
}

/// Damping bounds and the number of damped tries per iteration.
const LAMBDA_INIT: f64 = 1e-4;
const LAMBDA_MIN: f64 = 1e-8;
const LAMBDA_MAX: f64 = 1e6;

/// Minimises `objective` from `guess` for at most `max_iterations` linearisations.
pub fn optimize<O: Objective>(
    objective: &mut O,
    guess: &Pose,
    max_iterations: usize,
    converged_translation_m: f64,
    converged_rotation_rad: f64,
) -> LmOutcome {
    let mut pose = *guess;
    let mut lambda = LAMBDA_INIT;
    let mut last = LinearSystem::default();
    for iteration in 1..=max_iterations {
        last = objective.linearize(&pose);
        if last.inliers == 0 {
            return outcome(pose, iteration, false, last);
        }
        let Some((step, next)) = damped_step(objective, &last, &pose, &mut lambda) else {
            // No step decreases the error: a (numerical) minimum.
            return outcome(pose, iteration, true, last);
        };
        pose = next;
        let (dt, dr) = (
            step.fixed_rows::<3>(0).norm(),
            step.fixed_rows::<3>(3).norm(),
        );
        if dt < converged_translation_m && dr < converged_rotation_rad {
            return outcome(pose, iteration, true, last);
        }
    }
    outcome(pose, max_iterations, false, last)
}

fn outcome(pose: Pose, iterations: usize, converged: bool, last: LinearSystem) -> LmOutcome {
    LmOutcome {
        pose,
        iterations,
        converged,
        last,
    }
}

/// Raises the damping until a step lowers the frozen error; lowers it after a success.
fn damped_step<O: Objective>(
    objective: &O,
    system: &LinearSystem,
    pose: &Pose,
    lambda: &mut f64,
) -> Option<(crate::math::Twist, Pose)> {
    while *lambda <= LAMBDA_MAX {
        if let Some(step) = system.solve_damped(*lambda) {
            let candidate = se3::left_update(&step, pose);
            if objective.error(&candidate) <= system.error {
                *lambda = (*lambda * 0.1).max(LAMBDA_MIN);
                return Some((step, candidate));
            }
        }
        *lambda *= 10.0;
    }
    *lambda = LAMBDA_INIT;
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix6, Vector6};

    /// A quadratic bowl around a known pose: error = |log(T·target⁻¹)|².
    struct Bowl {
        target: Pose,
    }

    impl Objective for Bowl {
        fn linearize(&mut self, pose: &Pose) -> LinearSystem {
            let r = se3::log(&(pose * self.target.inverse()));
            LinearSystem {
                h: Matrix6::identity(),
                b: r,
                error: r.norm_squared(),
                inliers: 1,
            }
        }
        fn error(&self, pose: &Pose) -> f64 {
            se3::log(&(pose * self.target.inverse())).norm_squared()
        }
    }

    #[test]
    fn finds_the_minimum_of_a_bowl() {
        let target = se3::exp(&Vector6::new(0.5, -0.3, 0.2, 0.1, 0.2, -0.3));
        let out = optimize(&mut Bowl { target }, &Pose::identity(), 50, 1e-9, 1e-9);
        assert!(out.converged);
        assert!(se3::log(&(out.pose * target.inverse())).norm() < 1e-8);
    }
}
