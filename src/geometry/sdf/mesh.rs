//! The mesh backend of [`super::ObjectSdf`]: exact closest points from parry's BVH, signs
//! from pseudo-normals with the winding number as fallback ([`super`] module docs).

use super::pseudo_normal::{feature_slot, pseudo_normals, DefectCounts, FaceFeatures};
use super::winding::{exact_half_angle, WindingTree};
use super::{SdfError, SignSource};
use crate::geometry::field::{SdfQuery, SignedDistanceField};
use crate::geometry::mesh::Mesh;
use crate::math::{point_from_glam, to_glam, vec_from_glam, GVec, Point3, Real};
use parry3d_f64::query::PointQueryWithLocation;
use parry3d_f64::shape::{TriMesh, TrianglePointLocation};
use std::f64::consts::TAU;
use std::sync::OnceLock;

/// Signed-distance oracle over one mesh.
///
/// Queries take `&self`, allocate nothing, and are safe to run from many threads.
#[derive(Clone, Debug)]
pub struct MeshSdf {
    /// parry's mesh of the kept faces, triangle `i` = `kept[i]`; `None` without faces.
    pub(super) trimesh: Option<TriMesh>,
    /// Per parry triangle.
    pub(super) features: Vec<FaceFeatures>,
    /// Corners of every kept triangle, for the winding number.
    pub(super) triangles: Vec<[GVec; 3]>,
    /// Their cluster tree, for the sign fallback's winding number; built at the first
    /// query that needs it (7.5 ms on a 16,384-face scan, about a sixth of `MeshSdf::new`),
    /// which a mesh without flagged features may never make.
    tree: OnceLock<WindingTree>,
    /// Below this distance a point is on the surface.
    surface_eps: Real,
    /// Above this distance the normal is `(p − c)/|p − c|`.
    pub(super) normal_eps: Real,
    defects: DefectCounts,
}

impl MeshSdf {
    /// Builds the acceleration structures for `mesh`.
    ///
    /// Faces with an out-of-range index or a non-finite corner are left out (with a warning);
    /// use [`MeshSdf::try_new`] to reject such meshes. Without any face left, every query
    /// answers `+∞` (nothing to be inside of).
    pub fn new(mesh: &Mesh) -> Self {
        let n = mesh.vertices.len();
        let keep: Vec<u32> = (0..mesh.faces.len() as u32)
            .filter(|&f| {
                mesh.faces[f as usize].iter().all(|&v| {
                    (v as usize) < n && mesh.vertices[v as usize].iter().all(|x| x.is_finite())
                })
            })
            .collect();
        if keep.len() < mesh.faces.len() {
            tracing::warn!(
                mesh = %mesh.source,
                dropped = mesh.faces.len() - keep.len(),
                "signed distance: faces with bad indices or non-finite corners left out"
            );
        }
        Self::build(mesh, &keep)
    }

    /// Like [`MeshSdf::new`], but rejects a mesh that fails [`Mesh::check_structure`]: empty,
    /// out-of-range indices or non-finite vertices.
    pub fn try_new(mesh: &Mesh) -> Result<Self, SdfError> {
        mesh.check_structure()?;
        let keep: Vec<u32> = (0..mesh.faces.len() as u32).collect();
        Ok(Self::build(mesh, &keep))
    }

    fn build(mesh: &Mesh, keep: &[u32]) -> Self {
        let sub = Mesh::new(
            mesh.source.clone(),
            mesh.vertices.clone(),
            keep.iter().map(|&f| mesh.faces[f as usize]).collect(),
        );
        let scale = sub
            .faces
            .iter()
            .flat_map(|f| f.iter().map(|&v| sub.vertices[v as usize]))
            .fold(None, |acc: Option<(Point3, Point3)>, p| {
                Some(acc.map_or((p, p), |(lo, hi)| (lo.inf(&p), hi.sup(&p))))
            })
            .map_or(0.0, |(lo, hi)| (hi - lo).norm());
        let (features, defects) = pseudo_normals(&sub);
        let triangles: Vec<[GVec; 3]> = (0..sub.faces.len())
            .map(|f| sub.triangle(f).map(|p| to_glam(&p)))
            .collect();
        let trimesh = if sub.faces.is_empty() {
            None
        } else {
            let verts = sub.vertices.iter().map(to_glam).collect();
            TriMesh::new(verts, sub.faces.clone()).ok()
        };
        Self {
            trimesh,
            features,
            tree: OnceLock::new(),
            triangles,
            surface_eps: 1e-12 * scale,
            normal_eps: 1e-10 * scale,
            defects,
        }
    }

