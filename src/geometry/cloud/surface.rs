//! A surface from an oriented point cloud: an implicit moving-least-squares (IMLS) function,
//! and signed distance, closest point and outward normal to its zero set, with the
//! derivatives a contact needs.
//!
//! # The implicit function
//! Kolluri's IMLS (Kolluri, *Provably good moving least squares*, 2008) over points `pᵢ` with
//! unit outward normals `n̂ᵢ`:
//!
//! ```text
//!   f(x) = Σᵢ θᵢ(x) n̂ᵢ·(x − pᵢ) / Σᵢ θᵢ(x),   θᵢ(x) = θ(|x − pᵢ|²) = (1 − |x − pᵢ|²/R²)⁴₊
//! ```
//!
//! a weighted mean of the signed distances to the points' tangent planes. The weight is
//! compactly supported (a Wendland-type polynomial in place of Kolluri's Gaussian), so only the
//! points within the support radius `R` count, and `f` is C² wherever it is defined
//! (at least one point within `R`). The surface is `S = {f = 0}`; `f` is exact for a plane.
//! `R` defaults to [`SUPPORT_SPACINGS`] times the cloud's median point spacing.
//!
//! # Distance to the zero set
//! `f` is a signed distance only within about `R` of the points and is biased on curved
//! surfaces (the tangent planes of neighbours lie inside a convex surface), so queries do not
//! return `f(x)`: they find the closest point `c` of `S` to `x` and return `|x − c|` with the
//! sign of `(x − c)·∇f(c)`. From the nearest cloud point, Newton-like steps alternate
//!
//! ```text
//!   c ← c − f(c) ∇f(c)/|∇f(c)|²             (onto S)
//!   c ← c + (I + d S)⁻¹ P (x − c)            (along S towards the foot of x)
//! ```
//!
//! with `n̂ = ∇f/|∇f|`, `P = I − n̂n̂ᵀ`, `d = (x − c)·n̂` and `S = P ∇²f P / |∇f|` the shape
//! operator (curvature) of the level set at `c`; the second step is Newton's method on the
//! foot-point condition `P(c) (x − c) = 0`, so it converges quadratically. A step is halved
//! while it would end more than [`WALK_REACH`]`·R` from every point: `f` has a zero set past
//! the data too (a face's tangent plane runs on beyond a rim), and a foot found there can read
//! the outside as inside. On 3000 points sampled from the real soup-can scan lying on its
//! side, 1,579 of 20,000 points within 5 cm of the can got the wrong sign that way, most
//! beyond the recessed lids; 266 with the bound.
//!
//! # Derivatives
//! With `x = c + d n̂(c)` and `dn̂ = S dc` along `S`: `P dx = (I + d S) dc`, so
//!
//! ```text
//!   ∂c/∂x = (I + d S)⁻¹ P,     ∂n̂/∂x = S (I + d S)⁻¹ P
//! ```
//!
//! (for a sphere of radius ρ: `ρ/(ρ + d) P` and `P/(ρ + d)`, as for [`crate::geometry::field::SphereField`];
//! for a plane: `P` and 0, as for a mesh face). `(I + d S)` is inverted in the tangent plane;
//! its eigenvalues are clamped at [`MIN_FOCAL_FACTOR`] (near a focal point the closest point
//! jumps and no derivative exists).
//!
//! # Limits
//! The sign is that of the normals near `c`: for a single-view cloud the unseen back is open,
//! and a point behind it reads as outside when its nearest points are on the front. Far from
//! the cloud (`|x − c| ≫ R`) the answer is the distance to the zero set near the nearest
//! cloud point, which for a convex-enough object is the distance to the object.
//!
//! # Example
//!
//! On a plane the implicit function is exact: a point 8 mm above a 6 × 6 cm patch of points
//! at z = 5 cm is 8 mm from the surface, with the closest point straight below.
//!
//! ```
//! use dexgrasp::geometry::cloud::{CloudSurface, PointCloud};
//! use dexgrasp::math::{Point3, Vec3};
//!
//! let points: Vec<Point3> = (0..900)
//!     .map(|i| Point3::new((i % 30) as f64 * 0.002, (i / 30) as f64 * 0.002, 0.05))
//!     .collect();
//! let normals = Some(vec![Vec3::z(); points.len()]);
//! let cloud = PointCloud::new("patch", points, normals);
//! let surface = CloudSurface::new(&cloud, Default::default()).unwrap();
//! let q = surface.query(&Point3::new(0.031, 0.027, 0.058));
//! assert!((q.distance - 0.008).abs() < 1e-9);
//! assert!((q.closest - Point3::new(0.031, 0.027, 0.05)).norm() < 1e-9);
//! ```

