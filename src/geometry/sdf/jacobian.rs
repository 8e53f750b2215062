//! Derivatives of the closest point and the normal with respect to the query point, the
//! inputs of the contact Jacobian.

use super::mesh::MeshSdf;
use super::pseudo_normal::EDGE_CORNERS;
use super::ObjectSdf;
use crate::geometry::field::SdfQuery;
use crate::math::{to_glam, vec_from_glam, Mat3, Point3, Real};
use parry3d_f64::query::PointQueryWithLocation;
use parry3d_f64::shape::TrianglePointLocation;

/// Which feature of its triangle the closest point lies on (parry's Voronoi regions).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ClosestFeature {
    /// The triangle's interior.
    Face,
    /// One of its edges, strictly between the corners.
    Edge,
    /// One of its corners.
    Vertex,
}

/// A query with the derivatives of the closest point and the normal with respect to the
/// query point, from the local geometry of the closest feature.
#[derive(Clone, Copy, Debug)]
pub struct SdfJacobian {
    /// The plain query, equal to [`ObjectSdf::query`] at the same point.
    pub query: SdfQuery,
    /// The feature the closest point lies on.
    pub feature: ClosestFeature,
    /// ∂closest/∂p.
    pub dclosest: Mat3,
    /// ∂normal/∂p.
    pub dnormal: Mat3,
}

impl ObjectSdf {
    /// [`ObjectSdf::query`] with ∂c/∂p and ∂n̂/∂p: for a mesh from the closest feature's local
    /// geometry ([`MeshSdf::query_with_jacobian`]); for a point cloud, whose surface is
    /// smooth, the feature is always [`ClosestFeature::Face`] and the derivatives carry its
    /// curvature ([`crate::geometry::cloud::CloudSurface::query_with_jacobian`]).
    pub fn query_with_jacobian(&self, p: &Point3) -> SdfJacobian {
        match self {
            ObjectSdf::Mesh(mesh) => mesh.query_with_jacobian(p),
            ObjectSdf::Cloud(cloud) => {
                let j = cloud.query_with_jacobian(p);
                SdfJacobian {
                    query: j.query,
                    feature: ClosestFeature::Face,
                    dclosest: j.dclosest,
                    dnormal: j.dnormal,
                }
            }
        }
    }
}

impl MeshSdf {
    /// [`MeshSdf::query`] with ∂c/∂p and ∂n̂/∂p from the closest feature's local geometry.
    ///
    /// # Math
    /// The mesh is piecewise linear, so while the closest feature stays the same, with `d` the
    /// signed distance and `n̂` the outward normal (`p = c + d n̂`, inside and outside):
    ///
    /// ```text
    ///   face, unit normal n̂_f:   ∂c/∂p = I − n̂_f n̂_fᵀ,   ∂n̂/∂p = 0
    ///   edge, unit direction ê:  ∂c/∂p = ê êᵀ,           ∂n̂/∂p = (I − ê êᵀ − n̂ n̂ᵀ) / d
    ///   vertex:                  ∂c/∂p = 0,              ∂n̂/∂p = (I − n̂ n̂ᵀ) / d
    /// ```
    ///
    /// (`n̂ = s (p − c)/|p − c|` with the sign `s` locally constant, and `d = s |p − c|`.)
    /// Exact away from the boundaries between features' Voronoi regions, where `c` and `n̂`
    /// are only Lipschitz. Within the surface tolerance of an edge or vertex (`|d| ≤ 10⁻¹⁰ ×`
    /// diagonal), where the normal is the feature's pseudo-normal and the true derivative is
    /// unbounded, `∂n̂/∂p` is reported as 0.
    ///
    /// A non-finite `p`, or a mesh without faces, gives NaN derivatives.
    pub fn query_with_jacobian(&self, p: &Point3) -> SdfJacobian {
        let q = to_glam(p);
        let nan = Mat3::from_element(Real::NAN);
        let fallback = SdfJacobian {
            query: self.query(p),
            feature: ClosestFeature::Face,
            dclosest: nan,
            dnormal: nan,
        };
        let Some(tm) = self.trimesh.as_ref().filter(|_| q.is_finite()) else {
            return fallback;
        };
        let Some((proj, (tri, loc))) =
            tm.project_local_point_and_get_location_with_max_dist(q, false, Real::MAX)
        else {
            return fallback;
        };
        let (query, _) = self.finish(q, proj.point, tri, &loc);
        let n = query.normal;
        let d = query.distance;
        let eye = Mat3::identity();
        let at_surface = d.abs() <= self.normal_eps;
        let (feature, dclosest, dnormal) = match loc {
            TrianglePointLocation::OnFace(..) | TrianglePointLocation::OnSolid => {
                let nf = vec_from_glam(self.features[tri as usize].normals[0]);
                (
                    ClosestFeature::Face,
                    eye - nf * nf.transpose(),
                    Mat3::zeros(),
                )
            }
            TrianglePointLocation::OnEdge(i, _) => {
                let (s, t) = EDGE_CORNERS[i as usize];
                let corners = &self.triangles[tri as usize];
                let e = vec_from_glam(corners[t] - corners[s]).normalize();
                let ee = e * e.transpose();
                let dn = if at_surface {
                    Mat3::zeros()
                } else {
                    (eye - ee - n * n.transpose()) / d
                };
                (ClosestFeature::Edge, ee, dn)
            }
            TrianglePointLocation::OnVertex(_) => {
                let dn = if at_surface {
                    Mat3::zeros()
                } else {
                    (eye - n * n.transpose()) / d
                };
                (ClosestFeature::Vertex, Mat3::zeros(), dn)
            }
        };
        SdfJacobian {
            query,
            feature,
            dclosest,
            dnormal,
        }
    }
}
