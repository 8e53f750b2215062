//! A small feasibility solver for the upper-level problems: projected Levenberg–Marquardt on
//! stacked residuals in the tangent chart of [`crate::hand::config`].
//!
//! # Math
//! A problem supplies, at an iterate q, a residual vector r(q) ∈ Rᵐ and its Jacobian
//! A = ∂r/∂δ (m × (6+n)) in the increment directions δ. Inequality constraints g(q) ≥ b enter
//! as hinge residuals w·max(0, b − g), so r = 0 exactly when every constraint holds and the
//! objective residuals vanish. Only the *free* directions F (the six wrist directions and the
//! non-held joints) move. Each iteration solves
//!
//! ```text
//!   (A_Fᵀ A_F + λ (diag(A_Fᵀ A_F) + τ I)) δ_F = −A_Fᵀ r
//! ```
//!
//! over the free directions not pinned at a joint limit (a limit is pinned when the gradient
//! A_Fᵀ r pushes outwards), caps the step's size, re-centres with q ← clamp(q ⊕ δ) and accepts
//! the step only if ½‖r‖² decreases (λ shrinks on success and grows on failure). It stops when
//! the problem reports its constraints satisfied, when no step decreases the cost, or at the
//! iteration limit, or when an accepted step barely lowers the cost. Its status is advisory: certification recomputes everything from q.

use super::OptimisationError;
use crate::hand::{HandConfig, HandModel};
use crate::math::Real;
use nalgebra::{DMatrix, DVector};
use std::time::Instant;

/// Residuals of a problem at one iterate.
#[derive(Clone, Debug)]
pub struct Residuals {
    /// r(q), length m.
    pub values: DVector<Real>,
    /// ∂r/∂δ, m × (6+n).
    pub jacobian: DMatrix<Real>,
    /// Whether the problem's stopping test holds at this iterate.
    pub satisfied: bool,
}

/// A least-squares feasibility problem over hand configurations.
pub trait ResidualProblem {
    /// Residuals and Jacobian at `q`.
    fn evaluate(&mut self, q: &HandConfig) -> Result<Residuals, OptimisationError>;
}

/// What a solve did; the status is the solver's own and is never trusted for certification.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SolveStats {
    /// The problem's stopping test held at the returned iterate.
    pub converged: bool,
    /// Solver runs (1 for one solve; summed by [`SolveStats::then`]).
    pub solves: usize,
    /// Accepted steps.
    pub iterations: usize,
    /// Residual evaluations.
    pub evaluations: usize,
    /// Wall-clock time, seconds.
    pub seconds: Real,
    /// ½‖r‖² at the returned iterate.
    pub cost: Real,
}

impl SolveStats {
    /// These stats followed by `next`: counts and time add up, the rest is `next`'s.
    pub fn then(&self, next: &SolveStats) -> SolveStats {
        SolveStats {
            converged: next.converged,
            solves: self.solves + next.solves,
            iterations: self.iterations + next.iterations,
            evaluations: self.evaluations + next.evaluations,
            seconds: self.seconds + next.seconds,
            cost: next.cost,
        }
    }
}

/// A solver for [`ResidualProblem`]s.
pub trait FeasibilitySolver {
    /// Solves from `start`, moving only the increment directions in `free` (indices into δ,
    /// ascending). Returns the final iterate and the statistics.
    fn solve(
        &self,
        model: &HandModel,
        problem: &mut dyn ResidualProblem,
        start: &HandConfig,
        free: &[usize],
    ) -> Result<(HandConfig, SolveStats), OptimisationError>;
}

/// Projected Levenberg–Marquardt (module docs).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct LevenbergMarquardt {
    /// Iteration limit (accepted steps).
    pub max_iterations: usize,
    /// Residual-evaluation limit.
    pub max_evaluations: usize,
    /// Initial damping λ.
    pub initial_damping: Real,
    /// Largest wrist translation per step, metres.
    pub max_translation: Real,
    /// Largest wrist rotation or joint change per step, radians.
    pub max_angle: Real,
    /// Stop when an accepted step lowers the cost by less than this fraction.
    pub min_relative_decrease: Real,
}

impl Default for LevenbergMarquardt {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            max_evaluations: 300,
            initial_damping: 1e-3,
            max_translation: 0.02,
            max_angle: 0.3,
            min_relative_decrease: 1e-6,
        }
    }
}

/// The free increment directions of `model`: the six wrist directions and every joint that is
/// not held.
pub fn free_directions(model: &HandModel) -> Vec<usize> {
    (0..model.dof())
        .filter(|&i| i < 6 || !model.held_joints.iter().any(|&(j, _)| j + 6 == i))
        .collect()
}

fn clamp_free(model: &HandModel, q: &mut HandConfig, free: &[usize]) {
    for &i in free.iter().filter(|&&i| i >= 6) {
        let jt = &model.joints[i - 6];
        q.joints[i - 6] = q.joints[i - 6].clamp(jt.lower, jt.upper);
    }
}

