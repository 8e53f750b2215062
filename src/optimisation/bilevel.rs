//! Step 3 of §3.4: the upper level of the bilevel problem, Eq. (6),
//!
//! ```text
//!   find q  s.t.  J(q) = 0,  Kᵢ(q) ∈ ∂O,  L(q) ∩ {O ∪ E} = ∅,
//! ```
//!
//! with J(q) the optimal value of the lower-level QP of Eq. (5) (N²), Kᵢ(q) ∈ ∂O as the
//! tip-centre band, the collision constraint as clearances ≥ m, and the joint limits.
//!
//! # Math
//! J ≥ 0 is a squared quantity, so it enters the stacked residuals as r_J = w_J·√J with
//! ∂r_J/∂δ = w_J ∇_q J / (2√J) (∇_q J from [`hand_wrench`], the envelope theorem through the
//! contact geometry). Near a closure boundary J grows like the squared distance, so √J is
//! close to linear and Gauss–Newton converges fast. The band and clearance hinges are those
//! of IK; a weak anchor w_a (Kᵢ(q) − tᵢ) to the IK targets keeps the grasp in its family
//! (`bilevel_anchor_weight`, 0 to drop it). The stopping test is J ≤ `j_target` with all
//! constraints holding; J = 0 exactly is not required because ε certifies.

use super::constraints::{push_constraints, solver_collider, tips, Rows};
use super::hand_j::hand_wrench;
use super::solver::{free_directions, FeasibilitySolver, ResidualProblem, Residuals, SolveStats};
use super::{OptimisationError, RefineConfig};
use crate::grasp::Scene;
use crate::hand::collision::HandCollider;
use crate::hand::{HandConfig, Kinematics};
use crate::math::{Point3, Real};
use crate::wrench::contact::PatchField;
use crate::wrench::dense::DenseWrenchQp;
use crate::wrench::WrenchConfig;

/// The bilevel step's answer.
#[derive(Clone, Debug)]
pub struct BilevelOutcome {
    /// q*.
    pub config: HandConfig,
    /// J(q*) from the solver's last evaluation, N².
    pub j: Real,
    /// The band and clearance constraints hold at q* (solver's view; certify separately).
    pub constraints_hold: bool,
    /// What the solve did.
    pub stats: SolveStats,
}

struct BilevelProblem<'s, 'a> {
    scene: &'s Scene<'a>,
    config: &'s RefineConfig,
    anchors: &'s [Point3],
    collider: HandCollider,
    qp: DenseWrenchQp,
}

impl ResidualProblem for BilevelProblem<'_, '_> {
    fn evaluate(&mut self, q: &HandConfig) -> Result<Residuals, OptimisationError> {
        let scene = self.scene;
        let model = scene.model;
        let kin = Kinematics::new(model, q);
        let hw = hand_wrench(
            &mut self.qp,
            model,
            &kin,
            &PatchField(&scene.object.sdf),
            &scene.body_to_world,
            &scene.com_world,
        )?;
        let j = hw.solution.j.max(0.0);
        let mut rows = Rows::default();
        let root = j.sqrt();
        let wj = self.config.j_weight;
        let grad = if root > 1e-12 {
            hw.grad_q * (wj / (2.0 * root))
        } else {
            hw.grad_q * 0.0
        };
        rows.push(wj * root, grad);
        let (tcs, jacs) = tips(scene, &kin);
        if self.config.bilevel_anchor_weight > 0.0 {
            for ((tc, jac), t) in tcs.iter().zip(&jacs).zip(self.anchors) {
                rows.push_point(self.config.bilevel_anchor_weight, &tc.tip_center, t, jac);
            }
        }
        let ok = push_constraints(
            scene,
            &self.collider,
            self.config,
            &kin,
            &tcs,
            &jacs,
            true,
            &mut rows,
            None,
        )
        .hold();
        Ok(rows.into_residuals(
            model.dof(),
            ok && j.is_finite() && j <= self.config.j_target,
        ))
    }
}

/// Eq. (6) from `start` (q′), with the tip anchors `anchors` (the IK targets).
pub fn solve_bilevel(
    scene: &Scene,
    start: &HandConfig,
    anchors: &[Point3],
    config: &RefineConfig,
) -> Result<BilevelOutcome, OptimisationError> {
    config.validate()?;
    let model = scene.model;
    let k = model.planner_fingers.len();
    if anchors.len() != k {
        return Err(OptimisationError::ContactCount {
            expected: k,
            got: anchors.len(),
        });
    }
    if let Some(index) = anchors
        .iter()
        .position(|p| !p.coords.iter().all(|x| x.is_finite()))
    {
        return Err(OptimisationError::NonFinitePlacement { index });
    }
    let qp = DenseWrenchQp::new(
        k,
        WrenchConfig {
            mu: config.certificate.friction,
            ..WrenchConfig::refinement(scene.object_radius)
        },
    )?;
    let mut problem = BilevelProblem {
        scene,
        config,
        anchors,
        collider: solver_collider(scene, config),
        qp,
    };
    let free = free_directions(model);
    let (q, stats) = config.solver.solve(model, &mut problem, start, &free)?;
    let kin = Kinematics::new(model, &q);
    let hw = hand_wrench(
        &mut problem.qp,
        model,
        &kin,
        &PatchField(&scene.object.sdf),
        &scene.body_to_world,
        &scene.com_world,
    )?;
    let (tcs, jacs) = tips(scene, &kin);
    let constraints_hold = push_constraints(
        scene,
        &problem.collider,
        config,
        &kin,
        &tcs,
        &jacs,
        true,
        &mut Rows::default(),
        None,
    )
    .hold();
    Ok(BilevelOutcome {
        config: q,
        j: hw.solution.j,
        constraints_hold,
        stats,
    })
}
