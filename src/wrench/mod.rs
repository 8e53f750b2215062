//! The lower level of the bilevel optimisation: the wrench-closure QP J (paper Eq. 2 and 5),
//! its gradient, and the grasp-quality metrics of §4.5.
//!
//! - [`cone`]: friction models (exact circular cone, inscribed pyramids, the paper's pyramid)
//!   and the smooth tangent basis t̂(n̂).
//! - [`qp`]: J = min ‖Σ fᵢ‖² + ‖Σ (pᵢ − c) × fᵢ‖² / L², solved with clarabel, with a reusable
//!   solver.
//! - [`dense`]: the same problem with a dedicated dense interior-point method (≈3× faster).
//! - [`solver`]: [`WrenchSolver`], the one interface of both.
//! - [`gradient`]: ∇J with respect to contact points and normals by the envelope theorem, and
//!   its chain to ∇_q J.
//! - [`contact`]: contacts of fingertip spheres on an object, with how point and normal move
//!   with the tip centre.
//! - [`metrics`]: force and torque ratios, Ferrari–Canny ε (Q1).
//! - [`certificate`]: the recomputed wrench certificate (J, ratios, true cone, Q1).
//! - [`balance`]: the least friction at which any contacts on a surface balance (a necessary
//!   condition for every grasp on it).
//! - [`margin`]: the disturbance margin (weakest of ±x, ±y, ±z, per newton of normal force)
//!   and the balanced squeeze forces deepest inside the friction cones.

pub mod balance;
pub mod certificate;
pub mod cone;
pub mod contact;
pub mod dense;
pub mod gradient;
pub mod margin;
pub mod metrics;
pub mod qp;
pub mod solver;

pub use solver::WrenchSolver;

use crate::math::{Point3, Real, Vec3};

/// A point contact on the object: where the finger touches the surface and the outward unit
/// surface normal there (world frame). The finger pushes along −normal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact {
    /// Contact point on the object surface, metres.
    pub point: Point3,
    /// Outward unit surface normal.
    pub normal: Vec3,
}

/// How friction is modelled at each contact (Eq. 1 and its variants).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrictionModel {
    /// The exact Coulomb cone ‖f_t‖ ≤ μ f_n, a second-order cone. Certifies exactly.
    Circular,
    /// A pyramid with `faces` ≥ 3 faces inscribed in the circular cone (its edges on the cone,
    /// faces at μ·cos(π/faces)); with 4 faces that is |f·t̂ⱼ| ≤ (μ/√2) f_n. Conservative.
    InscribedPyramid {
        /// Number of faces (≥ 3).
        faces: usize,
    },
    /// The paper's pyramid |f·t̂ⱼ| ≤ μ f_n, j = 1, 2. It circumscribes the cone: at its corners
    /// the tangential force reaches √2·μ·f_n, so it does not certify. For reproducing the paper.
    PaperPyramid,
}

/// Parameters of the wrench QP.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WrenchConfig {
    /// Friction coefficient μ.
    pub mu: Real,
    /// Minimum normal force f_min in newtons; only scales the optimal forces.
    pub f_min: Real,
    /// Friction model.
    pub friction: FrictionModel,
    /// Characteristic length L (metres) dividing the torque term, so that one ε means the same
    /// on every object (e.g. the object's radius).
    pub torque_length: Real,
}

impl WrenchConfig {
    /// The dataset filter of the original code: μ = 0.4, f_min = 1 N, exact cone.
    pub fn dataset(torque_length: Real) -> Self {
        Self {
            mu: 0.4,
            f_min: 1.0,
            friction: FrictionModel::Circular,
            torque_length,
        }
    }

    /// Grasp refinement in the original code: μ = 0.3, f_min = 1 N, exact cone.
    pub fn refinement(torque_length: Real) -> Self {
        Self {
            mu: 0.3,
            f_min: 1.0,
            friction: FrictionModel::Circular,
            torque_length,
        }
    }
}

/// Errors of the wrench QP and its gradient: bad input is reported, never a panic.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum WrenchError {
    /// Wrench closure with point contacts needs at least 3 contacts.
    #[error("need at least 3 contacts, got {got}")]
    TooFewContacts {
        /// Contacts given.
        got: usize,
    },
    /// A reusable solver was built for a different number of contacts.
    #[error("solver built for {expected} contacts, got {got}")]
    ContactCountMismatch {
        /// Contacts the solver was built for.
        expected: usize,
        /// Contacts given.
        got: usize,
    },
    /// A contact point or the centre of mass is not finite.
    #[error("contact {index}: point is not finite")]
    NonFinitePoint {
        /// Contact index (the contact count for the centre of mass).
        index: usize,
    },
    /// A normal is zero, not finite, or not of unit length (within 1e-6).
    #[error("contact {index}: normal must be a finite unit vector, got norm {norm}")]
    BadNormal {
        /// Contact index.
        index: usize,
        /// The normal's length.
        norm: Real,
    },
    /// Two contact points coincide (closer than 1e-9 L).
    #[error("contacts {i} and {j} coincide")]
    CoincidentPoints {
        /// First contact.
        i: usize,
        /// Second contact.
        j: usize,
    },
    /// μ, f_min or L is not finite and positive, or a pyramid has fewer than 3 faces.
    #[error("bad parameter {name} = {value}")]
    BadParameter {
        /// Which parameter.
        name: &'static str,
        /// Its value.
        value: Real,
    },
    /// A reference axis is parallel to its normal or not finite.
    #[error("contact {index}: reference axis is parallel to the normal or not finite")]
    BadReferenceAxis {
        /// Contact index.
        index: usize,
    },
    /// Slices passed together have different lengths or shapes.
    #[error("dimension mismatch: {0}")]
    DimensionMismatch(String),
    /// clarabel refused the problem data or a data update.
    #[error("clarabel: {0}")]
    Solver(String),
}
