//! Grasp-quality metrics of the paper's §4.5: the force and torque ratios of a set of contact
//! forces, and the Ferrari–Canny ε (Q1) of a contact set.
//!
//! # Math
//!
//! **Ratios** (§4.5, as fractions, not percent). For forces `fᵢ` at contact points `pᵢ` and
//! centre of mass `c`, with torques `τᵢ = (pᵢ − c) × fᵢ`:
//!
//! ```text
//!   force ratio  = ‖Σ fᵢ‖ / ((1/n) Σ ‖fᵢ‖)
//!   torque ratio = ‖Σ τᵢ‖ / ((1/n) Σ ‖τᵢ‖)
//! ```
//!
//! **Ferrari–Canny ε** (Q1; Ferrari & Canny 1992, the robustness margin of §4.5). Each contact
//! `(p, n̂)` contributes eight primitive wrenches, the edges of an 8-edge friction pyramid
//! inscribed in the Coulomb cone, with **unit normal force**:
//!
//! ```text
//!   fₖ = −n̂ + μ (cos θₖ t̂₁ + sin θₖ t̂₂),   θₖ = 2πk/8,  k = 0..8
//!   wₖ = ( fₖ , (p − c) × fₖ / L ) ∈ R⁶
//! ```
//!
//! with `(t̂₁, t̂₂)` an orthonormal basis of the tangent plane and `L` a characteristic length
//! (the object's radius), so force and torque are in the same units. Q1 is the radius of the
//! largest origin-centred ball inside `W = conv{wₖ}`, i.e. `min over facets of W` of the
//! facet's distance to the origin, and 0 when the origin is not strictly inside `W` (no force
//! closure).
//!
//! # Method
//!
//! Exact facet enumeration through the polar polytope, with no LP or QP solver, so that Q1
//! cross-checks the clarabel QP independently. For `W` with the origin in its interior, the
//! polar `W° = {y : wₖ · y ≤ 1 ∀k}` is a bounded polytope whose vertices `y` are the facets
//! `{x : y · x = 1}` of `W`, at distance `1/‖y‖` from the origin. So
//!
//! ```text
//!   Q1 = 1 / max over vertices y of W° of ‖y‖,
//! ```
//!
//! and `W°` is unbounded exactly when the origin is not interior to `W`. The vertices are
//! enumerated by the double-description method (Motzkin et al. 1953; Fukuda & Prodon 1996) on
//! the homogenised cone `{(y, t) : t − wₖ · y ≥ 0, t ≥ 0}` with the combinatorial adjacency
//! test, which is exact under degeneracy (the eight wrenches of one contact are coplanar).
//! Its extreme rays with `t > 0` are the vertices; a ray with `t = 0` is a recession direction
//! (Q1 = 0). Distances below [`Q1_ZERO`] are reported as 0.
//!
//! The tangent basis is [`tangent_basis`], any orthonormal basis of the plane ⟂ n̂: with eight
//! edges the pyramid is within `1 − cos(π/8) ≈ 7.6 %` of the cone in every direction, so the
//! choice barely matters. [`ferrari_canny_wrenches`] takes wrenches built with any basis.

use super::Contact;
use crate::math::{is_finite3, Point3, Real, Vec3};
use nalgebra::{DMatrix, DVector, Vector6};
use std::f64::consts::TAU;

/// Number of edges of the friction pyramid used for Q1.
pub const PYRAMID_EDGES: usize = 8;

/// Facet distances (wrench units) at or below this are reported as Q1 = 0: the origin lies on
/// the hull's boundary up to rounding.
pub const Q1_ZERO: Real = 1e-10;

/// Zero tolerance of one constraint value, for unit rows and unit rays.
const DD_EPS: Real = 1e-10;

/// Why Q1 could not be computed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MetricError {
    /// A contact point or normal is NaN or infinite.
    #[error("contact {index}: point or normal is not finite")]
    NonFiniteContact {
        /// The contact.
        index: usize,
    },
    /// A contact normal has (near) zero length.
    #[error("contact {index}: normal has zero length")]
    ZeroNormal {
        /// The contact.
        index: usize,
    },
    /// μ is negative or not finite.
    #[error("friction coefficient {mu} must be finite and ≥ 0")]
    BadFriction {
        /// The value given.
        mu: Real,
    },
    /// L is not positive and finite.
    #[error("characteristic length {length} must be finite and > 0")]
    BadLength {
        /// The value given.
        length: Real,
    },
    /// The centre of mass is NaN or infinite.
    #[error("centre of mass is not finite")]
    NonFiniteCom,
    /// A wrench has a NaN or infinite component.
    #[error("wrench {index} is not finite")]
    NonFiniteWrench {
        /// The wrench.
        index: usize,
    },
}

