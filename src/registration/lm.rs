//! Levenberg–Marquardt on SE(3) with the left update `T ← exp(δ)·T`.
//!
//! Each iteration re-associates and linearises at the current pose (EM-style for the mixture),
//! then tries damped steps against the *frozen* associations until the error decreases.

use nalgebra::Matrix6;

use super::LinearSystem;
use super::degeneracy::scaled_eigen;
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

/// How [`optimize`] runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LmSettings {
    /// Most linearisations.
    pub max_iterations: usize,
    /// A step below both thresholds ends the optimisation as converged (m, rad).
    pub converged_translation_m: f64,
    /// See `converged_translation_m`.
    pub converged_rotation_rad: f64,
    /// Solution remapping (Zhang, Kaess & Singh, ICRA 2016): each step is projected onto the
    /// directions the linearisation constrains, so an unobservable direction (a corridor's axis)
    /// stays at the guess instead of wandering. `None`: full steps.
    pub remap: Option<Remap>,
}

/// When a direction counts as unconstrained: its eigenvalue of the lever-scaled Hessian (see
/// [`super::information_of`]) is below `ratio` times the largest.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Remap {
    /// The eigenvalue ratio below which a direction is held.
    pub ratio: f64,
    /// RMS range of the candidates (m): a rotation of `φ` counts as `φ · lever_m` metres.
    pub lever_m: f64,
}

/// Minimises `objective` from `guess`.
pub fn optimize<O: Objective>(objective: &mut O, guess: &Pose, settings: &LmSettings) -> LmOutcome {
    let mut pose = *guess;
    let mut lambda = LAMBDA_INIT;
    let mut last = LinearSystem::default();
    let (converged_translation_m, converged_rotation_rad) = (
        settings.converged_translation_m,
        settings.converged_rotation_rad,
    );
    let max_iterations = settings.max_iterations;
    for iteration in 1..=max_iterations {
        last = objective.linearize(&pose);
        if last.inliers == 0 {
            return outcome(pose, iteration, false, last);
        }
        let projector = settings
            .remap
            .and_then(|r| constrained_projector(&last.h, &r));
        let stepped = damped_step(objective, &last, &pose, &mut lambda, projector.as_ref());
        let Some((step, next)) = stepped else {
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

/// The projector onto the constrained directions of `h` (over the unscaled twist), or `None`
/// when every direction is constrained.
fn constrained_projector(h: &Matrix6<f64>, remap: &Remap) -> Option<Matrix6<f64>> {
    let (s, eig) = scaled_eigen(h, remap.lever_m);
    let max = eig.eigenvalues.max();
    if !(max.is_finite() && max > 0.0) {
        return None;
    }
    let held = (0..6).filter(|&k| eig.eigenvalues[k] < remap.ratio * max);
    let mut p = Matrix6::identity();
    let mut any = false;
    for k in held {
        let v = eig.eigenvectors.column(k);
        p -= v * v.transpose();
        any = true;
    }
    // Steps are twists δ = S y with y the scaled variables: δ' = S P S⁻¹ δ.
    let inverse = s.map(|v| 1.0 / v);
    any.then(|| Matrix6::from_diagonal(&s) * p * Matrix6::from_diagonal(&inverse))
}

/// Raises the damping until a step lowers the frozen error; lowers it after a success. A step
/// is first projected by `projector` (see [`LmSettings::remap`]).
fn damped_step<O: Objective>(
    objective: &O,
    system: &LinearSystem,
    pose: &Pose,
    lambda: &mut f64,
    projector: Option<&Matrix6<f64>>,
) -> Option<(crate::math::Twist, Pose)> {
    while *lambda <= LAMBDA_MAX {
        if let Some(step) = system.solve_damped(*lambda) {
            let step = projector.map_or(step, |p| p * step);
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
    use nalgebra::Vector6;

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
        let out = optimize(&mut Bowl { target }, &Pose::identity(), &settings(None));
        assert!(out.converged);
        assert!(se3::log(&(out.pose * target.inverse())).norm() < 1e-8);
    }

    fn settings(remap: Option<Remap>) -> LmSettings {
        LmSettings {
            max_iterations: 50,
            converged_translation_m: 1e-9,
            converged_rotation_rad: 1e-9,
            remap,
        }
    }

    /// A bowl that all but ignores x (weight 1e-9): without remapping x still goes to the
    /// target (Gauss–Newton scales the step by the inverse weight); with it x stays at the guess
    /// while the other directions converge.
    struct Trough {
        target: Pose,
    }

    const WEIGHTS: [f64; 6] = [1e-9, 1.0, 1.0, 1.0, 1.0, 1.0];

    impl Objective for Trough {
        fn linearize(&mut self, pose: &Pose) -> LinearSystem {
            let r = se3::log(&(pose * self.target.inverse()));
            let w = Vector6::from_column_slice(&WEIGHTS);
            LinearSystem {
                h: Matrix6::from_diagonal(&w),
                b: w.component_mul(&r),
                error: self.error(pose),
                inliers: 1,
            }
        }
        fn error(&self, pose: &Pose) -> f64 {
            let r = se3::log(&(pose * self.target.inverse()));
            (0..6).map(|k| WEIGHTS[k] * r[k] * r[k]).sum()
        }
    }

    #[test]
    fn remapping_holds_the_unconstrained_direction() {
        let target = se3::exp(&Vector6::new(0.5, -0.3, 0.2, 0.0, 0.0, 0.0));
        let remap = Remap {
            ratio: 1e-3,
            lever_m: 1.0,
        };
        let free = optimize(&mut Trough { target }, &Pose::identity(), &settings(None));
        assert!((free.pose.translation.vector.x - 0.5).abs() < 1e-3);
        let held = optimize(
            &mut Trough { target },
            &Pose::identity(),
            &settings(Some(remap)),
        );
        let t = held.pose.translation.vector;
        assert!(t.x.abs() < 1e-9, "x moved to {}", t.x);
        assert!((t.y + 0.3).abs() < 1e-6 && (t.z - 0.2).abs() < 1e-6, "{t}");
    }
}
