//! The wrench part of a grasp certificate: everything about the contact forces that must hold
//! for a grasp to be called feasible, recomputed from the contacts alone.
//!
//! A fresh QP (Eq. 5, with the configured friction model) gives J and the optimal forces; the
//! forces are then checked against the *true* circular friction cone and the minimum normal
//! force, and the paper's §4.5 metrics are computed from them: force ratio, torque ratio and,
//! independently of the QP, Ferrari–Canny ε (Q1). J mixes N² and (N·m/L)², and a small J can
//! still hide a sizeable relative imbalance, so the ratios are certified as well.

use crate::math::{Point3, Real};
use crate::wrench::cone::certify_friction;
use crate::wrench::metrics::{ferrari_canny, force_ratio, torque_ratio};
use crate::wrench::qp::{solve_wrench, WrenchSolution, WrenchStatus};
use crate::wrench::{Contact, FrictionModel, WrenchConfig};

/// Thresholds of [`certify_wrench`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WrenchTolerances {
    /// ε: the largest J accepted, in N² (forces scaled by f_min, torques divided by L).
    pub max_j: Real,
    /// Largest force ratio ‖Σf‖ / mean‖f‖ accepted (fraction).
    pub max_force_ratio: Real,
    /// Largest torque ratio ‖Σ(p−c)×f‖ / mean‖(p−c)×f‖ accepted (fraction).
    pub max_torque_ratio: Real,
    /// Slack of the friction-cone and minimum-force checks, newtons.
    pub force_tol: Real,
}

impl Default for WrenchTolerances {
    /// ε = 1e-7 N², both ratios ≤ 1 %, 1e-6 N slack.
    fn default() -> Self {
        Self {
            max_j: 1e-7,
            max_force_ratio: 0.01,
            max_torque_ratio: 0.01,
            force_tol: 1e-6,
        }
    }
}

/// A recomputed wrench certificate and the §4.5 metrics that every output carries.
#[derive(Clone, Debug)]
pub struct WrenchCertificate {
    /// The fresh QP solution the checks were made on.
    pub solution: WrenchSolution,
    /// ‖Σf‖ / mean‖f‖ of the optimal forces (fraction).
    pub force_ratio: Real,
    /// ‖Σ(p−c)×f‖ / mean‖(p−c)×f‖ of the optimal forces (fraction).
    pub torque_ratio: Real,
    /// Ferrari–Canny ε with unit normal forces, an 8-edge pyramid and torques divided by L.
    pub q1: Real,
    /// Every constraint that failed, in words; empty when certified.
    pub failures: Vec<String>,
}

impl WrenchCertificate {
    /// True when no check failed.
    pub fn certified(&self) -> bool {
        self.failures.is_empty()
    }
}

/// Recomputes the wrench certificate of `contacts` about `com` from scratch.
///
/// Fails (with the reason) when the QP does not solve, J > ε, a ratio exceeds its bound, a
/// force leaves the true circular cone or pushes less than f_min, or the friction model is the
/// paper's circumscribed pyramid (which cannot certify). Bad input is an error.
pub fn certify_wrench(
    contacts: &[Contact],
    com: &Point3,
    config: &WrenchConfig,
    tol: &WrenchTolerances,
) -> crate::Result<WrenchCertificate> {
    let solution = solve_wrench(contacts, com, config)?;
    let q1 = ferrari_canny(contacts, config.mu, com, config.torque_length)?.epsilon;
    let fr = force_ratio(&solution.forces);
    let tr = torque_ratio(contacts, &solution.forces, com);
    let mut failures = Vec::new();
    if let WrenchStatus::SolverFailed(s) = solution.status {
        failures.push(format!("wrench QP did not solve ({s:?})"));
    }
    if !within(solution.j, tol.max_j) {
        failures.push(format!(
            "J = {:.3e} N² > ε = {:.1e} N²",
            solution.j, tol.max_j
        ));
    }
    if !within(fr, tol.max_force_ratio) {
        failures.push(format!(
            "force ratio {:.2}% > {:.2}%",
            100.0 * fr,
            100.0 * tol.max_force_ratio
        ));
    }
    if !within(tr, tol.max_torque_ratio) {
        failures.push(format!(
            "torque ratio {:.2}% > {:.2}%",
            100.0 * tr,
            100.0 * tol.max_torque_ratio
        ));
    }
    if config.friction == FrictionModel::PaperPyramid {
        failures
            .push("the paper's friction pyramid circumscribes the cone and cannot certify".into());
    }
    if !certify_friction(&solution.forces, contacts, config.mu, tol.force_tol) {
        failures.push(format!(
            "a force leaves the friction cone μ = {}",
            config.mu
        ));
    }
    if let Some((i, f)) = solution
        .forces
        .iter()
        .zip(contacts)
        .map(|(f, c)| -f.dot(&c.normal))
        .enumerate()
        .find(|(_, f_n)| !within(config.f_min - tol.force_tol, *f_n))
    {
        failures.push(format!(
            "contact {i} pushes {f:.3} N < f_min = {} N",
            config.f_min
        ));
    }
    Ok(WrenchCertificate {
        solution,
        force_ratio: fr,
        torque_ratio: tr,
        q1,
        failures,
    })
}

/// `x ≤ max`, false for NaN: a metric that cannot be computed does not pass.
fn within(x: Real, max: Real) -> bool {
    x <= max
}