/// The Ferrari–Canny ε of a wrench set and the facet that attains it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FerrariCanny {
    /// Q1 ≥ 0: the radius of the largest origin-centred ball in the hull; 0 without force
    /// closure.
    pub epsilon: Real,
    /// Unit outward normal of the closest facet (the weakest wrench direction), when Q1 > 0.
    pub weakest_direction: Option<Vector6<Real>>,
}

impl FerrariCanny {
    const NONE: Self = Self {
        epsilon: 0.0,
        weakest_direction: None,
    };

    /// True when the wrench set is in force closure (Q1 > 0).
    pub fn is_force_closure(&self) -> bool {
        self.epsilon > 0.0
    }
}

/// The force ratio ‖Σ fᵢ‖ / mean ‖fᵢ‖ (§4.5), a fraction.
///
/// NaN when there is no force (an empty slice or every force zero): the imbalance of no force
/// is undefined, and NaN fails every `ratio ≤ threshold` certificate. Non-finite forces give
/// NaN or ∞. Never panics.
pub fn force_ratio(forces: &[Vec3]) -> Real {
    if forces.is_empty() {
        return Real::NAN;
    }
    let sum: Vec3 = forces.iter().sum();
    let mean = forces.iter().map(|f| f.norm()).sum::<Real>() / forces.len() as Real;
    if mean == 0.0 {
        return Real::NAN;
    }
    sum.norm() / mean
}

/// The torque ratio ‖Σ (pᵢ − c) × fᵢ‖ / mean ‖(pᵢ − c) × fᵢ‖ (§4.5), a fraction, with `pᵢ`
/// the contact points and `c` the centre of mass.
///
/// # Math
/// When every force passes through `c` (the torques vanish, as for normal forces on a sphere)
/// both sums are rounding noise. The denominator is therefore floored at
/// `10⁻⁹ · mean ‖fᵢ‖ · mean ‖pᵢ − c‖`, far above rounding and far below any real torque, so
/// such grasps read ≈ 0 rather than noise/noise.
///
/// NaN when the ratio is 0/0 at the input's scale (no force, or every point at `c`), when
/// the slices are empty, or when their lengths differ; NaN fails every certificate. Never
/// panics.
pub fn torque_ratio(contacts: &[Contact], forces: &[Vec3], com: &Point3) -> Real {
    if contacts.is_empty() || contacts.len() != forces.len() {
        return Real::NAN;
    }
    let n = contacts.len() as Real;
    let mut sum = Vec3::zeros();
    let (mut mean_tau, mut mean_f, mut mean_arm) = (0.0, 0.0, 0.0);
    for (c, f) in contacts.iter().zip(forces) {
        let arm = c.point - com;
        let tau = arm.cross(f);
        sum += tau;
        mean_tau += tau.norm() / n;
        mean_f += f.norm() / n;
        mean_arm += arm.norm() / n;
    }
    let floor = 1e-9 * mean_f * mean_arm;
    let den = mean_tau.max(floor);
    if den == 0.0 {
        return Real::NAN;
    }
    sum.norm() / den
}

/// An orthonormal tangent basis `(t̂₁, t̂₂)` of the plane ⟂ `n` (unit `n`), right-handed:
/// `t̂₁ × t̂₂ = n̂`. `t̂₁ = n × a / ‖n × a‖` with `a` the coordinate axis least aligned with
/// `n`; not smooth in `n` (it need not be for Q1).
pub fn tangent_basis(n: &Vec3) -> (Vec3, Vec3) {
    let t1 = n.cross(&crate::math::least_aligned_axis(n)).normalize();
    (t1, n.cross(&t1))
}

/// The eight primitive wrenches of one contact (module docs): unit normal force, edges at
/// `θₖ = 2πk/8` from `t1` towards `n̂ × t1`, torque arm `(p − c)/L`.
///
/// `normal` is normalised here; `t1` is projected onto the tangent plane and normalised.
/// Inputs are not checked: use [`ferrari_canny`] for validated input.
pub fn primitive_wrenches(
    contact: &Contact,
    t1: &Vec3,
    mu: Real,
    com: &Point3,
    torque_length: Real,
) -> [Vector6<Real>; PYRAMID_EDGES] {
    let n = contact.normal.normalize();
    let t1 = (t1 - n * n.dot(t1)).normalize();
    let t2 = n.cross(&t1);
    let arm = (contact.point - com) / torque_length;
    std::array::from_fn(|k| {
        let th = TAU * k as Real / PYRAMID_EDGES as Real;
        let f = -n + mu * (th.cos() * t1 + th.sin() * t2);
        let tau = arm.cross(&f);
        Vector6::new(f.x, f.y, f.z, tau.x, tau.y, tau.z)
    })
}