use super::shadow::ViewContact;
use super::{CloudError, PointCloud, PointIndex};
use crate::geometry::field::{SdfQuery, SignedDistanceField};
use crate::geometry::point_grid::PointGrid;
use crate::math::{least_aligned_axis, Mat3, Point3, Real, Vec3};
use nalgebra::{Matrix2, Matrix3x2};

/// The default support radius in median point spacings.
pub const SUPPORT_SPACINGS: Real = 4.0;
/// A step of the closest-point walk along the surface may end at most this many support
/// radii from the cloud's points.
pub const WALK_REACH: Real = 0.5;
/// Most halvings of a step that would leave [`WALK_REACH`]; the last one is taken anyway.
const WALK_HALVINGS: usize = 8;
/// Smallest eigenvalue kept in `I + d S` when it is inverted.
pub const MIN_FOCAL_FACTOR: Real = 0.1;

/// Parameters of [`CloudSurface`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CloudSurfaceConfig {
    /// Support radius `R` of the weights, metres; `None`: [`SUPPORT_SPACINGS`] × the median
    /// spacing.
    pub support_radius: Option<Real>,
    /// Most closest-point iterations per query.
    pub max_iterations: usize,
    /// The iteration stops once the step is below this, metres.
    pub tolerance: Real,
    /// A cloud with more points is voxel-downsampled to at most this many before an object
    /// is built from it ([`crate::geometry::object::Object::from_cloud`]; a note on stderr).
    pub max_points: usize,
    /// Whether [`crate::geometry::object::Object::from_cloud`] plans on a closed mesh of the
    /// surface ([`super::reconstruct`]) rather than on the surface itself: the same zero set,
    /// with the solvers' grid and the screened certificate of a mesh.
    pub closed_mesh: bool,
}

impl Default for CloudSurfaceConfig {
    fn default() -> Self {
        Self {
            support_radius: None,
            max_iterations: 12,
            tolerance: 1e-9,
            max_points: super::voxel::DEFAULT_MAX_SURFACE_POINTS,
            closed_mesh: true,
        }
    }
}

/// `f`, `∇f` and `∇²f` at a point.
#[derive(Clone, Copy, Debug)]
pub struct ImplicitValue {
    /// f(x), metres.
    pub value: Real,
    /// ∇f(x).
    pub gradient: Vec3,
    /// ∇²f(x), 1/metres.
    pub hessian: Mat3,
    /// How many points had weight > 0.
    pub support: usize,
}

/// A closest-point query with its derivatives (module docs).
#[derive(Clone, Copy, Debug)]
pub struct CloudQuery {
    /// Signed distance, closest point on the zero set, outward normal.
    pub query: SdfQuery,
    /// ∂closest/∂x.
    pub dclosest: Mat3,
    /// ∂normal/∂x.
    pub dnormal: Mat3,
    /// Iterations taken.
    pub iterations: usize,
    /// Whether the step fell below the tolerance.
    pub converged: bool,
}

/// The IMLS surface of an oriented cloud. Queries take `&self` and allocate nothing.
#[derive(Debug)]
pub struct CloudSurface {
    points: Vec<Point3>,
    normals: Vec<Vec3>,
    index: PointIndex,
    grid: PointGrid,
    radius: Real,
    config: CloudSurfaceConfig,
    normal_eps: Real,
    source: String,
}

