//! Angle-weighted pseudo-normals of a welded mesh, and the features whose sign cannot be
//! trusted (the "Where the sign comes from" and "Robustness" parts of [`super`]'s docs).

use crate::geometry::mesh::Mesh;
use crate::geometry::topology::{edge_faces, weld_map};
use crate::math::{to_glam, GVec, Real};
use parry3d_f64::shape::TrianglePointLocation;
use std::f64::consts::PI;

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
pub(super) struct FaceFeatures {
    pub(super) normals: [GVec; 7],
    pub(super) unreliable: u8,
}

/// The slot of a projection's feature in [`FaceFeatures`]. parry numbers a triangle's edges
/// 0 = AB, 1 = BC, 2 = AC.
#[inline]
pub(super) fn feature_slot(loc: &TrianglePointLocation) -> usize {
    match *loc {
        TrianglePointLocation::OnFace(..) | TrianglePointLocation::OnSolid => 0,
        TrianglePointLocation::OnEdge(i, _) => 1 + i as usize,
        TrianglePointLocation::OnVertex(i) => 4 + i as usize,
    }
}

/// Local vertex pairs of parry's edges 0 = AB, 1 = BC, 2 = AC.
pub(super) const EDGE_CORNERS: [(usize, usize); 3] = [(0, 1), (1, 2), (0, 2)];

/// Relative size of `|(b−a)×(c−a)|` against the squared longest edge below which a triangle
/// is degenerate (a corner angle under about 10⁻¹⁰ rad).
const DEGENERATE_SIN: Real = 1e-10;
/// A summed pseudo-normal shorter than this (for unit-length terms) is a fold.
const FOLD_NORM: Real = 1e-6;
/// An edge whose two face normals have a dot product below this (they turn by more than
/// about 154°) folds one face back over the other. The shadow mesh of a single view held such
/// slivers where its front meets its walls (a sliver of 0.06 mm² against a face of 31 mm²,
/// normals at −0.999), and their edge's pseudo-normal, the direction of a near-cancelling
/// sum, gave points 22 mm above an ellipsoid's view the inside sign. Of the six YCB scans only
/// the potted meat can has such edges (six, between slivers of 0.0005–0.06 mm²), where the
/// pseudo-normals' sign and the winding number's agree.
const FOLD_COS: Real = -0.9;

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
/// [`super`] module documentation).
pub(super) fn pseudo_normals(mesh: &Mesh) -> (Vec<FaceFeatures>, DefectCounts) {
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
    let mut edge_info: std::collections::HashMap<(u32, u32), (GVec, bool, bool)> =
        std::collections::HashMap::with_capacity(edges.len());
    // Features of folds (FOLD_COS), distrusted alone: a fold is manifold, and distrusting
    // every feature of the triangles around it sent far more queries to the winding number,
    // O(faces) each (the shadow of a single view: minutes of grid build).
    let (mut fold_face, mut fold_vert) = (vec![false; nf], vec![false; nv]);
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
        let folded = match uses.as_slice() {
            &[(f0, _), (f1, _)] => face_n[f0 as usize].dot(face_n[f1 as usize]) < FOLD_COS,
            _ => false,
        };
        bad |= sum.length() <= FOLD_NORM * PI;
        if folded && !bad {
            uses.iter().for_each(|&(f, _)| fold_face[f as usize] = true);
            fold_vert[lo as usize] = true;
            fold_vert[hi as usize] = true;
        }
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
        edge_info.insert((lo, hi), (sum.normalize_or_zero(), bad, folded && !bad));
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
        let mut folds = u8::from(fold_face[f]);
        for (i, &(s, t)) in EDGE_CORNERS.iter().enumerate() {
            let key = (w[s].min(w[t]), w[s].max(w[t]));
            let (n, bad, folded) =
                edge_info
                    .get(&key)
                    .copied()
                    .unwrap_or((GVec::ZERO, true, false));
            normals[1 + i] = n;
            if bad {
                unreliable |= 1 << (1 + i);
            }
            if folded {
                folds |= 1 << (1 + i);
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
        for k in 0..3 {
            if fold_vert[w[k] as usize] {
                folds |= 1 << (4 + k);
            }
        }
        unreliable |= folds;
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
        faces: (0..nf).filter(|&f| face_bad[f] || fold_face[f]).count(),
        edges: edge_info.values().filter(|e| e.1 || e.2).count(),
        vertices: 0,
    };
    for w in &wf {
        for &v in w {
            let v_bad = vert_bad[v as usize] || fold_vert[v as usize];
            if v_bad && !counted[v as usize] {
                counted[v as usize] = true;
                defects.vertices += 1;
            }
        }
    }
    (features, defects)
}