/// Ferrari–Canny ε of a contact set (module docs): unit normal forces, the 8-edge pyramid with
/// [`tangent_basis`], torques about `com` divided by `torque_length`.
///
/// Fewer than two contacts cannot be in force closure and give Q1 = 0.
///
/// # Errors
/// Non-finite contacts or centre of mass, zero normals, μ < 0, or L ≤ 0.
pub fn ferrari_canny(
    contacts: &[Contact],
    mu: Real,
    com: &Point3,
    torque_length: Real,
) -> Result<FerrariCanny, MetricError> {
    if !(mu.is_finite() && mu >= 0.0) {
        return Err(MetricError::BadFriction { mu });
    }
    if !(torque_length.is_finite() && torque_length > 0.0) {
        return Err(MetricError::BadLength {
            length: torque_length,
        });
    }
    if !is_finite3(&com.coords) {
        return Err(MetricError::NonFiniteCom);
    }
    let mut wrenches = Vec::with_capacity(PYRAMID_EDGES * contacts.len());
    for (index, c) in contacts.iter().enumerate() {
        if !is_finite3(&c.point.coords) || !is_finite3(&c.normal) {
            return Err(MetricError::NonFiniteContact { index });
        }
        let len = c.normal.norm();
        if len <= 1e-12 {
            return Err(MetricError::ZeroNormal { index });
        }
        let (t1, _) = tangent_basis(&(c.normal / len));
        wrenches.extend(primitive_wrenches(c, &t1, mu, com, torque_length));
    }
    ferrari_canny_wrenches(&wrenches)
}

/// Q1 of an arbitrary wrench set: the largest origin-centred ball in its convex hull.
///
/// # Errors
/// A non-finite wrench.
pub fn ferrari_canny_wrenches(wrenches: &[Vector6<Real>]) -> Result<FerrariCanny, MetricError> {
    if let Some(index) = wrenches
        .iter()
        .position(|w| !w.iter().all(|x| x.is_finite()))
    {
        return Err(MetricError::NonFiniteWrench { index });
    }
    let pts: Vec<DVector<Real>> = wrenches
        .iter()
        .map(|w| DVector::from_column_slice(w.as_slice()))
        .collect();
    Ok(match origin_depth(&pts) {
        Some((epsilon, dir)) => FerrariCanny {
            epsilon,
            weakest_direction: Some(Vector6::from_column_slice(dir.as_slice())),
        },
        None => FerrariCanny::NONE,
    })
}

/// For points in Rᵈ (all of one dimension d ≥ 1, finite), the distance from the origin to
/// the boundary of their convex hull and the unit outward normal of the closest facet, when
/// the origin is interior by more than [`Q1_ZERO`]; `None` otherwise (module docs: the polar
/// vertices by double description). Mixed dimensions give `None`.
pub fn origin_depth(points: &[DVector<Real>]) -> Option<(Real, DVector<Real>)> {
    let d = points.first()?.len();
    if d == 0 || points.len() <= d || points.iter().any(|p| p.len() != d) {
        return None;
    }
    let big_d = d + 1;
    // Row 0: t ≥ 0. Row i + 1: t − wᵢ · y ≥ 0. Each scaled to unit length.
    let rows: Vec<DVector<Real>> =
        std::iter::once(DVector::from_fn(
            big_d,
            |k, _| {
                if k == d {
                    1.0
                } else {
                    0.0
                }
            },
        ))
        .chain(points.iter().map(|w| {
            let r = DVector::from_fn(big_d, |k, _| if k == d { 1.0 } else { -w[k] });
            let len = r.norm();
            r / len
        }))
        .collect();
    let basis = independent_subset(points)?;
    let mut initial = vec![0usize];
    initial.extend(basis.iter().map(|&i| i + 1));
    let a_k = DMatrix::from_fn(big_d, big_d, |r, c| rows[initial[r]][c]);
    let inv = a_k.try_inverse()?;
    let words = rows.len().div_ceil(64);
    let mut rays: Vec<Ray> = (0..big_d)
        .map(|j| {
            let v = inv.column(j).into_owned();
            let mut zero = Bits::new(words);
            for (r, &row) in initial.iter().enumerate() {
                if r != j {
                    zero.set(row);
                }
            }
            Ray {
                v: v.normalize(),
                zero,
            }
        })
        .collect();
    let mut added = Bits::new(words);
    initial.iter().for_each(|&r| added.set(r));
    for (i, row) in rows.iter().enumerate() {
        if added.get(i) {
            continue;
        }
        rays = add_constraint(rays, row, i, big_d);
        added.set(i);
        if rays.is_empty() {
            return None;
        }
    }
    let mut best: Option<(Real, DVector<Real>)> = None;
    for r in &rays {
        let t = r.v[d];
        let y = r.v.rows(0, d).into_owned();
        let ny = y.norm();
        if t <= DD_EPS || ny == 0.0 {
            return None;
        }
        let dist = t / ny;
        if best.as_ref().is_none_or(|b| dist < b.0) {
            best = Some((dist, y / ny));
        }
    }
    best.filter(|b| b.0 > Q1_ZERO)
}