impl CloudSurface {
    /// The surface of `cloud`, which must have normals (see
    /// [`PointCloud::with_normals`]) and at least two distinct points.
    pub fn new(cloud: &PointCloud, config: CloudSurfaceConfig) -> Result<Self, CloudError> {
        let Some(normals) = cloud.normals.clone() else {
            return Err(CloudError::BadParameter(format!(
                "{}: the cloud surface needs normals; call PointCloud::with_normals first",
                cloud.source
            )));
        };
        let mut checked = cloud.clone();
        checked.normals = Some(normals);
        if checked.points.is_empty() {
            return Err(CloudError::Empty {
                source_name: cloud.source.clone(),
                why: String::new(),
            });
        }
        checked.validate()?;
        let radius = match config.support_radius {
            Some(r) if r.is_finite() && r > 0.0 => r,
            Some(r) => {
                return Err(CloudError::BadParameter(format!(
                    "support radius must be a positive length in metres, got {r}"
                )))
            }
            None => SUPPORT_SPACINGS * checked.median_spacing(),
        };
        if radius.is_nan() || radius <= 0.0 {
            return Err(CloudError::TooFewPoints {
                source_name: cloud.source.clone(),
                points: checked.points.len(),
                needed: 2,
            });
        }
        let index = PointIndex::new(&checked.points).ok_or_else(|| CloudError::Empty {
            source_name: cloud.source.clone(),
            why: String::new(),
        })?;
        let (lo, hi) = super::bounds(&checked.points);
        let grid = PointGrid::new(checked.points.clone(), radius);
        Ok(Self {
            normals: checked.normals.take().unwrap_or_default(),
            points: checked.points,
            index,
            grid,
            radius,
            config,
            normal_eps: 1e-10 * (hi - lo).norm(),
            source: cloud.source.clone(),
        })
    }

    /// The support radius `R`, metres.
    pub fn support_radius(&self) -> Real {
        self.radius
    }

    /// The cloud's points.
    pub fn points(&self) -> &[Point3] {
        &self.points
    }

    /// The cloud's unit normals.
    pub fn normals(&self) -> &[Vec3] {
        &self.normals
    }

    /// Calls `f(i)` for every cloud point `i` strictly within `radius` of `centre`.
    pub(crate) fn for_each_within(&self, centre: &Point3, radius: Real, mut f: impl FnMut(usize)) {
        let pad = Vec3::repeat(radius);
        let r2 = radius * radius;
        self.grid
            .for_each_near(&(centre - pad), &(centre + pad), |i, p| {
                if (p - centre).norm_squared() < r2 {
                    f(i);
                }
            });
    }

    /// Where the cloud came from.
    pub fn source(&self) -> &str {
        &self.source
    }

