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
//! direction, a degenerate face, a vertex whose faces form more than one fan (a pinch), or a
//! pseudo-normal that nearly cancels (a fold). A query whose closest feature is unreliable, or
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
//! on the six YCB scans (16384 faces each) at most 4 faces, 8 welded edges and 8 welded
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
//! [`ObjectSdf::from_cloud`] answers the same queries from an oriented point cloud's implicit
//! surface instead of a mesh ([`super::cloud_sdf`]): the backend is chosen at construction,
//! and every caller (contacts, collision, certification) works unchanged.

use super::cloud_sdf::CloudSurface;
use super::mesh::{Mesh, MeshDefect};
use super::topology::{edge_faces, weld_map};
use crate::math::{point_from_glam, to_glam, vec_from_glam, GVec, Point3, Real, Vec3};
use parry3d_f64::query::PointQueryWithLocation;
use parry3d_f64::shape::{TriMesh, TrianglePointLocation};
use std::f64::consts::{PI, TAU};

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
    fn nan() -> Self {
        Self {
            distance: Real::NAN,
            closest: Point3::new(Real::NAN, Real::NAN, Real::NAN),
            normal: Vec3::new(Real::NAN, Real::NAN, Real::NAN),
        }
    }
}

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

/// Counts of the features whose sign falls back to the winding number.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DefectCounts {
    /// Faces that are degenerate or touch an inconsistently oriented edge.
    pub faces: usize,
    /// Welded edges that are boundary, non-manifold, inconsistent, folded or touch a
    /// degenerate face.
    pub edges: usize,
    /// Welded vertices that touch an unreliable edge or a degenerate face, are pinched, or
    /// whose pseudo-normal cancels.
    pub vertices: usize,
}

/// The seven unit pseudo-normals of one triangle, indexed like [`feature_slot`]:
/// face, edges AB, BC, AC, vertices A, B, C. Bit `k` of `unreliable` flags slot `k`.
#[derive(Clone, Copy, Debug)]
struct FaceFeatures {
    normals: [GVec; 7],
    unreliable: u8,
}

/// The slot of a projection's feature in [`FaceFeatures`]. parry numbers a triangle's edges
/// 0 = AB, 1 = BC, 2 = AC.
#[inline]
fn feature_slot(loc: &TrianglePointLocation) -> usize {
    match *loc {
        TrianglePointLocation::OnFace(..) | TrianglePointLocation::OnSolid => 0,
        TrianglePointLocation::OnEdge(i, _) => 1 + i as usize,
        TrianglePointLocation::OnVertex(i) => 4 + i as usize,
    }
}

/// Local vertex pairs of parry's edges 0 = AB, 1 = BC, 2 = AC.
const EDGE_CORNERS: [(usize, usize); 3] = [(0, 1), (1, 2), (0, 2)];

/// Relative size of `|(b−a)×(c−a)|` against the squared longest edge below which a triangle
/// is degenerate (a corner angle under about 10⁻¹⁰ rad).
const DEGENERATE_SIN: Real = 1e-10;
/// A summed pseudo-normal shorter than this (for unit-length terms) is a fold.
const FOLD_NORM: Real = 1e-6;

/// Signed-distance oracle over one mesh.
///
/// Queries take `&self`, allocate nothing, and are safe to run from many threads.
#[derive(Clone, Debug)]
pub struct ObjectSdf {
    /// parry's mesh of the kept faces, triangle `i` = `kept[i]`; `None` without faces.
    trimesh: Option<TriMesh>,
    /// Per parry triangle.
    features: Vec<FaceFeatures>,
    /// Corners of every kept triangle, for the winding number.
    triangles: Vec<[GVec; 3]>,
    /// Below this distance a point is on the surface.
    surface_eps: Real,
    /// Above this distance the normal is `(p − c)/|p − c|`.
    normal_eps: Real,
    defects: DefectCounts,
    /// The point-cloud backend; when set, every query is answered from it (no mesh).
    cloud: Option<std::sync::Arc<CloudSurface>>,
}

impl ObjectSdf {
    /// Signed distance to an oriented point cloud's implicit surface (module docs).
    pub fn from_cloud(surface: CloudSurface) -> Self {
        Self {
            trimesh: None,
            features: Vec::new(),
            triangles: Vec::new(),
            surface_eps: 0.0,
            normal_eps: 0.0,
            defects: DefectCounts::default(),
            cloud: Some(std::sync::Arc::new(surface)),
        }
    }

    /// The cloud surface, when this field is built from a point cloud.
    pub fn cloud(&self) -> Option<&CloudSurface> {
        self.cloud.as_deref()
    }

    /// Builds the acceleration structures for `mesh`.
    ///
    /// Faces with an out-of-range index or a non-finite corner are left out (with a warning);
    /// use [`ObjectSdf::try_new`] to reject such meshes. Without any face left, every query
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

