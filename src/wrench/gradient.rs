//! ∇J of Eq. (5) by the envelope theorem, and its chain to ∇_q J (paper §3.4.2).
//!
//! # Math
//! clarabel solves min ½xᵀPx s.t. Ax + s = b, s ∈ K with stationarity Px + Aᵀz = 0, z ∈ K*.
//! For a parameter θ the value J(θ) has dJ/dθ = ½ xᵀ(∂P/∂θ)x + zᵀ(∂A/∂θ)x − zᵀ ∂b/∂θ at the
//! optimum (x*, z*) (envelope theorem; valid where the optimal multipliers are unique).
//! - The contact points pᵢ and the centre of mass c enter only P (the objective):
//!   with τ = Σⱼ (pⱼ − c) × fⱼ, ∇_{pᵢ}J = (2/L²) fᵢ × τ and ∇_c J = −Σᵢ ∇_{pᵢ}J.
//! - The normals n̂ᵢ enter only A (the constraint rows), so ∇_{n̂ᵢ}J = Σ_rows zᵣ ∂(aᵣ·fᵢ)/∂n̂ᵢ.
//!   It is returned projected on the tangent plane, (I − n̂n̂ᵀ)∇, the gradient on the sphere.
//! - At a force-closure optimum J = 0, z = 0 and τ = 0: the gradient vanishes (J is flat).

use nalgebra::{DVector, Matrix3xX};

use crate::math::{Mat3, Real, Vec3};
use crate::wrench::cone::{FaceRow, TangentBasis};
use crate::wrench::WrenchError;

/// ∇_{pᵢ}J = (2/L²) fᵢ × τ for every contact, and ∇_c J = −Σᵢ ∇_{pᵢ}J.
///
/// # Math
/// - `forces`: the optimal fᵢ (N); `torque`: τ = Σ (pⱼ − c) × fⱼ (N·m);
///   `torque_length`: L (m). Units: N²/m.
pub fn grad_points(forces: &[Vec3], torque: &Vec3, torque_length: Real) -> (Vec<Vec3>, Vec3) {
    let s = 2.0 / (torque_length * torque_length);
    let g: Vec<Vec3> = forces.iter().map(|f| f.cross(torque) * s).collect();
    let gc = -g.iter().sum::<Vec3>();
    (g, gc)
}

/// ∇_{n̂}J at one contact with the exact cone (basis-free SOC₄), projected on the tangent plane.
///
/// # Math
/// Rows: n̂·f ≤ −f_min (dual `z_min`) and (μ f_n, (I − n̂n̂ᵀ) f) ∈ SOC₄ (duals `z_soc` =
/// (z₀, z_v)). ∇ = z_min f + z₀ μ f + (z_v·n̂) f + (n̂·f) z_v.
pub fn grad_normal_circular(n: &Vec3, f: &Vec3, mu: Real, z_min: Real, z_soc: &[Real; 4]) -> Vec3 {
    let zv = Vec3::new(z_soc[1], z_soc[2], z_soc[3]);
    let g = f * (z_min + z_soc[0] * mu + zv.dot(n)) + zv * n.dot(f);
    tangent(n, &g)
}

/// ∇_{n̂}J at one contact with a pyramid, projected on the tangent plane.
///
/// # Math
/// Rows: n̂·f ≤ −f_min (dual `z_min`) and (d_k(n̂) + β μ n̂)·f ≤ 0 (duals `z_faces`), with the
/// basis's reference axis held fixed. ∇ = z_min f + Σ_k z_k ((∂d_k/∂n̂)ᵀ f + β μ f).
pub fn grad_normal_pyramid(
    n: &Vec3,
    f: &Vec3,
    mu: Real,
    z_min: Real,
    z_faces: &[Real],
    faces: &[FaceRow],
    basis: &TangentBasis,
) -> Vec3 {
    let mut g = f * z_min;
    for (z, row) in z_faces.iter().zip(faces) {
        g += row.row_grad_n(f, basis, mu) * *z;
    }
    tangent(n, &g)
}

fn tangent(n: &Vec3, g: &Vec3) -> Vec3 {
    g - n * n.dot(g)
}

/// ∇_q J = Σᵢ J_tipᵢᵀ (∂pᵢ/∂tᵢᵀ ∇_{pᵢ}J + ∂n̂ᵢ/∂tᵢᵀ ∇_{n̂ᵢ}J), the chain through the tip centres.
///
/// # Math
/// - `grad_p[i]`, `grad_n[i]`: ∇_{pᵢ}J, ∇_{n̂ᵢ}J from [`crate::wrench::qp::WrenchSolution`].
/// - `dp_dc[i]` = ∂pᵢ/∂tᵢ, `dn_dc[i]` = ∂n̂ᵢ/∂tᵢ: how the contact point and normal move with the
///   tip centre tᵢ (3×3, from the contact model).
/// - `tip_jacobians[i]` = ∂tᵢ/∂q (3 × n_q, positional Jacobian of tip centre i).
///
/// All slices must have the same length and every Jacobian the same column count n_q.
pub fn chain_to_q(
    grad_p: &[Vec3],
    grad_n: &[Vec3],
    dp_dc: &[Mat3],
    dn_dc: &[Mat3],
    tip_jacobians: &[Matrix3xX<Real>],
) -> Result<DVector<Real>, WrenchError> {
    let k = grad_p.len();
    if grad_n.len() != k || dp_dc.len() != k || dn_dc.len() != k || tip_jacobians.len() != k {
        return Err(WrenchError::DimensionMismatch(format!(
            "chain_to_q: {} point gradients, {} normal gradients, {} dp/dc, {} dn/dc, {} tip Jacobians",
            k,
            grad_n.len(),
            dp_dc.len(),
            dn_dc.len(),
            tip_jacobians.len()
        )));
    }
    let nq = tip_jacobians.first().map_or(0, |j| j.ncols());
    if tip_jacobians.iter().any(|j| j.ncols() != nq) {
        return Err(WrenchError::DimensionMismatch(
            "chain_to_q: tip Jacobians differ in column count".into(),
        ));
    }
    let mut out = DVector::zeros(nq);
    for i in 0..k {
        let g_tip = dp_dc[i].transpose() * grad_p[i] + dn_dc[i].transpose() * grad_n[i];
        out += tip_jacobians[i].transpose() * g_tip;
    }
    Ok(out)
}
