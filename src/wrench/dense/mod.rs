//! Eq. (5) with a dedicated dense primal–dual interior-point method: the problem of
//! [`crate::wrench::qp`] (same rows, same dual layout, same gradients), without clarabel's
//! sparse LDL and generic cones. clarabel stays the reference ([`crate::wrench::qp::WrenchQp`]).
//!
//! # Math
//! - Normalisation: the solver works with x = f / f_min, so the minimum-force rows read
//!   n̂ᵢ·xᵢ + s = −1. Forces, slacks and duals are multiplied back by f_min (J by f_min²), so
//!   scaling f_min scales the solution exactly.
//! - Problem: min ½xᵀPx s.t. Ax + s = b, s ∈ K, with P = 2GᵀG, G = [I … I; S₁ … S_k],
//!   Sᵢ = [(pᵢ − c)/L]×, so ½xᵀPx = J.
//! - Rows of contact i: the minimum-force row n̂ᵢ·xᵢ + s = −1, s ≥ 0; then
//!   - circular model: s = (−μ n̂ᵢ·xᵢ, t̂₁·xᵢ, t̂₂·xᵢ) ∈ SOC₃ with an orthonormal t̂₁, t̂₂ ⊥ n̂ᵢ.
//!     This is qp.rs's SOC₄ (−μ n̂·x, (I − n̂n̂ᵀ)x) in tangent coordinates; the SOC₃ dual
//!     (z₀, z₁, z₂) maps to the SOC₄ dual (z₀, z₁t̂₁ + z₂t̂₂) with the same Aᵀz and sᵀz, so the
//!     duals follow qp.rs's layout and [`crate::wrench::gradient`] applies unchanged, and
//!     the choice of t̂₁, t̂₂ does not enter the result;
//!   - pyramids: the face rows (d_k + β μ n̂ᵢ)·xᵢ + s = 0, s ≥ 0, of qp.rs.
//! - Optimality: Px + Aᵀz = 0, Ax + s = b, s ∘ z = 0, s, z ∈ K, with the Jordan product
//!   s ∘ z = (sᵀz, s₀z₁ + z₀s₁) on a SOC and elementwise on R₊; e its identity.
//! - Nesterov–Todd scaling W with Wz = W⁻¹s = λ: w = √(s/z) on R₊; on a SOC, W = β(2vvᵀ − Jd),
//!   Jd = diag(1, −1, −1), β = (det s / det z)^¼, v = (w̄ + e)/√(2(w̄₀ + 1)),
//!   w̄ = (s̄ + Jd z̄)/√(2(1 + s̄ᵀz̄)) with s̄ = s/√det s, z̄ = z/√det z (CVXOPT's form);
//!   W⁻¹ = β⁻¹(2 Jd v vᵀ Jd − Jd).
//! - Newton step: P dx + Aᵀdz = −r_x, A dx + ds = −r_z, λ ∘ (W⁻¹ds + W dz) = d_s with
//!   r_x = Px + Aᵀz, r_z = Ax + s − b. With u = λ⧵d_s, v = W⁻¹r_z + u, eliminating ds and dz
//!   leaves the normal equations (P + AᵀW⁻²A) dx = −r_x − AᵀW⁻¹v, then W dz = W⁻¹A dx + v,
//!   W⁻¹ds = u − W dz, ds = −r_z − A dx. The matrix is 3k × 3k and positive definite (each
//!   contact's rows have rank 3 and W⁻² ≻ 0, while P is only PSD); it is factored by Cholesky
//!   with each pivot floored at ε times its diagonal entry. Near the optimum W⁻² spans ~20
//!   orders of magnitude, so the reduced solve alone leaves dz inaccurate; each direction takes
//!   up to two steps of iterative refinement on the full Newton system (residuals of all
//!   three equations, the same factor), skipped once those residuals are below 1e-12.
//! - Mehrotra predictor–corrector: the affine step (d_s = −λ∘λ) gives the longest feasible
//!   step α_a and σ = (1 − α_a)³; the combined step has d_s = −λ∘λ − (W⁻¹ds_a)∘(W dz_a) + σμe,
//!   μ = sᵀz/ν (ν: linear rows plus cones). Steps go 0.99 of the way to the boundary, at most 1.
//! - Start (CVXOPT's coneqp): x solves (P + AᵀA)x = Aᵀb, s = b − Ax and z = −s, each then
//!   shifted along e until its smallest cone eigenvalue is at least 1.
//! - Stop, in normalised units: ‖r_z‖∞ ≤ tol(1 + ‖x‖∞), ‖r_x‖∞ ≤ tol(1 + ‖x‖∞) and
//!   sᵀz ≤ tol·max(1, J) ([`QpSettings::tol`]); `AlmostSolved` when the limit is reached
//!   (or progress stalls) with these holding for √tol. Since J − J* ≤ sᵀz at a feasible
//!   point, J is within tol·max(f_min², J) of the optimum.
//!
//! # Cost
//! No heap allocation in the iteration (workspaces are sized at construction); the result's
//! `Vec`s are the only allocations of a solve. About 8 iterations per solve on random grasps
//! (at most 15 seen), as clarabel.

mod ipm;
mod kkt;
mod soc;

use crate::math::{Point3, Real, Vec3};
use crate::wrench::cone::{FaceRow, TangentBasis};
use crate::wrench::qp::{
    assemble, check_counts, validate_config, validate_contacts, QpSettings, RawSolve,
    WrenchSolution,
};
use crate::wrench::{Contact, FrictionModel, WrenchConfig, WrenchError, WrenchSolver};
use ipm::Ipm;

