//! Edge topology of a triangle mesh: holes, non-manifold edges, orientation, degenerate faces.
//!
//! Vertices are first welded by exact position, so that the UV seams of textured scans (the
//! same position stored twice) do not show up as holes.

use super::mesh::Mesh;
use std::collections::HashMap;

/// What [`analyze`] found. A closed, manifold, consistently oriented mesh has every count zero.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct TopologyReport {
    /// Edges used by exactly one triangle (the rims of holes).
    pub boundary_edges: usize,
    /// Edges used by three or more triangles.
    pub non_manifold_edges: usize,
    /// Edges whose two triangles traverse them in the same direction (flipped neighbours).
    pub inconsistent_edges: usize,
    /// Triangles with (near) zero area or a repeated vertex.
    pub degenerate_faces: usize,
}

impl TopologyReport {
    /// True when the mesh bounds a solid without ambiguity.
    pub fn is_watertight_manifold(&self) -> bool {
        self.boundary_edges == 0 && self.non_manifold_edges == 0 && self.inconsistent_edges == 0
    }
}

/// Maps each vertex to a representative of its exact position.
pub fn weld_map(mesh: &Mesh) -> Vec<u32> {
    let mut first: HashMap<[u64; 3], u32> = HashMap::with_capacity(mesh.vertices.len());
    mesh.vertices
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let key = [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
            *first.entry(key).or_insert(i as u32)
        })
        .collect()
}

/// Per undirected welded edge `(lo, hi)`: the triangles using it, and the direction each
/// traverses it (`true` when it goes lo → hi).
pub fn edge_faces(mesh: &Mesh, weld: &[u32]) -> HashMap<(u32, u32), Vec<(u32, bool)>> {
    let mut edges: HashMap<(u32, u32), Vec<(u32, bool)>> =
        HashMap::with_capacity(mesh.faces.len() * 3 / 2);
    for (f, face) in mesh.faces.iter().enumerate() {
        let w = face.map(|v| weld[v as usize]);
        for k in 0..3 {
            let (a, b) = (w[k], w[(k + 1) % 3]);
            if a == b {
                continue;
            }
            let key = (a.min(b), a.max(b));
            edges.entry(key).or_default().push((f as u32, a < b));
        }
    }
    edges
}

/// True when every welded edge is traversed as often in one direction as in the other: the
/// triangles form a 2-cycle with no boundary, so the winding number is an integer off the
/// surface and the inside is well defined. Looser than
/// [`TopologyReport::is_watertight_manifold`]: a degenerate sliver or a face folded onto an
/// edge (a scan's T-junction) makes an edge non-manifold but cancels along it.
pub fn is_boundary_free(mesh: &Mesh) -> bool {
    let weld = weld_map(mesh);
    !mesh.faces.is_empty()
        && edge_faces(mesh, &weld).values().all(|uses| {
            let forward = uses.iter().filter(|u| u.1).count();
            2 * forward == uses.len()
        })
}

/// Counts the topology defects of `mesh`.
pub fn analyze(mesh: &Mesh) -> TopologyReport {
    let weld = weld_map(mesh);
    let edges = edge_faces(mesh, &weld);
    let mut report = TopologyReport::default();
    for uses in edges.values() {
        match uses.len() {
            1 => report.boundary_edges += 1,
            2 => {
                if uses[0].1 == uses[1].1 {
                    report.inconsistent_edges += 1;
                }
            }
            _ => report.non_manifold_edges += 1,
        }
    }
    let scale = mesh.aabb().map(|(lo, hi)| (hi - lo).norm()).unwrap_or(0.0);
    let area_eps = 1e-14 * scale * scale;
    report.degenerate_faces = mesh
        .faces
        .iter()
        .enumerate()
        .filter(|(f, face)| {
            let w = face.map(|v| weld[v as usize]);
            w[0] == w[1] || w[1] == w[2] || w[0] == w[2] || mesh.face_cross(*f).norm() <= area_eps
        })
        .count();
    report
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::primitives::tetra;

    #[test]
    fn closed_tetrahedron_is_clean() {
        let m = tetra();
        assert_eq!(analyze(&m), TopologyReport::default());
        assert!((m.volume() - 1.0 / 6.0).abs() < 1e-12);
    }

    #[test]
    fn boundary_free_allows_a_folded_face_but_not_a_hole_or_a_flip() {
        let m = tetra();
        assert!(is_boundary_free(&m));
        // A face folded onto edge 0–1 (vertex 1 repeated) traverses 0→1 and 1→0: cancels.
        let mut folded = tetra();
        folded.faces.push([0, 1, 1]);
        assert!(analyze(&folded).non_manifold_edges > 0);
        assert!(is_boundary_free(&folded));
        let mut open = tetra();
        open.faces.pop();
        assert!(!is_boundary_free(&open));
        let mut flipped = tetra();
        flipped.faces[0].swap(1, 2);
        assert!(!is_boundary_free(&flipped));
        let mut empty = tetra();
        empty.faces.clear();
        assert!(!is_boundary_free(&empty));
    }

    #[test]
    fn hole_flip_and_seam_are_told_apart() {
        let mut open = tetra();
        open.faces.pop();
        let r = analyze(&open);
        assert_eq!(r.boundary_edges, 3);

        let mut flipped = tetra();
        flipped.faces[3] = [1, 3, 2];
        assert_eq!(analyze(&flipped).inconsistent_edges, 3);

        // A seam: vertex 3 duplicated at the same position is welded, not a hole.
        let mut seam = tetra();
        seam.vertices.push(seam.vertices[3]);
        seam.faces[3] = [1, 2, 4];
        assert!(analyze(&seam).is_watertight_manifold());
    }
}
