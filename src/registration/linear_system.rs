//! The normal equations of one linearisation: `H δ = −b` over the left twist.
//!
//! Factors produce a [`LinearSystem`] each; they are summed with `+`, so a serial fold and a
//! parallel reduce are the same code.

use std::ops::{Add, AddAssign};

use nalgebra::{Matrix6, Vector6};

use crate::math::Twist;

/// `H = Σ Jᵀ Ω J`, `b = Σ Jᵀ Ω r`, `error = Σ rᵀ Ω r` and the number of contributing factors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinearSystem {
    /// Gauss–Newton approximation of the Hessian (over the left twist).
    pub h: Matrix6<f64>,
    /// Gradient half: `b = Jᵀ Ω r`.
    pub b: Vector6<f64>,
    /// Weighted squared error `Σ rᵀ Ω r`.
    pub error: f64,
    /// Number of factors that contributed.
    pub inliers: usize,
}

impl Default for LinearSystem {
    fn default() -> Self {
        Self {
            h: Matrix6::zeros(),
            b: Vector6::zeros(),
            error: 0.0,
            inliers: 0,
        }
    }
}

impl Add for LinearSystem {
    type Output = LinearSystem;
    fn add(self, other: LinearSystem) -> LinearSystem {
        LinearSystem {
            h: self.h + other.h,
            b: self.b + other.b,
            error: self.error + other.error,
            inliers: self.inliers + other.inliers,
        }
    }
}

impl AddAssign for LinearSystem {
    fn add_assign(&mut self, other: LinearSystem) {
        self.h += other.h;
        self.b += other.b;
        self.error += other.error;
        self.inliers += other.inliers;
    }
}

impl LinearSystem {
    /// The Levenberg–Marquardt step: solves `(H + λ·diag(H)) δ = −b`; `None` when singular.
    pub fn solve_damped(&self, lambda: f64) -> Option<Twist> {
        let mut damped = self.h;
        for k in 0..6 {
            damped[(k, k)] += lambda * self.h[(k, k)].max(1e-12);
        }
        let step = damped.cholesky()?.solve(&(-self.b));
        step.iter().all(|v| v.is_finite()).then_some(step)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sum_is_componentwise() {
        let a = LinearSystem {
            h: Matrix6::identity(),
            b: Vector6::repeat(1.0),
            error: 2.0,
            inliers: 3,
        };
        let s = a + a;
        assert_eq!(s.h, Matrix6::identity() * 2.0);
        assert_eq!(s.b, Vector6::repeat(2.0));
        assert_eq!((s.error, s.inliers), (4.0, 6));
        let mut t = LinearSystem::default();
        t += a;
        assert_eq!(t, a);
    }

    #[test]
    fn undamped_step_solves_normal_equations() {
        let h = Matrix6::from_fn(|i, j| if i == j { 2.0 + i as f64 } else { 0.1 });
        let b = Vector6::new(1.0, -2.0, 0.5, 0.0, 3.0, -1.0);
        let sys = LinearSystem {
            h,
            b,
            error: 0.0,
            inliers: 1,
        };
        let step = sys.solve_damped(0.0).unwrap();
        assert!((h * step + b).norm() < 1e-12);
    }

    #[test]
    fn singular_system_has_no_step() {
        assert!(LinearSystem::default().solve_damped(0.0).is_none());
    }
}