    /// Like [`ObjectSdf::new`], but rejects a mesh that fails [`Mesh::check_structure`]: empty,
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
            triangles,
            surface_eps: 1e-12 * scale,
            normal_eps: 1e-10 * scale,
            defects,
            cloud: None,
        }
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

    /// Like [`ObjectSdf::query`], but `None` when the surface is farther than `max_distance`
    /// from `p` (or `p` is not finite). The BVH search is cut off at `max_distance`, so far
    /// points cost only a few box tests.
    pub fn query_with_max_distance(&self, p: &Point3, max_distance: Real) -> Option<SdfQuery> {
        if let Some(cloud) = &self.cloud {
            return cloud.query_with_max_distance(p, max_distance);
        }
        let q = to_glam(p);
        if !q.is_finite() {
            return None;
        }
        let tm = self.trimesh.as_ref()?;
        let (proj, (tri, loc)) =
            tm.project_local_point_and_get_location_with_max_dist(q, false, max_distance)?;
        Some(self.finish(q, proj.point, tri, &loc).0)
    }

    /// [`ObjectSdf::query`] together with the test that decided the sign.
    pub fn query_traced(&self, p: &Point3) -> (SdfQuery, SignSource) {
        if let Some(cloud) = &self.cloud {
            return (cloud.query(p), SignSource::Cloud);
        }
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
    fn finish(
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
                let inside = self.winding_number_glam(q) > 0.5;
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
    /// closed, outward surface, in between across holes. Exact, O(faces). For a point cloud:
    /// 1 where the signed distance is negative, else 0.
    pub fn winding_number(&self, p: &Point3) -> Real {
        if let Some(cloud) = &self.cloud {
            return if cloud.query(p).distance < 0.0 {
                1.0
            } else {
                0.0
            };
        }
        self.winding_number_glam(to_glam(p))
    }

    fn winding_number_glam(&self, q: GVec) -> Real {
        let mut total = 0.0;
        for t in &self.triangles {
            let (a, b, c) = (t[0] - q, t[1] - q, t[2] - q);
            let (la, lb, lc) = (a.length(), b.length(), c.length());
            let num = a.dot(b.cross(c));
            let den = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la;
            total += num.atan2(den);
        }
        // Ω = 2·atan2(num, den); w = ΣΩ / 4π.
        total / TAU
    }
}

/// Finds `x`'s representative with path halving.
fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        let up = parent[parent[x as usize] as usize];
        parent[x as usize] = up;
        x = up;
    }
    x
}

