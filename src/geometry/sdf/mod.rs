//! Signed distance, closest point and outward normal of a triangle mesh.
//!
//! # What is computed
//!
//! For a query point `p` and a surface `S` (the union of the mesh's triangles),
//! `d(p) = ± min_{x∈S} |p − x|`, positive outside. The unsigned part and the closest point
//! `c` are exact (up to rounding): parry's bounding-volume hierarchy over the triangles finds
//! the nearest triangle, and the triangle's Voronoi regions say which of its features (face
//! interior, one of three edges, one of three vertices) `c` lies on.
//!
//! # Where the sign comes from
//!
//! *Angle-weighted pseudo-normals* (Bærentzen & Aanæs, 2005), computed at build time over the
//! mesh welded by exact vertex position (so that texture seams are not edges):
//!
//! * face `f`: its unit normal `n_f`;
//! * edge `e`: `Σ_{f∋e} π n_f` (the two faces' normals, each with the angle π);
//! * vertex `v`: `Σ_{f∋v} α_f(v) n_f`, with `α_f(v)` the corner angle of `f` at `v`.
//!
//! Degenerate triangles (a repeated welded vertex, or `|(b−a)×(c−a)| ≤ 10⁻¹⁰ ℓ²` with `ℓ` the
//! longest edge) carry no direction and are left out of every sum. On a closed, manifold,
//! consistently oriented surface, for the feature `c` lies on, `(p − c) · n > 0` exactly when
//! `p` is outside. That is one dot product per query.
//!
//! # Robustness on real scans
//!
//! The theorem needs a closed manifold around `c`. Every face, edge and vertex is flagged
//! *unreliable* at build time when its triangle touches a defect: a boundary edge (one face), a
//! non-manifold edge (three or more faces), an edge whose two faces traverse it in the same
//! direction, a degenerate face, a vertex whose faces form more than one fan (a pinch), a
//! pseudo-normal that nearly cancels, or an edge whose faces fold back over each other (their
//! normals turn by more than about 154°: a sliver whose pseudo-normal is the direction of a
//! near-cancelling sum). A query whose closest feature is unreliable, or
//! whose `(p − c) · n` is within rounding of zero, takes its sign from the *generalized
//! winding number* instead (Jacobson et al., 2013):
//!
//! `w(p) = (1/4π) Σ_f Ω_f(p)`, with the solid angle of triangle `(a, b, c)` seen from `p` by
//! Van Oosterom & Strackee: for `a, b, c` relative to `p`,
//! `tan(Ω/2) = a·(b×c) / (|a||b||c| + (a·b)|c| + (a·c)|b| + (b·c)|a|)`.
//!
//! `w` is 1 inside and 0 outside a closed surface, and degrades gracefully across holes
//! (a hole of solid angle `Ω_h` seen from `p` moves `w` by `Ω_h / 4π`), so `p` is inside when
//! `w > 1/2`. It costs O(faces) per query, paid only where the closest feature is flagged:
//! on the six YCB scans (16384 faces each) at most 4 faces, 8 welded edges and 10 welded
//! vertices are.
//!
//! # Normal
//!
//! Away from the surface (`|d| > 10⁻¹⁰ × bounding-box diagonal`) the normal is the exact
//! gradient of `d`, `sign · (p − c) / |p − c|`. At the surface, where that is undefined, it is
//! the unit pseudo-normal of the closest feature.
//!
//! Points within `10⁻¹² × diagonal` of the surface are reported with `d = +|p − c|`
//! without a sign test: the sign of a zero distance carries no information.
//!
//! # Point clouds
//!
//! [`ObjectSdf::Cloud`] answers the same queries from an oriented point cloud's implicit
//! surface instead of a mesh ([`crate::geometry::cloud::surface`]): the backend is chosen at
//! construction, and every caller (contacts, collision, certification) works unchanged.
//!
//! # Example
//!
//! A 10 × 8 × 6 cm box: a point 10 cm outside its +x face, and one 2 cm below its top face:
//!
//! ```
//! use dexgrasp::geometry::{primitives::box_mesh, sdf::ObjectSdf};
//! use dexgrasp::math::Point3;
//!
//! let sdf = ObjectSdf::new(&box_mesh("box", [0.05, 0.04, 0.03]));
//! let q = sdf.query(&Point3::new(0.15, 0.0, 0.0));
//! assert!((q.distance - 0.1).abs() < 1e-6);
//! assert!((q.normal.x - 1.0).abs() < 1e-6);
//! assert!((sdf.signed_distance(&Point3::new(0.0, 0.0, 0.01)) + 0.02).abs() < 1e-6);
//! ```

mod jacobian;
mod mesh;
mod pseudo_normal;
mod winding;