/// Indices of `d` linearly independent points (pivoted Gram–Schmidt), or `None` when they
/// span less than Rᵈ (relative tolerance 10⁻⁹).
fn independent_subset(points: &[DVector<Real>]) -> Option<Vec<usize>> {
    let d = points[0].len();
    let scale = points.iter().map(|p| p.norm()).fold(0.0, Real::max);
    if scale == 0.0 {
        return None;
    }
    let mut residual: Vec<DVector<Real>> = points.to_vec();
    let mut chosen = Vec::with_capacity(d);
    for _ in 0..d {
        let (best, norm) = residual
            .iter()
            .enumerate()
            .filter(|(i, _)| !chosen.contains(i))
            .map(|(i, r)| (i, r.norm()))
            .fold(
                (usize::MAX, 0.0),
                |acc, x| if x.1 > acc.1 { x } else { acc },
            );
        if best == usize::MAX || norm <= 1e-9 * scale {
            return None;
        }
        let q = &residual[best] / norm;
        for r in residual.iter_mut() {
            let dot = q.dot(r);
            *r -= &q * dot;
        }
        chosen.push(best);
    }
    Some(chosen)
}

/// A small fixed-width bit set over constraint indices.
#[derive(Clone, Debug, PartialEq)]
struct Bits(Vec<u64>);

impl Bits {
    fn new(words: usize) -> Self {
        Self(vec![0; words])
    }
    fn set(&mut self, i: usize) {
        self.0[i / 64] |= 1 << (i % 64);
    }
    fn get(&self, i: usize) -> bool {
        self.0[i / 64] & (1 << (i % 64)) != 0
    }
    fn and(&self, o: &Self) -> Self {
        Self(self.0.iter().zip(&o.0).map(|(a, b)| a & b).collect())
    }
    /// |self ∩ o|, without allocating.
    fn count_and(&self, o: &Self) -> u32 {
        self.0
            .iter()
            .zip(&o.0)
            .map(|(a, b)| (a & b).count_ones())
            .sum()
    }
    /// Whether self ⊇ a ∩ b, without allocating.
    fn contains_and(&self, a: &Self, b: &Self) -> bool {
        self.0
            .iter()
            .zip(a.0.iter().zip(&b.0))
            .all(|(s, (x, y))| x & y & !s == 0)
    }
}

/// An extreme ray of the current cone (unit length) and the constraints tight on it.
#[derive(Clone, Debug)]
struct Ray {
    v: DVector<Real>,
    zero: Bits,
}