/// Angle-weighted pseudo-normals and unreliable flags for every face of `mesh` (see the
/// module documentation).
fn pseudo_normals(mesh: &Mesh) -> (Vec<FaceFeatures>, DefectCounts) {
    let weld = weld_map(mesh);
    let edges = edge_faces(mesh, &weld);
    let nf = mesh.faces.len();
    let nv = mesh.vertices.len();
    let wf: Vec<[u32; 3]> = mesh
        .faces
        .iter()
        .map(|f| f.map(|v| weld[v as usize]))
        .collect();

    let mut face_n = vec![GVec::ZERO; nf];
    let mut degenerate = vec![false; nf];
    for f in 0..nf {
        let [a, b, c] = mesh.triangle(f).map(|p| to_glam(&p));
        let cross = (b - a).cross(c - a);
        let lmax2 = (b - a)
            .length_squared()
            .max((c - b).length_squared())
            .max((a - c).length_squared());
        let w = wf[f];
        degenerate[f] = w[0] == w[1]
            || w[1] == w[2]
            || w[0] == w[2]
            || cross.length() <= DEGENERATE_SIN * lmax2;
        if !degenerate[f] {
            face_n[f] = cross.normalize();
        }
    }

    let mut face_bad = degenerate.clone();
    let mut vert_bad = vec![false; nv];
    let mut vert_sum = vec![GVec::ZERO; nv];
    for f in 0..nf {
        if degenerate[f] {
            wf[f].iter().for_each(|&v| vert_bad[v as usize] = true);
            continue;
        }
        let [a, b, c] = mesh.triangle(f).map(|p| to_glam(&p));
        let corners = [(a, b, c), (b, c, a), (c, a, b)];
        for (k, (o, u, v)) in corners.into_iter().enumerate() {
            let (eu, ev) = (u - o, v - o);
            let angle = eu.cross(ev).length().atan2(eu.dot(ev));
            vert_sum[wf[f][k] as usize] += angle * face_n[f];
        }
    }

    // Corners `3f + k` joined across manifold edges: one class per fan around a vertex.
    let mut parent: Vec<u32> = (0..3 * nf as u32).collect();
    let corner =
        |f: u32, v: u32| 3 * f + wf[f as usize].iter().position(|&w| w == v).unwrap_or(0) as u32;
    let mut edge_info: std::collections::HashMap<(u32, u32), (GVec, bool)> =
        std::collections::HashMap::with_capacity(edges.len());
    for (&(lo, hi), uses) in &edges {
        let mut sum = GVec::ZERO;
        let mut bad = uses.len() != 2;
        for &(f, _) in uses {
            bad |= degenerate[f as usize];
            sum += PI * face_n[f as usize];
        }
        if uses.len() == 2 && uses[0].1 == uses[1].1 {
            bad = true;
            uses.iter().for_each(|&(f, _)| face_bad[f as usize] = true);
        }
        bad |= sum.length() <= FOLD_NORM * PI;
        if bad {
            vert_bad[lo as usize] = true;
            vert_bad[hi as usize] = true;
        } else {
            let (f0, f1) = (uses[0].0, uses[1].0);
            for v in [lo, hi] {
                let (r0, r1) = (
                    find(&mut parent, corner(f0, v)),
                    find(&mut parent, corner(f1, v)),
                );
                parent[r0 as usize] = r1;
            }
        }
        edge_info.insert((lo, hi), (sum.normalize_or_zero(), bad));
    }
    let mut fan = vec![u32::MAX; nv];
    for (f, w) in wf.iter().enumerate() {
        for (k, &v) in w.iter().enumerate() {
            let v = v as usize;
            let root = find(&mut parent, (3 * f + k) as u32);
            if fan[v] == u32::MAX {
                fan[v] = root;
            } else if fan[v] != root {
                vert_bad[v] = true;
            }
        }
    }
    let mut vert_n = vec![GVec::ZERO; nv];
    for v in 0..nv {
        if vert_sum[v].length() <= FOLD_NORM {
            vert_bad[v] = true;
        }
        vert_n[v] = vert_sum[v].normalize_or_zero();
    }

    let mut features = Vec::with_capacity(nf);
    for f in 0..nf {
        let w = wf[f];
        let mut normals = [GVec::ZERO; 7];
        let mut unreliable = 0u8;
        normals[0] = face_n[f];
        if face_bad[f] {
            unreliable |= 1;
        }
        for (i, &(s, t)) in EDGE_CORNERS.iter().enumerate() {
            let key = (w[s].min(w[t]), w[s].max(w[t]));
            let (n, bad) = edge_info.get(&key).copied().unwrap_or((GVec::ZERO, true));
            normals[1 + i] = n;
            if bad {
                unreliable |= 1 << (1 + i);
            }
        }
        for k in 0..3 {
            normals[4 + k] = vert_n[w[k] as usize];
            if vert_bad[w[k] as usize] {
                unreliable |= 1 << (4 + k);
            }
        }
        // Every feature of a triangle that touches a defect is distrusted: near a pinch or a
        // fold a face's own normal can face the wrong sheet (seen on the f32-rounded mustard
        // scan, where a point 0.3 mm off a four-face edge projected onto a neighbouring face).
        if unreliable != 0 {
            unreliable = 0x7f;
        }
        // A feature without a direction borrows one for the on-surface normal; its sign
        // already comes from the winding number (it is flagged).
        let fallback = [
            normals[0], normals[4], normals[5], normals[6], normals[1], normals[2], normals[3],
        ]
        .into_iter()
        .find(|n| *n != GVec::ZERO)
        .unwrap_or(GVec::Z);
        for n in &mut normals {
            if *n == GVec::ZERO {
                *n = fallback;
            }
        }
        features.push(FaceFeatures {
            normals,
            unreliable,
        });
    }

    let mut counted = vec![false; nv];
    let mut defects = DefectCounts {
        faces: face_bad.iter().filter(|&&b| b).count(),
        edges: edge_info.values().filter(|e| e.1).count(),
        vertices: 0,
    };
    for w in &wf {
        for &v in w {
            if vert_bad[v as usize] && !counted[v as usize] {
                counted[v as usize] = true;
                defects.vertices += 1;
            }
        }
    }
    (features, defects)
}

use crate::math::Mat3;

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
    /// The plain query, equal to [`ObjectSdf::query`].
    pub query: SdfQuery,
    /// The feature the closest point lies on.
    pub feature: ClosestFeature,
    /// ∂closest/∂p.
    pub dclosest: Mat3,
    /// ∂normal/∂p.
    pub dnormal: Mat3,
}

impl ObjectSdf {
    /// [`ObjectSdf::query`] with ∂c/∂p and ∂n̂/∂p from the closest feature's local geometry.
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
    ///
    /// For a point cloud the surface is smooth: the feature is always
    /// [`ClosestFeature::Face`] and the derivatives carry its curvature
    /// ([`CloudSurface::query_with_jacobian`]).
    pub fn query_with_jacobian(&self, p: &Point3) -> SdfJacobian {
        if let Some(cloud) = &self.cloud {
            let j = cloud.query_with_jacobian(p);
            return SdfJacobian {
                query: j.query,
                feature: ClosestFeature::Face,
                dclosest: j.dclosest,
                dnormal: j.dnormal,
            };
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::primitives::{box_mesh, tetra};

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
