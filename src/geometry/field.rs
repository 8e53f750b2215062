//! The signed-distance interface that collision and optimisation code is written against.
//!
//! An object's surface, [`super::sdf::ObjectSdf`] (a mesh or a point cloud), implements it;
//! so do the analytic [`SphereField`] and [`HalfSpaceField`], which give closed-form
//! references for tests.

use crate::math::{Point3, Real, Vec3};

/// One signed-distance query's answer.
#[derive(Clone, Copy, Debug)]
pub struct SdfQuery {
    /// Signed distance in metres, positive outside.
    pub distance: Real,
    /// Closest point on the surface.
    pub closest: Point3,
    /// Outward unit normal: the gradient of the signed distance at the query point.
    pub normal: Vec3,
}

impl SdfQuery {
    /// NaN in every field: the answer for a non-finite query point.
    pub(crate) fn nan() -> Self {
        Self {
            distance: Real::NAN,
            closest: Point3::new(Real::NAN, Real::NAN, Real::NAN),
            normal: Vec3::new(Real::NAN, Real::NAN, Real::NAN),
        }
    }
}

/// A signed distance field: negative inside, positive outside, with closest point and
/// outward unit normal (the field's gradient).
pub trait SignedDistanceField: Send + Sync {
    /// Signed distance, closest surface point and outward normal at `p`.
    fn query(&self, p: &Point3) -> SdfQuery;

    /// The signed distance at `p` alone, equal to `query(p).distance`: a field may answer it
    /// for less (a probe needs the normal only where it ends up deepest).
    fn distance(&self, p: &Point3) -> Real {
        self.query(p).distance
    }
}

/// The exact signed distance of a ball.
#[derive(Clone, Copy, Debug)]
pub struct SphereField {
    /// Centre.
    pub center: Point3,
    /// Radius, metres.
    pub radius: Real,
}

impl SignedDistanceField for SphereField {
    fn query(&self, p: &Point3) -> SdfQuery {
        let v = p - self.center;
        let r = v.norm();
        let normal = if r > 0.0 { v / r } else { Vec3::z() };
        SdfQuery {
            distance: r - self.radius,
            closest: self.center + normal * self.radius,
            normal,
        }
    }
}

/// The exact signed distance of the half-space `n · x ≤ offset` (unit `n` points outward).
#[derive(Clone, Copy, Debug)]
pub struct HalfSpaceField {
    /// Outward unit normal.
    pub normal: Vec3,
    /// Plane offset: the plane is `n · x = offset`.
    pub offset: Real,
}

impl SignedDistanceField for HalfSpaceField {
    fn query(&self, p: &Point3) -> SdfQuery {
        let d = self.normal.dot(&p.coords) - self.offset;
        SdfQuery {
            distance: d,
            closest: p - self.normal * d,
            normal: self.normal,
        }
    }
}