/// One double-description step: intersects the cone spanned by `rays` with `row · x ≥ 0`.
fn add_constraint(rays: Vec<Ray>, row: &DVector<Real>, index: usize, big_d: usize) -> Vec<Ray> {
    let values: Vec<Real> = rays.iter().map(|r| row.dot(&r.v)).collect();
    let mut out = Vec::with_capacity(rays.len());
    let (mut plus, mut minus) = (Vec::new(), Vec::new());
    for (k, (r, &s)) in rays.iter().zip(&values).enumerate() {
        if s > DD_EPS {
            plus.push(k);
            out.push(r.clone());
        } else if s < -DD_EPS {
            minus.push(k);
        } else {
            let mut r = r.clone();
            r.zero.set(index);
            out.push(r);
        }
    }
    for &i in &plus {
        for &j in &minus {
            let (zi, zj) = (&rays[i].zero, &rays[j].zero);
            // Adjacent iff the common face has dimension 2 in the D-dim cone and no other
            // ray lies on it.
            if zi.count_and(zj) + 2 < big_d as u32 {
                continue;
            }
            let blocked = rays
                .iter()
                .enumerate()
                .any(|(k, r)| k != i && k != j && r.zero.contains_and(zi, zj));
            if blocked {
                continue;
            }
            let common = zi.and(zj);
            let v = &rays[j].v * values[i] - &rays[i].v * values[j];
            let norm = v.norm();
            if norm == 0.0 {
                continue;
            }
            let mut zero = common;
            zero.set(index);
            out.push(Ray { v: v / norm, zero });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dv(x: &[Real]) -> DVector<Real> {
        DVector::from_column_slice(x)
    }

    #[test]
    fn square_and_cube_inradius() {
        let square = [
            [1.0, 1.0],
            [1.0, -1.0],
            [-1.0, 1.0],
            [-1.0, -1.0],
            [0.2, 0.3],
        ];
        let pts: Vec<_> = square.iter().map(|p| dv(p)).collect();
        let (r, n) = origin_depth(&pts).expect("inside");
        assert!((r - 1.0).abs() < 1e-12, "{r}");
        assert!((n.norm() - 1.0).abs() < 1e-12);
        // Shifted cube [-0.5, 1.5]³: closest faces at 0.5.
        let cube: Vec<_> = (0..8)
            .map(|i| dv(&[0, 1, 2].map(|k| if i >> k & 1 == 1 { 1.5 } else { -0.5 })))
            .collect();
        let (r, _) = origin_depth(&cube).expect("inside");
        assert!((r - 0.5).abs() < 1e-12, "{r}");
    }

    #[test]
    fn outside_boundary_and_flat_sets_have_no_depth() {
        let tri = [[1.0, 0.0], [2.0, 1.0], [2.0, -1.0]];
        assert!(origin_depth(&tri.map(|p| dv(&p))).is_none());
        let on_edge = [[0.0, -1.0], [0.0, 1.0], [2.0, 0.0]];
        assert!(origin_depth(&on_edge.map(|p| dv(&p))).is_none());
        let flat = [
            [1.0, 0.0, 0.0],
            [-1.0, 1.0, 0.0],
            [-1.0, -1.0, 0.0],
            [0.0, 0.5, 0.0],
        ];
        assert!(origin_depth(&flat.map(|p| dv(&p))).is_none());
        assert!(origin_depth(&[]).is_none());
        assert!(origin_depth(&[dv(&[1.0, 0.0]), dv(&[1.0])]).is_none());
    }

    #[test]
    fn degenerate_octagon_regular_polygon() {
        // A regular octagon with many coplanar points in 3-D (prism): exact inradius.
        let mut pts = Vec::new();
        for k in 0..8 {
            let a = TAU * k as Real / 8.0;
            for z in [-1.0, 1.0, 0.0] {
                pts.push(dv(&[a.cos(), a.sin(), z]));
            }
        }
        let (r, _) = origin_depth(&pts).expect("inside");
        let want = (std::f64::consts::PI / 8.0).cos();
        assert!((r - want).abs() < 1e-12, "{r} vs {want}");
    }

    #[test]
    fn ratios_of_empty_or_zero_are_nan() {
        assert!(force_ratio(&[]).is_nan());
        assert!(force_ratio(&[Vec3::zeros(); 3]).is_nan());
        let c = Contact {
            point: Point3::origin(),
            normal: Vec3::x(),
        };
        assert!(torque_ratio(&[c], &[], &Point3::origin()).is_nan());
        assert!(torque_ratio(&[c], &[Vec3::x()], &Point3::origin()).is_nan());
    }

    #[test]
    fn bad_input_is_an_error() {
        let c = Contact {
            point: Point3::origin(),
            normal: Vec3::zeros(),
        };
        let o = Point3::origin();
        assert_eq!(
            ferrari_canny(&[c], 0.5, &o, 1.0),
            Err(MetricError::ZeroNormal { index: 0 })
        );
        assert!(ferrari_canny(&[], -0.1, &o, 1.0).is_err());
        assert!(ferrari_canny(&[], 0.5, &o, 0.0).is_err());
        let nan = Point3::new(Real::NAN, 0.0, 0.0);
        assert!(ferrari_canny(&[], 0.5, &nan, 1.0).is_err());
        assert_eq!(ferrari_canny(&[], 0.5, &o, 1.0).map(|q| q.epsilon), Ok(0.0));
    }
}