    /// `f`, `∇f`, `∇²f` at `x` (module docs); `None` when no point lies within `R`.
    ///
    /// # Math
    /// With `s = |x − pᵢ|²`, `θ = u⁴`, `u = 1 − s/R²`, `θ' = −4u³/R²`, `θ'' = 12u²/R⁴`,
    /// `gᵢ = n̂ᵢ·(x − pᵢ)`, `ωᵢ = ∇θᵢ = 2θ'(x − pᵢ)`, `Ωᵢ = ∇²θᵢ = 2θ'I + 4θ''(x − pᵢ)(x − pᵢ)ᵀ`,
    /// `A = Σθᵢgᵢ`, `B = Σθᵢ`, `f = A/B`:
    /// `∇A = Σ(ωᵢgᵢ + θᵢn̂ᵢ)`, `∇²A = Σ(Ωᵢgᵢ + ωᵢn̂ᵢᵀ + n̂ᵢωᵢᵀ)`, `∇f = (∇A − f∇B)/B`,
    /// `∇²f = (∇²A − f∇²B − ∇f∇Bᵀ − ∇B∇fᵀ)/B`.
    pub fn implicit(&self, x: &Point3) -> Option<ImplicitValue> {
        let r2 = self.radius * self.radius;
        let inv_r2 = 1.0 / r2;
        let pad = Vec3::repeat(self.radius);
        let (mut a, mut b) = (0.0, 0.0);
        let (mut da, mut db) = (Vec3::zeros(), Vec3::zeros());
        let (mut ha, mut hb) = (Mat3::zeros(), Mat3::zeros());
        let mut support = 0usize;
        self.grid.for_each_near(&(x - pad), &(x + pad), |i, p| {
            let v = x - p;
            let s = v.norm_squared();
            if s >= r2 {
                return;
            }
            support += 1;
            let u = 1.0 - s * inv_r2;
            let u2 = u * u;
            let w = u2 * u2;
            let w1 = -4.0 * u2 * u * inv_r2;
            let w2 = 12.0 * u2 * inv_r2 * inv_r2;
            let n = &self.normals[i];
            let g = n.dot(&v);
            let omega = v * (2.0 * w1);
            let big_omega = Mat3::identity() * (2.0 * w1) + v * v.transpose() * (4.0 * w2);
            a += w * g;
            b += w;
            da += omega * g + n * w;
            db += omega;
            ha += big_omega * g + omega * n.transpose() + n * omega.transpose();
            hb += big_omega;
        });
        if support == 0 || b.is_nan() || b <= 0.0 {
            return None;
        }
        let f = a / b;
        let grad = (da - db * f) / b;
        let hess = (ha - hb * f - grad * db.transpose() - db * grad.transpose()) / b;
        Some(ImplicitValue {
            value: f,
            gradient: grad,
            hessian: hess,
            support,
        })
    }

    /// How a contact at `p` with unit normal `n` sits on the points the surface was fitted
    /// to, the measures a single view's contacts get ([`ViewContact`], over this cloud's
    /// points): the distance to the nearest point `o`, `|n·(p − o)|`, and the largest and the
    /// mean turn of the normals of the points within `radius` of `p` (NaN when none is, or
    /// the mean cancels). Where the surface rounds an edge off over its support radius, a
    /// contact on the rounding lies off the face's points along its normal and turns from
    /// their normals, though the surface itself is smooth there
    /// ([`ViewContact::on_surface`], [`ViewContact::agrees`]).
    pub fn data_support(&self, p: &Point3, n: &Vec3, radius: Real) -> ViewContact {
        let (nearest, d2) = self.index.nearest(p);
        let mut near = Vec::new();
        self.for_each_within(p, radius, |i| near.push(i));
        let turns = near
            .iter()
            .map(|&i| self.normals[i].dot(n).clamp(-1.0, 1.0).acos());
        ViewContact {
            distance: d2.sqrt(),
            offset: n.dot(&(p - self.points[nearest])).abs(),
            spread: if near.is_empty() {
                Real::NAN
            } else {
                turns.fold(0.0, Real::max)
            },
            turn: super::mean_normal_turn(near.iter().map(|&i| self.normals[i]), n),
            patch_offset: super::mean_offset(near.iter().map(|&i| self.points[i]), p, n),
            turn_limit: super::shadow::MAX_OBSERVED_NORMAL_TURN_DEG.to_radians(),
            fine_turn: None,
        }
    }

    /// `f(x)` alone (module docs); `None` when no point lies within `R`.
    pub fn implicit_value(&self, x: &Point3) -> Option<Real> {
        let r2 = self.radius * self.radius;
        let pad = Vec3::repeat(self.radius);
        let (mut a, mut b) = (0.0, 0.0);
        self.grid.for_each_near(&(x - pad), &(x + pad), |i, p| {
            let v = x - p;
            let s = v.norm_squared();
            if s < r2 {
                let u = 1.0 - s / r2;
                let w = (u * u) * (u * u);
                a += w * self.normals[i].dot(&v);
                b += w;
            }
        });
        (b > 0.0).then(|| a / b)
    }

    /// Signed distance, closest point and outward normal at `x` (module docs). A non-finite
    /// `x` gives NaN.
    pub fn query(&self, x: &Point3) -> SdfQuery {
        self.query_with_jacobian(x).query
    }