    /// parry's mesh of the kept faces (`None` without faces), for neighbourhood queries on
    /// its BVH ([`crate::geometry::patch`]).
    pub(crate) fn trimesh(&self) -> Option<&TriMesh> {
        self.trimesh.as_ref()
    }

    /// How many faces, welded edges and welded vertices take their sign from the winding
    /// number.
    pub fn defects(&self) -> DefectCounts {
        self.defects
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

    /// Like [`MeshSdf::query`], but `None` when the surface is farther than `max_distance`
    /// from `p` (or `p` is not finite). The BVH search is cut off at `max_distance`, so far
    /// points cost only a few box tests.
    pub fn query_with_max_distance(&self, p: &Point3, max_distance: Real) -> Option<SdfQuery> {
        let q = to_glam(p);
        if !q.is_finite() {
            return None;
        }
        let tm = self.trimesh.as_ref()?;
        let (proj, (tri, loc)) =
            tm.project_local_point_and_get_location_with_max_dist(q, false, max_distance)?;
        Some(self.finish(q, proj.point, tri, &loc).0)
    }

    /// [`MeshSdf::query`] together with the test that decided the sign.
    pub fn query_traced(&self, p: &Point3) -> (SdfQuery, SignSource) {
        let q = to_glam(p);
        if !q.is_finite() {
            return (SdfQuery::nan(), SignSource::Surface);
        }
        let Some(tm) = self.trimesh.as_ref() else {
            let none = SdfQuery {
                distance: Real::INFINITY,
                ..SdfQuery::nan()
            };
            return (none, SignSource::Surface);
        };
        match tm.project_local_point_and_get_location_with_max_dist(q, false, Real::MAX) {
            Some((proj, (tri, loc))) => self.finish(q, proj.point, tri, &loc),
            None => (SdfQuery::nan(), SignSource::Surface),
        }
    }

    #[inline]
    pub(super) fn finish(
        &self,
        q: GVec,
        c: GVec,
        tri: u32,
        loc: &TrianglePointLocation,
    ) -> (SdfQuery, SignSource) {
        let diff = q - c;
        let dist = diff.length();
        let feat = &self.features[tri as usize];
        let k = feature_slot(loc);
        let pn = feat.normals[k];
        let (sign, source) = if dist <= self.surface_eps {
            (1.0, SignSource::Surface)
        } else {
            let dot = diff.dot(pn);
            let reliable = feat.unreliable & (1 << k) == 0;
            if reliable && dot.abs() > 1e-9 * dist {
                (if dot < 0.0 { -1.0 } else { 1.0 }, SignSource::PseudoNormal)
            } else {
                let inside = self.fast_winding_number_glam(q) > 0.5;
                (if inside { -1.0 } else { 1.0 }, SignSource::WindingNumber)
            }
        };
        let normal = if dist > self.normal_eps {
            diff * (sign / dist)
        } else {
            pn
        };
        let out = SdfQuery {
            distance: sign * dist,
            closest: point_from_glam(c),
            normal: vec_from_glam(normal),
        };
        (out, source)
    }

    /// The generalized winding number of the surface about `p`: 1 inside and 0 outside a
    /// closed, outward surface, in between across holes. Exact, O(faces).
    pub fn winding_number(&self, p: &Point3) -> Real {
        self.winding_number_glam(to_glam(p))
    }

    fn winding_number_glam(&self, q: GVec) -> Real {
        // Ω = 2·atan2(num, den); w = ΣΩ / 4π.
        self.triangles
            .iter()
            .map(|t| exact_half_angle(t, q))
            .sum::<Real>()
            / TAU
    }

    /// [`MeshSdf::winding_number`] by the cluster tree (`super::winding`): what the sign
    /// fallback reads, within 0.02 of the exact sum (0.013 measured on the scans), O(log faces).
    pub fn fast_winding_number(&self, p: &Point3) -> Real {
        self.fast_winding_number_glam(to_glam(p))
    }

    fn fast_winding_number_glam(&self, q: GVec) -> Real {
        self.tree
            .get_or_init(|| WindingTree::new(&self.triangles))
            .winding_number(&self.triangles, q)
    }
}

impl SignedDistanceField for MeshSdf {
    #[inline]
    fn query(&self, p: &Point3) -> SdfQuery {
        MeshSdf::query(self, p)
    }
}
