//! Signed distance, closest point and outward normal of a triangle mesh (helper B owns this).

use super::mesh::Mesh;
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

/// Signed-distance oracle over one mesh.
pub struct ObjectSdf {
    _mesh: Mesh,
}

impl ObjectSdf {
    /// Builds the acceleration structures for `mesh`.
    pub fn new(mesh: &Mesh) -> Self {
        Self { _mesh: mesh.clone() }
    }

    /// Signed distance, closest point and outward normal at `p`.
    pub fn query(&self, _p: &Point3) -> SdfQuery {
        unimplemented!("helper B")
    }

    /// Signed distance only.
    pub fn signed_distance(&self, p: &Point3) -> Real {
        self.query(p).distance
    }
}