    /// [`CloudSurface::query`] with ∂c/∂x and ∂n̂/∂x (module docs). A non-finite `x` gives NaN
    /// in every field.
    pub fn query_with_jacobian(&self, x: &Point3) -> CloudQuery {
        let nan3 = Point3::new(Real::NAN, Real::NAN, Real::NAN);
        let nan = CloudQuery {
            query: SdfQuery {
                distance: Real::NAN,
                closest: nan3,
                normal: Vec3::from_element(Real::NAN),
            },
            dclosest: Mat3::from_element(Real::NAN),
            dnormal: Mat3::from_element(Real::NAN),
            iterations: 0,
            converged: false,
        };
        if !x.coords.iter().all(|v| v.is_finite()) {
            return nan;
        }
        let (i0, _) = self.index.nearest(x);
        let mut c = self.points[i0];
        let mut last: Option<(Point3, ImplicitValue)> = None;
        let mut iterations = 0;
        let mut converged = false;
        let max_step = 0.5 * self.radius;
        for it in 0..self.config.max_iterations.max(1) {
            iterations = it + 1;
            let Some(e) = self.implicit(&c) else { break };
            let g2 = e.gradient.norm_squared();
            if g2.is_nan() || g2 <= 1e-24 {
                break;
            }
            last = Some((c, e));
            // Onto the zero set (first order), then along it towards the foot of x.
            let on = c - e.gradient * (e.value / g2);
            let geo = TangentGeometry::new(&e, &(x - on));
            let mut t = geo.newton_step(&(x - on));
            let tn = t.norm();
            if tn > max_step {
                t *= max_step / tn;
            }
            // The zero set is trusted only near the points: a step that would end farther than
            // `WALK_REACH · R` from every point is halved until it does not (off a rim or the
            // edge of a view the tangent plane runs on past the data).
            let reach = WALK_REACH * self.radius;
            for _ in 0..WALK_HALVINGS {
                if self.index.nearest(&(on + t)).1 <= reach * reach {
                    break;
                }
                t *= 0.5;
            }
            let step = (on - c) + t;
            c = on + t;
            if step.norm() <= self.config.tolerance {
                converged = true;
                break;
            }
        }
        // The derivatives at the final point: one more evaluation, or the last good one.
        let (c, e) = match self.implicit(&c) {
            Some(e) if e.gradient.norm_squared() > 1e-24 => (c, e),
            _ => match last {
                Some(l) => l,
                None => return nan,
            },
        };
        let g2 = e.gradient.norm_squared();
        let c = c - e.gradient * (e.value / g2);
        let n_c = e.gradient / g2.sqrt();
        let diff = x - c;
        let dist = diff.norm();
        let sign = if diff.dot(&n_c) < 0.0 { -1.0 } else { 1.0 };
        let normal = if dist > self.normal_eps {
            diff * (sign / dist)
        } else {
            n_c
        };
        let d = sign * dist;
        let geo = TangentGeometry::new(&e, &diff);
        let (dclosest, dnormal) = geo.jacobians(d);
        CloudQuery {
            query: SdfQuery {
                distance: d,
                closest: c,
                normal,
            },
            dclosest,
            dnormal,
            iterations,
            converged,
        }
    }

    /// Like [`CloudSurface::query`], but `None` when the surface is surely farther than
    /// `max_distance` (the nearest point is beyond `max_distance + R`) or `x` is not finite.
    pub fn query_with_max_distance(&self, x: &Point3, max_distance: Real) -> Option<SdfQuery> {
        if !x.coords.iter().all(|v| v.is_finite()) {
            return None;
        }
        let (_, d2) = self.index.nearest(x);
        let reach = max_distance + self.radius;
        if d2 > reach * reach {
            return None;
        }
        let q = self.query(x);
        (q.distance.abs() <= max_distance).then_some(q)
    }
}

impl SignedDistanceField for CloudSurface {
    #[inline]
    fn query(&self, p: &Point3) -> SdfQuery {
        CloudSurface::query(self, p)
    }
}