/// A reusable dense interior-point [`WrenchSolver`] for Eq. (5) with the same results as
/// [`crate::wrench::qp::WrenchQp`]: built once for a contact count and a configuration, then
/// solved for new contacts without allocation inside the iteration.
///
/// `solver_status` uses clarabel's [`SolverStatus`](clarabel::solver::SolverStatus): `Solved`, `AlmostSolved`,
/// `MaxIterations`, `InsufficientProgress` or `NumericalError`.
pub struct DenseWrenchQp {
    config: WrenchConfig,
    settings: QpSettings,
    k: usize,
    faces: Vec<FaceRow>,
    bases: Vec<TangentBasis>,
    ipm: Ipm,
    x_out: Vec<Real>,
    z_out: Vec<Real>,
}

impl DenseWrenchQp {
    /// A solver for `k` ≥ 3 contacts with the default [`QpSettings`].
    pub fn new(k: usize, config: WrenchConfig) -> Result<Self, WrenchError> {
        Self::with_settings(k, config, QpSettings::default())
    }

    /// [`DenseWrenchQp::new`] with explicit [`QpSettings`] (`tol` and `max_iter` as in the
    /// module docs, `closure_tol` as for clarabel).
    pub fn with_settings(
        k: usize,
        config: WrenchConfig,
        settings: QpSettings,
    ) -> Result<Self, WrenchError> {
        validate_config(&config)?;
        if k < 3 {
            return Err(WrenchError::TooFewContacts { got: k });
        }
        let faces = config.friction.face_rows();
        let circular = config.friction == FrictionModel::Circular;
        let rows = if circular {
            5 * k
        } else {
            k * (1 + faces.len())
        };
        Ok(Self {
            config,
            settings,
            k,
            ipm: Ipm::new(k, 1 + faces.len(), circular),
            faces,
            bases: Vec::with_capacity(k),
            x_out: vec![0.0; 3 * k],
            z_out: vec![0.0; rows],
        })
    }

    fn solve_inner(
        &mut self,
        contacts: &[Contact],
        com: &Point3,
        axes: Option<&[Vec3]>,
    ) -> Result<WrenchSolution, WrenchError> {
        check_counts(self.k, contacts, axes)?;
        let cfg = self.config;
        validate_contacts(contacts, com, cfg.torque_length)?;
        self.bases.clear();
        if cfg.friction != FrictionModel::Circular {
            for (i, c) in contacts.iter().enumerate() {
                let basis = match axes {
                    Some(a) => TangentBasis::with_axis(&c.normal, &a[i]),
                    None => TangentBasis::new(&c.normal),
                }
                .ok_or(WrenchError::BadReferenceAxis { index: i })?;
                self.bases.push(basis);
            }
        }
        self.ipm.load(&cfg, &self.faces, &self.bases, contacts, com);
        let t0 = std::time::Instant::now();
        let (solver_status, iterations) = self.ipm.run(&self.settings);
        let solve_time_s = t0.elapsed().as_secs_f64();
        self.write_outputs(cfg.f_min);
        Ok(assemble(
            &cfg,
            &self.settings,
            &self.faces,
            &self.bases,
            contacts,
            com,
            RawSolve {
                x: &self.x_out,
                z: &self.z_out,
                solver_status,
                iterations,
                solve_time_s,
            },
        ))
    }

    /// Forces and duals in newtons, duals in qp.rs's row order (SOC₃ duals mapped to SOC₄).
    fn write_outputs(&mut self, f_min: Real) {
        let ipm = &self.ipm;
        let k = self.k;
        for (i, x) in ipm.x.iter().enumerate() {
            for d in 0..3 {
                self.x_out[3 * i + d] = x[d] * f_min;
            }
        }
        if ipm.prob.soc {
            for i in 0..k {
                self.z_out[i] = ipm.z.l[i] * f_min;
                let zc = ipm.z.c[i] * f_min;
                let v = ipm.prob.tangents[i].0 * zc.y + ipm.prob.tangents[i].1 * zc.z;
                self.z_out[k + 4 * i] = zc.x;
                for d in 0..3 {
                    self.z_out[k + 4 * i + 1 + d] = v[d];
                }
            }
        } else {
            for (o, z) in self.z_out.iter_mut().zip(&ipm.z.l) {
                *o = z * f_min;
            }
        }
    }
}

impl WrenchSolver for DenseWrenchQp {
    fn config(&self) -> &WrenchConfig {
        &self.config
    }

    fn contact_count(&self) -> usize {
        self.k
    }

    fn set_config(&mut self, config: WrenchConfig) -> Result<(), WrenchError> {
        validate_config(&config)?;
        if config.friction != self.config.friction {
            *self = Self::with_settings(self.k, config, self.settings)?;
        } else {
            self.config = config;
        }
        Ok(())
    }

    fn solve(&mut self, contacts: &[Contact], com: &Point3) -> Result<WrenchSolution, WrenchError> {
        self.solve_inner(contacts, com, None)
    }

    fn solve_with_axes(
        &mut self,
        contacts: &[Contact],
        com: &Point3,
        axes: &[Vec3],
    ) -> Result<WrenchSolution, WrenchError> {
        self.solve_inner(contacts, com, Some(axes))
    }
}

/// Eq. (5) in one call with the dense solver.
pub fn solve_wrench_dense(
    contacts: &[Contact],
    com: &Point3,
    config: &WrenchConfig,
) -> Result<WrenchSolution, WrenchError> {
    DenseWrenchQp::new(contacts.len(), *config)?.solve(contacts, com)
}
