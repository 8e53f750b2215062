//! J(q): Eq. (5) for the planner fingertips of a hand configuration, with ∇_q J — the
//! lower-level value and gradient that the upper level of Eq. (6) constrains.
//!
//! # Math
//! For each planner fingertip i with centre Kᵢ(q) (forward kinematics), the contact is the
//! closest object-surface point pᵢ(Kᵢ) with outward normal n̂ᵢ(Kᵢ) ([`tip_contact`]). Then
//! J(q) = J(p(q), n̂(q)) from a [`WrenchSolver`], and by the chain rule
//!
//! ```text
//!   ∇_q J = Σᵢ J_Kᵢᵀ ( ∂pᵢ/∂Kᵢᵀ ∇_{pᵢ}J + ∂n̂ᵢ/∂Kᵢᵀ ∇_{n̂ᵢ}J ),
//! ```
//!
//! with J_Kᵢ the tip-centre Jacobian in the increment directions δ of
//! [`crate::hand::config`], ∇_{pᵢ}J and ∇_{n̂ᵢ}J from the envelope theorem
//! ([`crate::wrench::gradient`]), and ∂pᵢ/∂Kᵢ, ∂n̂ᵢ/∂Kᵢ from the local geometry of the mesh
//! feature the closest point lies on ([`crate::wrench::contact`]).

use crate::hand::{HandModel, Kinematics};
use crate::math::{Iso3, Mat3, Point3, Real};
use crate::wrench::contact::{tip_contact, ContactField, TipContact};
use crate::wrench::gradient::chain_to_q;
use crate::wrench::qp::WrenchSolution;
use crate::wrench::{WrenchError, WrenchSolver};
use nalgebra::{DVector, Matrix3xX};

/// J(q) with everything it was computed from.
#[derive(Clone, Debug)]
pub struct HandWrench {
    /// The planner fingertips' contacts, in contact order (thumb, index, middle for Allegro).
    pub tips: Vec<TipContact>,
    /// The solution of Eq. (5) at those contacts.
    pub solution: WrenchSolution,
    /// ∇_q J in the increment directions δ = (δp, δω, δθ), length 6 + n.
    pub grad_q: DVector<Real>,
}

/// Evaluates J(q) and ∇_q J for the configuration whose kinematics is `kin`, on an object
/// with field `field` (body frame) at `body_to_world`, with centre of mass `com_world`.
/// `qp` (either solver) must be built for as many contacts as the hand has planner fingers.
///
/// # Example
/// The Allegro hand at rest 20 cm above the built-in soup can: its tips touch nothing, so no
/// forces balance (J > 0), and ∇_q J has one entry per increment direction.
/// ```
/// use dexgrasp::geometry::object::Object;
/// use dexgrasp::hand::{HandConfig, HandModel, Kinematics};
/// use dexgrasp::math::Iso3;
/// use dexgrasp::optimisation::hand_j::hand_wrench;
/// use dexgrasp::wrench::dense::DenseWrenchQp;
/// use dexgrasp::wrench::WrenchConfig;
///
/// let model = HandModel::allegro_right();
/// let can = Object::from_catalogue("005_tomato_soup_can", None)?;
/// let q = HandConfig::neutral(&model, Iso3::translation(0.0, 0.0, 0.2));
/// let kin = Kinematics::new(&model, &q);
/// let mut qp = DenseWrenchQp::new(3, WrenchConfig::refinement(0.05))?;
/// let body_to_world = Iso3::identity();
/// let com = body_to_world * can.com;
/// let w = hand_wrench(&mut qp, &model, &kin, &can.sdf, &body_to_world, &com)?;
/// assert_eq!(w.tips.len(), 3);
/// assert!(w.solution.j > 0.1 && !w.solution.is_closure());
/// assert_eq!(w.grad_q.len(), model.dof());
/// assert!(w.grad_q.iter().all(|g| g.is_finite()));
/// # Ok::<(), dexgrasp::Error>(())
/// ```
pub fn hand_wrench<S: WrenchSolver + ?Sized, F: ContactField + ?Sized>(
    qp: &mut S,
    model: &HandModel,
    kin: &Kinematics,
    field: &F,
    body_to_world: &Iso3,
    com_world: &Point3,
) -> Result<HandWrench, WrenchError> {
    let mut tips = Vec::with_capacity(model.planner_fingers.len());
    let mut jacobians: Vec<Matrix3xX<Real>> = Vec::with_capacity(model.planner_fingers.len());
    for &t in &model.planner_fingers {
        let center = kin.fingertip_center(model, t);
        tips.push(tip_contact(field, body_to_world, &center));
        jacobians.push(kin.point_jacobian(model, model.fingertips[t].link, &center));
    }
    let contacts: Vec<_> = tips.iter().map(|t| t.contact).collect();
    let solution = qp.solve(&contacts, com_world)?;
    let dp: Vec<Mat3> = tips.iter().map(|t| t.dpoint_dtip).collect();
    let dn: Vec<Mat3> = tips.iter().map(|t| t.dnormal_dtip).collect();
    let grad_q = chain_to_q(
        &solution.grad_points,
        &solution.grad_normals,
        &dp,
        &dn,
        &jacobians,
    )?;
    Ok(HandWrench {
        tips,
        solution,
        grad_q,
    })
}
