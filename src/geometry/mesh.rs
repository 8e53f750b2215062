//! Triangle meshes: the in-memory type, loading from OBJ / STL / PLY, and validation.
//!
//! A [`Mesh`] is an indexed triangle list in metres, counter-clockwise seen from outside
//! (outward normals by the right-hand rule). Loading validates what a planner relies on:
//! non-empty, finite, indices in range, sane units. Topology defects (holes, non-manifold
//! edges, degenerate triangles) are reported in a [`TopologyReport`](super::topology::TopologyReport) and logged as a warning
//! naming the mesh; signed distance stays robust on such meshes (see `sdf`).
//!
//! [`Mesh::check_structure`] is the one structural check (non-empty, finite, indices in range)
//! that loading, signed distance and sampling share; each wraps its [`MeshDefect`].

use crate::math::{Point3, Real, Vec3};

/// A structural defect that makes a mesh unusable: found by [`Mesh::check_structure`]. Every
/// message names the mesh, the vertex or face at fault, and how to fix it.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MeshDefect {
    /// The mesh has no vertices or no triangles.
    #[error("{mesh}: mesh is empty ({vertices} vertices, {faces} triangles); export the object's surface with its faces")]
    Empty {
        /// The mesh source.
        mesh: String,
        /// Vertex count.
        vertices: usize,
        /// Triangle count.
        faces: usize,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error("{mesh}: vertex {vertex} has non-finite {axis} coordinate {value}; repair or remove that vertex")]
    NonFinite {
        /// The mesh source.
        mesh: String,
        /// Index of the vertex (0-based, in the loaded mesh: for OBJ that is tobj's order of
        /// first use by a face, which matches the file when faces use vertices in order).
        vertex: usize,
        /// `x`, `y` or `z`.
        axis: char,
        /// The offending value.
        value: Real,
    },
    /// A triangle refers to a vertex that does not exist.
    #[error("{mesh}: face {face} refers to vertex {index} but the mesh has {count} vertices; repair the face list")]
    IndexOutOfRange {
        /// The mesh source.
        mesh: String,
        /// Index of the face (0-based, in the file's face order).
        face: usize,
        /// The offending vertex index (negative only as read from a file).
        index: i64,
        /// Number of vertices.
        count: usize,
    },
}

/// An indexed triangle mesh in metres.
#[derive(Clone, Debug)]
pub struct Mesh {
    /// Where the mesh came from: a file path or `builtin:<name>`.
    pub source: String,
    /// Vertex positions.
    pub vertices: Vec<Point3>,
    /// Triangles as vertex indices, counter-clockwise seen from outside.
    pub faces: Vec<[u32; 3]>,
}

impl Mesh {
    /// Builds a mesh from its parts without validating it.
    pub fn new(source: impl Into<String>, vertices: Vec<Point3>, faces: Vec<[u32; 3]>) -> Self {
        Self {
            source: source.into(),
            vertices,
            faces,
        }
    }

    /// Checks what every consumer of a mesh relies on, in this order: at least one vertex and
    /// one triangle, every coordinate finite, every face index in range. Reports the first
    /// defect found.
    pub fn check_structure(&self) -> Result<(), MeshDefect> {
        let mesh = || self.source.clone();
        if self.vertices.is_empty() || self.faces.is_empty() {
            return Err(MeshDefect::Empty {
                mesh: mesh(),
                vertices: self.vertices.len(),
                faces: self.faces.len(),
            });
        }
        for (vertex, p) in self.vertices.iter().enumerate() {
            for (axis, &value) in ['x', 'y', 'z'].into_iter().zip(p.coords.iter()) {
                if !value.is_finite() {
                    return Err(MeshDefect::NonFinite {
                        mesh: mesh(),
                        vertex,
                        axis,
                        value,
                    });
                }
            }
        }
        let count = self.vertices.len();
        for (face, f) in self.faces.iter().enumerate() {
            if let Some(&index) = f.iter().find(|&&i| i as usize >= count) {
                return Err(MeshDefect::IndexOutOfRange {
                    mesh: mesh(),
                    face,
                    index: i64::from(index),
                    count,
                });
            }
        }
        Ok(())
    }

    /// The three corners of triangle `f`.
    #[inline]
    pub fn triangle(&self, f: usize) -> [Point3; 3] {
        let [a, b, c] = self.faces[f];
        [
            self.vertices[a as usize],
            self.vertices[b as usize],
            self.vertices[c as usize],
        ]
    }

    /// Area-weighted normal `(b − a) × (c − a)` of triangle `f`: twice its area in length.
    #[inline]
    pub fn face_cross(&self, f: usize) -> Vec3 {
        let [a, b, c] = self.triangle(f);
        (b - a).cross(&(c - a))
    }

    /// Axis-aligned bounding box `(min, max)`; `None` for a mesh without vertices.
    pub fn aabb(&self) -> Option<(Point3, Point3)> {
        let first = *self.vertices.first()?;
        Some(
            self.vertices
                .iter()
                .fold((first, first), |(lo, hi), p| (lo.inf(p), hi.sup(p))),
        )
    }

    /// Total surface area in m².
    pub fn area(&self) -> Real {
        (0..self.faces.len())
            .map(|f| 0.5 * self.face_cross(f).norm())
            .sum()
    }

    /// Enclosed volume in m³ by the divergence theorem (exact for a closed, outward mesh).
    pub fn volume(&self) -> Real {
        (0..self.faces.len())
            .map(|f| {
                let [a, b, c] = self.triangle(f);
                a.coords.dot(&b.coords.cross(&c.coords)) / 6.0
            })
            .sum()
    }

    /// Centre of mass of the enclosed solid at uniform density (signed tetrahedra about the
    /// origin). Falls back to the area-weighted surface centroid when the volume is tiny, as
    /// for an open or inconsistently oriented mesh.
    pub fn center_of_mass(&self) -> Point3 {
        let mut vol = 0.0;
        let mut acc = Vec3::zeros();
        for f in 0..self.faces.len() {
            let [a, b, c] = self.triangle(f);
            let v = a.coords.dot(&b.coords.cross(&c.coords)) / 6.0;
            vol += v;
            acc += v * (a.coords + b.coords + c.coords) / 4.0;
        }
        let area = self.area();
        if area > 0.0 && vol.abs() > 1e-6 * area.powf(1.5) {
            return Point3::from(acc / vol);
        }
        self.surface_centroid()
    }

    /// Area-weighted centroid of the surface.
    pub fn surface_centroid(&self) -> Point3 {
        let mut total = 0.0;
        let mut acc = Vec3::zeros();
        for f in 0..self.faces.len() {
            let [a, b, c] = self.triangle(f);
            let w = 0.5 * self.face_cross(f).norm();
            total += w;
            acc += w * (a.coords + b.coords + c.coords) / 3.0;
        }
        if total > 0.0 {
            Point3::from(acc / total)
        } else {
            Point3::origin()
        }
    }

    /// The mesh with every vertex mapped by `iso`.
    pub fn transformed(&self, iso: &crate::math::Iso3) -> Mesh {
        Mesh {
            source: self.source.clone(),
            vertices: self.vertices.iter().map(|p| iso * p).collect(),
            faces: self.faces.clone(),
        }
    }
}
