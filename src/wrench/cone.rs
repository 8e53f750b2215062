//! Friction models of Eq. (1) and their variants: the smooth tangent basis t̂(n̂), the linear
//! rows of the pyramids, the basis-free second-order cone, and the exact-cone certificate.
//!
//! # Math
//! A contact with outward unit normal n̂ receives the finger force f (newtons). Its normal part
//! is f_n = −f·n̂ ≥ 0 and its tangential part f_t = (I − n̂n̂ᵀ) f. Coulomb friction with
//! coefficient μ is the circular cone ‖f_t‖ ≤ μ f_n.
//!
//! - [`FrictionModel::Circular`] is written as the 4-D second-order cone
//!   (μ f_n, (I − n̂n̂ᵀ) f) ∈ SOC₄. It needs no tangent basis, so it and its derivative in n̂
//!   are smooth for every n̂; a 3-D cone (μ f_n, f·t̂₁, f·t̂₂) would inherit the basis's
//!   singularity and its arbitrary orientation. SOC₄ costs one more slack row per contact.
//! - A pyramid with face directions d_k(n̂) = cos θ_k t̂₁ + sin θ_k t̂₂ is the set of rows
//!   d_k·f ≤ β μ f_n, i.e. (d_k + β μ n̂)·f ≤ 0, where β = cos(π/F), θ_k = 2πk/F for the
//!   inscribed F-face pyramid, and β = 1, θ_k = kπ/2 for the paper's pyramid.

use crate::math::{is_finite3, skew, Mat3, Real, Vec3};
use crate::wrench::{Contact, FrictionModel};

/// The smooth tangent basis at a contact: t̂₁ = (a × n̂)/‖a × n̂‖, t̂₂ = n̂ × t̂₁, for a reference
/// axis a fixed once per contact.
///
/// # Math
/// The basis is smooth (C^∞) in n̂ wherever a × n̂ ≠ 0; [`TangentBasis::new`] picks a as the
/// coordinate axis least aligned with n̂ (|a·n̂| ≤ 1/√3), so ‖a × n̂‖ ≥ √(2/3) for a unit n̂.
/// Keep a fixed while differentiating or iterating ([`TangentBasis::with_axis`]): the choice
/// switches on the planes |n_x| = |n_y| etc., where a pyramid's orientation jumps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TangentBasis {
    /// The reference axis a (unit).
    pub axis: Vec3,
    /// t̂₁ = normalize(a × n̂).
    pub t1: Vec3,
    /// t̂₂ = n̂ × t̂₁.
    pub t2: Vec3,
    /// `∂t̂₁/∂n̂ = (I − t̂₁t̂₁ᵀ)[a]× / ‖a × n̂‖`.
    pub dt1_dn: Mat3,
    /// ∂t̂₂/∂n̂ = −[t̂₁]× + [n̂]× ∂t̂₁/∂n̂.
    pub dt2_dn: Mat3,
}

/// The reference axis of a tangent basis: the coordinate axis least aligned with `n`.
pub use crate::math::least_aligned_axis as reference_axis;

impl TangentBasis {
    /// The basis at normal `n` with the axis from [`reference_axis`].
    pub fn new(n: &Vec3) -> Option<Self> {
        Self::with_axis(n, &reference_axis(n))
    }

    /// The basis at normal `n` with reference axis `axis`; `None` when a × n̂ (nearly)
    /// vanishes or an input is not finite.
    pub fn with_axis(n: &Vec3, axis: &Vec3) -> Option<Self> {
        if !is_finite3(n) || !is_finite3(axis) {
            return None;
        }
        let u = axis.cross(n);
        let len = u.norm();
        if len <= 1e-6 * axis.norm() * n.norm() || len == 0.0 {
            return None;
        }
        let t1 = u / len;
        let t2 = n.cross(&t1);
        let dt1_dn = (Mat3::identity() - t1 * t1.transpose()) * skew(axis) / len;
        let dt2_dn = -skew(&t1) + skew(n) * dt1_dn;
        Some(Self {
            axis: *axis,
            t1,
            t2,
            dt1_dn,
            dt2_dn,
        })
    }
}

/// One linear friction row (d_k + β μ n̂)·f ≤ 0 as the pair (cos θ_k, sin θ_k) and β.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaceRow {
    /// cos θ_k: weight of t̂₁ in d_k.
    pub c: Real,
    /// sin θ_k: weight of t̂₂ in d_k.
    pub s: Real,
    /// β: the face's distance from the axis relative to μ f_n.
    pub beta: Real,
}

impl FaceRow {
    /// The row vector d_k + β μ n̂ (the row of A; the constraint is row·f ≤ 0).
    pub fn row(&self, n: &Vec3, basis: &TangentBasis, mu: Real) -> Vec3 {
        basis.t1 * self.c + basis.t2 * self.s + n * (self.beta * mu)
    }