pub use jacobian::{ClosestFeature, SdfJacobian};
pub use mesh::MeshSdf;
pub use pseudo_normal::DefectCounts;

use super::cloud::CloudSurface;
use super::field::{SdfQuery, SignedDistanceField};
use super::mesh::{Mesh, MeshDefect};
use crate::math::{Point3, Real};
use std::sync::Arc;

/// Which test decided the sign of a query.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SignSource {
    /// The pseudo-normal of a reliable closest feature.
    PseudoNormal,
    /// The generalized winding number (closest feature near a defect, or an ambiguous dot).
    WindingNumber,
    /// The point lies on the surface (or there is none): no sign test was needed.
    Surface,
    /// A point cloud's implicit surface: the sign of `(p − c)·∇f(c)`.
    Cloud,
}

/// Why a mesh was rejected by [`ObjectSdf::try_new`].
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SdfError {
    /// The mesh is empty, has a non-finite vertex, or a face index out of range.
    #[error(transparent)]
    Structure(#[from] MeshDefect),
}

/// The signed distance of an object's surface: a mesh or an oriented point cloud.
///
/// Queries take `&self`, allocate nothing, and are safe to run from many threads. Both
/// backends are shared, so a clone is cheap.
#[derive(Clone, Debug)]
pub enum ObjectSdf {
    /// A triangle mesh: exact distance, pseudo-normal signs (module docs).
    Mesh(Arc<MeshSdf>),
    /// An oriented point cloud's implicit surface.
    Cloud(Arc<CloudSurface>),
}

impl ObjectSdf {
    /// Builds the acceleration structures for `mesh` ([`MeshSdf::new`]: faces with bad
    /// indices or non-finite corners are left out).
    pub fn new(mesh: &Mesh) -> Self {
        Self::Mesh(Arc::new(MeshSdf::new(mesh)))
    }

    /// Like [`ObjectSdf::new`], but rejects a mesh that fails [`Mesh::check_structure`]: empty,
    /// out-of-range indices or non-finite vertices.
    pub fn try_new(mesh: &Mesh) -> Result<Self, SdfError> {
        MeshSdf::try_new(mesh).map(|m| Self::Mesh(Arc::new(m)))
    }

    /// Signed distance to an oriented point cloud's implicit surface (module docs).
    pub fn from_cloud(surface: CloudSurface) -> Self {
        Self::Cloud(Arc::new(surface))
    }

    /// The cloud surface, when this field is built from a point cloud.
    pub fn cloud(&self) -> Option<&CloudSurface> {
        match self {
            Self::Cloud(cloud) => Some(cloud),
            Self::Mesh(_) => None,
        }
    }

    /// The mesh field, when this field is built from a mesh.
    pub fn mesh(&self) -> Option<&MeshSdf> {
        match self {
            Self::Mesh(mesh) => Some(mesh),
            Self::Cloud(_) => None,
        }
    }

    /// How many faces, welded edges and welded vertices take their sign from the winding
    /// number (none for a point cloud).
    pub fn defects(&self) -> DefectCounts {
        match self {
            Self::Mesh(mesh) => mesh.defects(),
            Self::Cloud(_) => DefectCounts::default(),
        }
    }

    /// Signed distance, closest point and outward normal at `p`.
    ///
    /// A non-finite `p` gives NaN in every field. A mesh without faces gives `+∞`.
    #[inline]
    pub fn query(&self, p: &Point3) -> SdfQuery {
        self.query_traced(p).0
    }

    /// Signed distance only.
    #[inline]
    pub fn signed_distance(&self, p: &Point3) -> Real {
        self.query(p).distance
    }

    /// Like [`ObjectSdf::query`], but `None` when the surface is farther than `max_distance`
    /// from `p` (or `p` is not finite); the search is cut off at `max_distance`.
    pub fn query_with_max_distance(&self, p: &Point3, max_distance: Real) -> Option<SdfQuery> {
        match self {
            Self::Mesh(mesh) => mesh.query_with_max_distance(p, max_distance),
            Self::Cloud(cloud) => cloud.query_with_max_distance(p, max_distance),
        }
    }

    /// [`ObjectSdf::query`] together with the test that decided the sign.
    pub fn query_traced(&self, p: &Point3) -> (SdfQuery, SignSource) {
        match self {
            Self::Mesh(mesh) => mesh.query_traced(p),
            Self::Cloud(cloud) => (cloud.query(p), SignSource::Cloud),
        }
    }

    /// The generalized winding number of the surface about `p` ([`MeshSdf::winding_number`]).
    /// For a point cloud: 1 where the signed distance is negative, else 0.
    pub fn winding_number(&self, p: &Point3) -> Real {
        match self {
            Self::Mesh(mesh) => mesh.winding_number(p),
            Self::Cloud(cloud) => {
                if cloud.query(p).distance < 0.0 {
                    1.0
                } else {
                    0.0
                }
            }
        }
    }
}

impl SignedDistanceField for ObjectSdf {
    #[inline]
    fn query(&self, p: &Point3) -> SdfQuery {
        ObjectSdf::query(self, p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::primitives::{box_mesh, tetra};
    use crate::math::Vec3;

    #[test]
    fn closed_tetrahedron_has_no_defects_and_right_signs() {
        let sdf = ObjectSdf::new(&tetra());
        assert_eq!(sdf.defects(), DefectCounts::default());
        let inside = Point3::new(0.1, 0.2, 0.3);
        let (q, src) = sdf.query_traced(&inside);
        assert_eq!(src, SignSource::PseudoNormal);
        assert!((q.distance + 0.1).abs() < 1e-12, "{q:?}");
        assert!(
            (q.normal - Vec3::new(-1.0, 0.0, 0.0)).norm() < 1e-12,
            "{q:?}"
        );
        // Beyond vertex (1,0,0): closest is the vertex itself.
        let q = sdf.query(&Point3::new(2.0, -0.5, -0.5));
        assert!((q.closest - Point3::new(1.0, 0.0, 0.0)).norm() < 1e-12);
        assert!((q.distance - (1.5f64).sqrt()).abs() < 1e-12);
        assert!((sdf.winding_number(&inside) - 1.0).abs() < 1e-12);
        assert!(sdf.winding_number(&Point3::new(3.0, 1.0, 2.0)).abs() < 1e-12);
    }

    #[test]
    fn open_box_falls_back_to_the_winding_number() {
        let mut m = box_mesh("open", [0.5, 0.5, 0.5]);
        m.faces.truncate(10);
        let sdf = ObjectSdf::new(&m);
        assert_eq!(sdf.defects().edges, 4);
        // In front of the missing +x side, nearest its rim.
        let p = Point3::new(0.55, 0.45, 0.0);
        let (q, src) = sdf.query_traced(&p);
        assert_eq!(src, SignSource::WindingNumber);
        assert!(q.distance > 0.0, "{q:?}");
        // Deep inside but nearest the open side: the winding number is about 1 − 1/6.
        let p = Point3::new(0.3, 0.0, 0.0);
        let w = sdf.winding_number(&p);
        assert!(w > 0.5 && w < 1.0, "{w}");
    }

    #[test]
    fn degenerate_face_is_flagged_not_fatal() {
        let mut m = tetra();
        // A sliver on the edge (0,1)–(1,0,0): a vertex at the edge's midpoint.
        m.vertices.push(Point3::new(0.5, 0.0, 0.0));
        m.faces.push([0, 4, 1]);
        let sdf = ObjectSdf::new(&m);
        assert!(sdf.defects().faces >= 1);
        let q = sdf.query(&Point3::new(0.5, -0.1, -0.1));
        assert!(q.distance > 0.0);
        assert!((q.normal.norm() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn nan_and_empty_do_not_panic() {
        let sdf = ObjectSdf::new(&tetra());
        let q = sdf.query(&Point3::new(Real::NAN, 0.0, 0.0));
        assert!(q.distance.is_nan());
        assert!(sdf
            .query_with_max_distance(&Point3::new(Real::INFINITY, 0.0, 0.0), 1.0)
            .is_none());
        let empty = Mesh::new("empty", vec![], vec![]);
        assert!(matches!(
            ObjectSdf::try_new(&empty),
            Err(SdfError::Structure(MeshDefect::Empty { .. }))
        ));
        let sdf = ObjectSdf::new(&empty);
        assert_eq!(sdf.signed_distance(&Point3::origin()), Real::INFINITY);
        let bad = Mesh::new("bad", vec![Point3::origin()], vec![[0, 1, 2]]);
        assert!(matches!(
            ObjectSdf::try_new(&bad),
            Err(SdfError::Structure(MeshDefect::IndexOutOfRange { .. }))
        ));
        assert_eq!(
            ObjectSdf::new(&bad).signed_distance(&Point3::origin()),
            Real::INFINITY
        );
    }

    #[test]
    fn is_shareable_across_threads() {
        fn check<T: Send + Sync>() {}
        check::<ObjectSdf>();
    }

    #[test]
    fn max_distance_cuts_off() {
        let sdf = ObjectSdf::new(&box_mesh("b", [0.1, 0.1, 0.1]));
        let p = Point3::new(0.5, 0.0, 0.0);
        assert!(sdf.query_with_max_distance(&p, 0.3).is_none());
        let q = sdf.query_with_max_distance(&p, 0.5).expect("within range");
        assert!((q.distance - 0.4).abs() < 1e-12);
    }
}