/// The tangent plane and shape operator of the level set at a point.
struct TangentGeometry {
    /// Tangent basis (columns).
    t: Matrix3x2<Real>,
    /// Shape operator in that basis.
    s: Matrix2<Real>,
    /// Normal component of the offset to the query point.
    d: Real,
}

impl TangentGeometry {
    fn new(e: &ImplicitValue, offset: &Vec3) -> Self {
        let gn = e.gradient.norm();
        let n = e.gradient / gn;
        let t1 = (least_aligned_axis(&n) - n * n.dot(&least_aligned_axis(&n))).normalize();
        let t2 = n.cross(&t1);
        let t = Matrix3x2::from_columns(&[t1, t2]);
        let s = t.transpose() * e.hessian * t / gn;
        let s = (s + s.transpose()) * 0.5;
        Self {
            t,
            s,
            d: offset.dot(&n),
        }
    }

    /// `(I + d S)⁻¹` in the tangent basis, eigenvalues clamped at [`MIN_FOCAL_FACTOR`].
    fn focal_inverse(&self, d: Real) -> Matrix2<Real> {
        let m = Matrix2::identity() + self.s * d;
        let eig = m.symmetric_eigen();
        let inv = eig.eigenvalues.map(|l| 1.0 / l.max(MIN_FOCAL_FACTOR));
        eig.eigenvectors * Matrix2::from_diagonal(&inv) * eig.eigenvectors.transpose()
    }

    /// The Newton step `(I + d S)⁻¹ P offset` along the surface.
    fn newton_step(&self, offset: &Vec3) -> Vec3 {
        self.t * (self.focal_inverse(self.d) * (self.t.transpose() * offset))
    }

