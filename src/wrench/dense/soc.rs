//! The Jordan algebra of the three-dimensional second-order cone SOC₃ used by the dense
//! solver: determinant, product, division, Nesterov–Todd scaling and the step to the boundary.

use crate::math::{Mat3, Real, Vec3};

/// det x = x₀² − ‖x₁‖² on SOC₃, as (x₀ − ‖x₁‖)(x₀ + ‖x₁‖).
fn soc_det(x: &Vec3) -> Real {
    let r = x.yz().norm();
    (x.x - r) * (x.x + r)
}

/// The Jordan product x ∘ y = (xᵀy, x₀y₁ + y₀x₁).
pub(super) fn soc_prod(x: &Vec3, y: &Vec3) -> Vec3 {
    Vec3::new(x.dot(y), x.x * y.y + y.x * x.y, x.x * y.z + y.x * x.z)
}

/// u with x ∘ u = d: u₀ = (x₀d₀ − x₁·d₁)/det x, u₁ = (d₁ − u₀x₁)/x₀.
pub(super) fn soc_div(x: &Vec3, d: &Vec3) -> Vec3 {
    let u0 = (x.x * d.x - x.y * d.y - x.z * d.z) / soc_det(x);
    Vec3::new(u0, (d.y - u0 * x.y) / x.x, (d.z - u0 * x.z) / x.x)
}

/// The NT scaling (W, W⁻¹) of the module docs at s, z ∈ int SOC₃; `None` otherwise.
pub(super) fn soc_nt(s: &Vec3, z: &Vec3) -> Option<(Mat3, Mat3)> {
    let (ds, dz) = (soc_det(s), soc_det(z));
    if !(ds > 0.0 && dz > 0.0 && s.x > 0.0 && z.x > 0.0) {
        return None;
    }
    let (a, b) = (ds.sqrt(), dz.sqrt());
    let beta = (a / b).sqrt();
    let (sb, zb) = (s / a, z / b);
    let c = (2.0 * (1.0 + sb.dot(&zb))).sqrt();
    let w = Vec3::new(sb.x + zb.x, sb.y - zb.y, sb.z - zb.z) / c;
    let v = Vec3::new(w.x + 1.0, w.y, w.z) / (2.0 * (w.x + 1.0)).sqrt();
    let jd = Mat3::from_diagonal(&Vec3::new(1.0, -1.0, -1.0));
    let jv = Vec3::new(v.x, -v.y, -v.z);
    let wm = (v * v.transpose() * 2.0 - jd) * beta;
    let wi = (jv * jv.transpose() * 2.0 - jd) / beta;
    Some((wm, wi))
}

/// The largest α with x + αd ∈ SOC₃ for x in its interior (∞ when unbounded): the first
/// positive root of det(x + αd) = aα² + bα + c.
pub(super) fn soc_step(x: &Vec3, d: &Vec3) -> Real {
    let a = d.x * d.x - d.y * d.y - d.z * d.z;
    let b = 2.0 * (x.x * d.x - x.y * d.y - x.z * d.z);
    let c = soc_det(x).max(0.0);
    let disc = b * b - 4.0 * a * c;
    if (a > 0.0 && b > 0.0) || disc < 0.0 {
        return Real::INFINITY;
    }
    if c == 0.0 {
        return if a >= 0.0 && b >= 0.0 {
            Real::INFINITY
        } else {
            0.0
        };
    }
    if a == 0.0 {
        return if b < 0.0 { -c / b } else { Real::INFINITY };
    }
    let t = if b >= 0.0 {
        -b - disc.sqrt()
    } else {
        -b + disc.sqrt()
    };
    let pos = |r: Real| if r > 0.0 { r } else { Real::INFINITY };
    pos(2.0 * c / t).min(pos(t / (2.0 * a)))
}