fn cost(r: &Residuals) -> Real {
    0.5 * r.values.norm_squared()
}

impl FeasibilitySolver for LevenbergMarquardt {
    fn solve(
        &self,
        model: &HandModel,
        problem: &mut dyn ResidualProblem,
        start: &HandConfig,
        free: &[usize],
    ) -> Result<(HandConfig, SolveStats), OptimisationError> {
        let timer = Instant::now();
        start
            .check(model)
            .map_err(|e| OptimisationError::BadInput(e.to_string()))?;
        let mut q = start.clone();
        clamp_free(model, &mut q, free);
        let mut res = problem.evaluate(&q)?;
        let mut stats = SolveStats {
            solves: 1,
            evaluations: 1,
            ..Default::default()
        };
        let mut lambda = self.initial_damping;
        while !res.satisfied
            && stats.iterations < self.max_iterations
            && stats.evaluations < self.max_evaluations
        {
            let a = res.jacobian.select_columns(free);
            let g = a.tr_mul(&res.values);
            let h = a.tr_mul(&a);
            let open: Vec<usize> = (0..free.len())
                .filter(|&k| {
                    let i = free[k];
                    if i < 6 {
                        return true;
                    }
                    let (v, jt) = (q.joints[i - 6], &model.joints[i - 6]);
                    !((v <= jt.lower && g[k] > 0.0) || (v >= jt.upper && g[k] < 0.0))
                })
                .collect();
            let h_open = h.select_rows(&open).select_columns(&open);
            let g_open = g.select_rows(&open);
            let mut accepted = false;
            let mut stalled = false;
            while stats.evaluations < self.max_evaluations {
                let mut m = h_open.clone();
                for k in 0..open.len() {
                    m[(k, k)] += lambda * (h_open[(k, k)] + 1e-6);
                }
                // A non-finite model (e.g. a NaN Jacobian) never factors: give up rather than
                // raise the damping forever.
                let Some(chol) = m.cholesky() else {
                    lambda *= 10.0;
                    if !lambda.is_finite() || lambda > 1e8 {
                        break;
                    }
                    continue;
                };
                let step = -chol.solve(&g_open);
                let mut delta = vec![0.0; model.dof()];
                for (k, &o) in open.iter().enumerate() {
                    delta[free[o]] = step[k];
                }
                let t = (delta[0] * delta[0] + delta[1] * delta[1] + delta[2] * delta[2]).sqrt();
                let w = (delta[3] * delta[3] + delta[4] * delta[4] + delta[5] * delta[5]).sqrt();
                let j = delta[6..].iter().fold(0.0, |m: Real, d| m.max(d.abs()));
                let scale = (self.max_translation / t)
                    .min(self.max_angle / w)
                    .min(self.max_angle / j)
                    .min(1.0);
                if !scale.is_finite() || scale <= 0.0 {
                    break;
                }
                delta.iter_mut().for_each(|d| *d *= scale);
                let mut trial = q.retract(&delta);
                clamp_free(model, &mut trial, free);
                let trial_res = problem.evaluate(&trial)?;
                stats.evaluations += 1;
                if trial_res.values.iter().all(|x| x.is_finite()) && cost(&trial_res) < cost(&res) {
                    stalled =
                        cost(&res) - cost(&trial_res) <= self.min_relative_decrease * cost(&res);
                    q = trial;
                    res = trial_res;
                    lambda = (lambda / 3.0).max(1e-9);
                    accepted = true;
                    break;
                }
                lambda *= 5.0;
                if lambda > 1e8 {
                    break;
                }
            }
            if !accepted {
                break;
            }
            stats.iterations += 1;
            if stalled && !res.satisfied {
                break;
            }
        }
        stats.converged = res.satisfied;
        stats.cost = cost(&res);
        stats.seconds = timer.elapsed().as_secs_f64();
        Ok((q, stats))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Iso3;

    /// Unsatisfiable, with a NaN Jacobian: the damped system never factors.
    struct NanJacobian;

    impl ResidualProblem for NanJacobian {
        fn evaluate(&mut self, _q: &HandConfig) -> Result<Residuals, OptimisationError> {
            Ok(Residuals {
                values: DVector::from_element(3, 1.0),
                jacobian: DMatrix::from_element(3, 22, Real::NAN),
                satisfied: false,
            })
        }
    }

    #[test]
    fn a_nan_jacobian_ends_the_solve_instead_of_looping() {
        let model = HandModel::allegro_right();
        let start = HandConfig::neutral(&model, Iso3::identity());
        let free = free_directions(&model);
        let (q, stats) = LevenbergMarquardt::default()
            .solve(&model, &mut NanJacobian, &start, &free)
            .unwrap();
        assert!(!stats.converged);
        assert_eq!(stats.iterations, 0);
        assert_eq!(q, start);
    }
}