    /// `(∂c/∂x, ∂n̂/∂x)` for the signed distance `d`.
    fn jacobians(&self, d: Real) -> (Mat3, Mat3) {
        let inv = self.focal_inverse(d);
        let tt = self.t.transpose();
        (self.t * inv * tt, self.t * (self.s * inv) * tt)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On a square of points 2 mm apart, normals up: a contact on it has offset 0 and turn
    /// 0; lifted 1 mm it is 1 mm off; with its normal tilted by 15° it turns 15°; on the
    /// rounding past the square's edge (the fitted surface bends down there, the points do
    /// not) both grow; and far from every point the turn is NaN.
    #[test]
    fn data_support_measures_a_contact_against_the_points() {
        let points: Vec<Point3> = (0..441)
            .map(|i| Point3::new((i % 21) as Real * 0.002, (i / 21) as Real * 0.002, 0.05))
            .collect();
        let normals = Some(vec![Vec3::z(); points.len()]);
        let s = CloudSurface::new(
            &PointCloud::new("square", points, normals),
            Default::default(),
        )
        .unwrap();
        let r = 0.004;
        let at = |p: Point3, n: &Vec3| {
            let c = s.data_support(&p, n, r);
            (c.offset, c.turn)
        };
        let (o, t) = at(Point3::new(0.021, 0.02, 0.05), &Vec3::z());
        assert!(o < 1e-12 && t < 1e-9, "{o} {t}");
        let (o, _) = at(Point3::new(0.02, 0.02, 0.051), &Vec3::z());
        assert!((o - 0.001).abs() < 1e-12, "{o}");
        let tilt: Real = 15.0_f64.to_radians();
        let n = Vec3::new(tilt.sin(), 0.0, tilt.cos());
        let (_, t) = at(Point3::new(0.02, 0.02, 0.05), &n);
        assert!((t - tilt).abs() < 1e-9, "{}", t.to_degrees());
        let (_, t) = at(Point3::new(0.5, 0.5, 0.5), &Vec3::z());
        assert!(t.is_nan());
    }

    /// A sparse edge (points 4 mm apart: support radius 16 mm) is rounded off by the surface
    /// over about a support radius. On the side face 6 mm below the edge the surface's normal
    /// turns more than 12° from the points' and its foot lies off them, which the data test
    /// catches; 2 cm below the edge both agree.
    #[test]
    fn data_support_catches_a_contact_on_a_rounded_edge() {
        let h = 0.004;
        let (mut points, mut normals) = (Vec::new(), Vec::new());
        for i in 0..=10 {
            for j in 0..=10 {
                let (u, v) = (i as Real * h, j as Real * h);
                points.push(Point3::new(u, v, 0.05));
                normals.push(Vec3::z());
                if i > 0 {
                    points.push(Point3::new(0.04, v, 0.05 - u));
                    normals.push(Vec3::x());
                }
            }
        }
        let s = CloudSurface::new(
            &PointCloud::new("edge", points, Some(normals)),
            Default::default(),
        )
        .unwrap();
        let r = 0.004;
        let on = |z: Real| {
            let q = s.query(&Point3::new(0.043, 0.02, z));
            let c = s.data_support(&q.closest, &q.normal, r);
            (c.offset, c.turn)
        };
        let (o, t) = on(0.044);
        assert!(
            o > MAX_TEST_OFFSET || t > 12.0_f64.to_radians(),
            "6 mm below the edge: offset {:.2} mm, turn {:.1}°",
            1e3 * o,
            t.to_degrees()
        );
        let (o, t) = on(0.03);
        assert!(
            o < 1e-4 && t < 2.0_f64.to_radians(),
            "2 cm below the edge: offset {:.2} mm, turn {:.1}°",
            1e3 * o,
            t.to_degrees()
        );
    }

    /// The certificate's bound on the offset, metres.
    const MAX_TEST_OFFSET: Real = crate::geometry::cloud::shadow::MAX_OBSERVED_NORMAL_OFFSET;

    fn sphere_cloud(r: Real, n: usize) -> PointCloud {
        let (pts, nrm): (Vec<Point3>, Vec<Vec3>) = (0..n)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as Real + 0.5) / n as Real;
                let phi = i as Real * 2.399963229728653;
                let s = (1.0 - z * z).sqrt();
                let u = Vec3::new(s * phi.cos(), s * phi.sin(), z);
                (Point3::from(u * r), u)
            })
            .unzip();
        PointCloud::new("sphere", pts, Some(nrm))
    }

    #[test]
    fn plane_is_exact() {
        let mut pts = Vec::new();
        for i in 0..30 {
            for j in 0..30 {
                pts.push(Point3::new(i as Real * 0.002, j as Real * 0.002, 0.05));
            }
        }
        let n = vec![Vec3::z(); pts.len()];
        let s = CloudSurface::new(&PointCloud::new("p", pts, Some(n)), Default::default()).unwrap();
        let q = s.query_with_jacobian(&Point3::new(0.031, 0.027, 0.058));
        assert!((q.query.distance - 0.008).abs() < 1e-12, "{q:?}");
        assert!((q.query.closest - Point3::new(0.031, 0.027, 0.05)).norm() < 1e-9);
        let p = Mat3::identity() - Vec3::z() * Vec3::z().transpose();
        assert!((q.dclosest - p).norm() < 1e-9);
        assert!(q.dnormal.norm() < 1e-9);
    }

    #[test]
    fn sphere_distance_and_jacobians_match_the_closed_form() {
        let r = 0.05;
        let s = CloudSurface::new(&sphere_cloud(r, 6000), Default::default()).unwrap();
        for (dir, d) in [
            (Vec3::new(0.3, -0.2, 0.9), 0.009),
            (Vec3::new(-1.0, 0.4, 0.1), -0.004),
        ] {
            let u = dir.normalize();
            let x = Point3::from(u * (r + d));
            let q = s.query_with_jacobian(&x);
            assert!(q.converged, "{q:?}");
            assert!(
                (q.query.distance - d).abs() < 2e-4,
                "{} vs {d}",
                q.query.distance
            );
            assert!((q.query.normal - u).norm() < 2e-2, "{:?}", q.query.normal);
            let p = Mat3::identity() - u * u.transpose();
            let rho = r + d;
            assert!((q.dclosest - p * (r / rho)).norm() < 0.08, "{}", q.dclosest);
            assert!((q.dnormal - p / rho).norm() < 0.08 / r, "{}", q.dnormal);
        }
    }
}