    /// ∂(row·f)/∂n̂ = (∂d_k/∂n̂)ᵀ f + β μ f.
    pub fn row_grad_n(&self, f: &Vec3, basis: &TangentBasis, mu: Real) -> Vec3 {
        (basis.dt1_dn * self.c + basis.dt2_dn * self.s).transpose() * f + f * (self.beta * mu)
    }
}

impl FrictionModel {
    /// The linear rows of a pyramid model; empty for [`FrictionModel::Circular`].
    pub fn face_rows(&self) -> Vec<FaceRow> {
        match *self {
            FrictionModel::Circular => Vec::new(),
            FrictionModel::InscribedPyramid { faces } => {
                let beta = (std::f64::consts::PI / faces as Real).cos();
                (0..faces)
                    .map(|k| {
                        let th = 2.0 * std::f64::consts::PI * k as Real / faces as Real;
                        FaceRow {
                            c: th.cos(),
                            s: th.sin(),
                            beta,
                        }
                    })
                    .collect()
            }
            FrictionModel::PaperPyramid => [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)]
                .iter()
                .map(|&(c, s)| FaceRow { c, s, beta: 1.0 })
                .collect(),
        }
    }

    /// Whether `f` satisfies this model's friction constraint at `contact` with slack `tol`
    /// (newtons): the SOC for `Circular`, every row for a pyramid (basis from [`TangentBasis::new`]).
    pub fn contains(&self, f: &Vec3, contact: &Contact, mu: Real, tol: Real) -> bool {
        let n = contact.normal;
        let fn_ = -f.dot(&n);
        match self {
            FrictionModel::Circular => friction_margin(f, &n, mu) >= -tol,
            _ => {
                let Some(basis) = TangentBasis::new(&n) else {
                    return false;
                };
                fn_ >= -tol
                    && self
                        .face_rows()
                        .iter()
                        .all(|r| r.row(&n, &basis, mu).dot(f) <= tol)
            }
        }
    }
}

/// The exact-cone margin μ f_n − ‖f_t‖ in newtons (negative outside the cone).
pub fn friction_margin(f: &Vec3, n: &Vec3, mu: Real) -> Real {
    let fn_ = -f.dot(n);
    let ft = f + n * fn_;
    mu * fn_ - ft.norm()
}

/// Certifies forces against the TRUE circular cone: true when every fᵢ has f_n > 0 and
/// ‖f_t‖ ≤ μ f_n + `tol` (newtons). The paper's pyramid corners (‖f_t‖ = √2 μ f_n) fail this.
///
/// Returns false for mismatched lengths or non-finite forces.
pub fn certify_friction(forces: &[Vec3], contacts: &[Contact], mu: Real, tol: Real) -> bool {
    forces.len() == contacts.len()
        && forces.iter().zip(contacts).all(|(f, c)| {
            is_finite3(f) && -f.dot(&c.normal) > 0.0 && friction_margin(f, &c.normal, mu) >= -tol
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn basis_is_orthonormal_and_derivative_matches_differences() {
        let n = Vec3::new(0.3, -0.5, 0.8).normalize();
        let b = TangentBasis::new(&n).unwrap();
        assert!(b.t1.dot(&n).abs() < 1e-14 && b.t2.dot(&n).abs() < 1e-14);
        assert!(b.t1.dot(&b.t2).abs() < 1e-14);
        assert!((b.t1.norm() - 1.0).abs() < 1e-14 && (b.t2.norm() - 1.0).abs() < 1e-14);
        let h = 1e-6;
        for k in 0..3 {
            let mut e = Vec3::zeros();
            e[k] = h;
            let bp = TangentBasis::with_axis(&(n + e), &b.axis).unwrap();
            let bm = TangentBasis::with_axis(&(n - e), &b.axis).unwrap();
            let d1 = (bp.t1 - bm.t1) / (2.0 * h);
            let d2 = (bp.t2 - bm.t2) / (2.0 * h);
            assert!((d1 - b.dt1_dn.column(k)).norm() < 1e-8);
            assert!((d2 - b.dt2_dn.column(k)).norm() < 1e-8);
        }
    }

    #[test]
    fn inscribed_faces_touch_the_cone_at_their_edges() {
        let rows = FrictionModel::InscribedPyramid { faces: 4 }.face_rows();
        assert_eq!(rows.len(), 4);
        assert!((rows[0].beta - 0.5f64.sqrt()).abs() < 1e-15);
        let c = Contact {
            point: Default::default(),
            normal: Vec3::z(),
        };
        let b = TangentBasis::new(&c.normal).unwrap();
        let mu = 0.5;
        let edge = (b.t1 + b.t2) * (mu / 2f64.sqrt()) - c.normal;
        assert!(friction_margin(&edge, &c.normal, mu).abs() < 1e-14);
        assert!(FrictionModel::InscribedPyramid { faces: 4 }.contains(&edge, &c, mu, 1e-12));
        let corner = (b.t1 + b.t2) * mu - c.normal;
        assert!(FrictionModel::PaperPyramid.contains(&corner, &c, mu, 1e-12));
        assert!(!FrictionModel::Circular.contains(&corner, &c, mu, 1e-6));
    }
}
