//! Closed, outward-oriented primitive meshes: boxes, cylinders and solids of revolution.
//!
//! These are the built-in stand-ins for the YCB scans (true dimensions, no texture) and the
//! analytic test shapes. Every mesh is watertight and manifold by construction.

use super::mesh::Mesh;
use crate::math::{Point3, Real};
use std::f64::consts::TAU;

/// A box centred at the origin with half-extents `h`, 12 triangles.
pub fn box_mesh(source: &str, h: [Real; 3]) -> Mesh {
    let [x, y, z] = h;
    let vertices = (0..8)
        .map(|i| {
            Point3::new(
                if i & 1 == 0 { -x } else { x },
                if i & 2 == 0 { -y } else { y },
                if i & 4 == 0 { -z } else { z },
            )
        })
        .collect();
    // Each quad listed counter-clockwise seen from outside.
    let quads = [
        [0, 2, 3, 1], // −z
        [4, 5, 7, 6], // +z
        [0, 1, 5, 4], // −y
        [2, 6, 7, 3], // +y
        [0, 4, 6, 2], // −x
        [1, 3, 7, 5], // +x
    ];
    let faces = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    Mesh::new(source, vertices, faces)
}

/// A solid of revolution about +z from a profile of `(radius, z)` pairs, ordered by
/// increasing z, with `segments` around. The ends are closed by a centre vertex, so a
/// first or last radius of zero gives a pointed end.
pub fn revolve(source: &str, profile: &[(Real, Real)], segments: usize) -> Mesh {
    let elliptic: Vec<(Real, Real, Real)> = profile.iter().map(|&(r, z)| (r, r, z)).collect();
    revolve_elliptic(source, &elliptic, segments)
}

/// Like [`revolve`] but each ring is an ellipse: a profile of `(half_x, half_y, z)` triples,
/// ordered by increasing z. Flat bottles and cans (elliptical cross-sections) need this; an
/// anisotropic scale of a round solid would also flatten a round cap.
///
/// # Panics
/// With fewer than 2 profile points or 3 segments: the built-in shapes never do that.
pub fn revolve_elliptic(source: &str, profile: &[(Real, Real, Real)], segments: usize) -> Mesh {
    assert!(
        profile.len() >= 2 && segments >= 3,
        "revolve needs ≥2 profile points and ≥3 segments"
    );
    let rings: Vec<Vec<Point3>> = profile
        .iter()
        .map(|&(rx, ry, z)| {
            (0..segments)
                .map(|k| {
                    let a = TAU * k as Real / segments as Real;
                    // `+ 0.0` turns −0.0 into +0.0, so zero-radius rings weld by exact bits.
                    Point3::new(rx * a.cos() + 0.0, ry * a.sin() + 0.0, z)
                })
                .collect()
        })
        .collect();
    let bottom = Point3::new(0.0, 0.0, profile[0].2);
    let top = Point3::new(0.0, 0.0, profile[profile.len() - 1].2);
    loft(source, &rings, bottom, top)
}

/// A closed tube through `rings` of equal length, closed by the centre vertices `first` (before
/// the first ring) and `last` (after the last). Each ring must run counter-clockwise seen from
/// `last`'s side, i.e. around the direction of travel from ring to ring; then the normals point
/// outward. Rings whose points coincide exactly (a pointed end) are welded away.
///
/// # Panics
/// With fewer than 2 rings, fewer than 3 points per ring, or rings of different lengths.
pub fn loft(source: &str, rings: &[Vec<Point3>], first: Point3, last: Point3) -> Mesh {
    let n = rings.first().map_or(0, Vec::len);
    assert!(
        rings.len() >= 2 && n >= 3 && rings.iter().all(|r| r.len() == n),
        "loft needs ≥2 rings of the same ≥3 points"
    );
    let mut vertices: Vec<Point3> = rings.iter().flatten().copied().collect();
    let bottom = vertices.len() as u32;
    vertices.push(first);
    let top = vertices.len() as u32;
    vertices.push(last);
    let idx = |ring: usize, k: usize| (ring * n + k % n) as u32;
    let mut faces = Vec::new();
    for ring in 0..rings.len() - 1 {
        for k in 0..n {
            let (a, b) = (idx(ring, k), idx(ring, k + 1));
            let (c, d) = (idx(ring + 1, k + 1), idx(ring + 1, k));
            faces.push([a, b, c]);
            faces.push([a, c, d]);
        }
    }
    let end = rings.len() - 1;
    for k in 0..n {
        faces.push([bottom, idx(0, k + 1), idx(0, k)]);
        faces.push([top, idx(end, k), idx(end, k + 1)]);
    }
    let mut mesh = Mesh::new(source, vertices, faces);
    drop_degenerate_rings(&mut mesh);
    mesh
}

/// A cylinder of `radius` and `height` along z, centred at the origin.
pub fn cylinder_mesh(source: &str, radius: Real, height: Real, segments: usize) -> Mesh {
    revolve(
        source,
        &[(radius, -0.5 * height), (radius, 0.5 * height)],
        segments,
    )
}

/// An icosphere-free UV sphere of `radius`, `segments` around and `segments / 2` rings.
pub fn sphere_mesh(source: &str, radius: Real, segments: usize) -> Mesh {
    let rings = (segments / 2).max(2);
    let profile: Vec<(Real, Real)> = (1..rings)
        .map(|i| {
            let t = std::f64::consts::PI * i as Real / rings as Real;
            (radius * t.sin(), -radius * t.cos())
        })
        .collect();
    let mut full = vec![(0.0, -radius)];
    full.extend(profile);
    full.push((0.0, radius));
    revolve(source, &full, segments)
}

/// A regular tetrahedron of edge `a` centred on the origin, faces wound outward: resting on a
/// face, every upper face rises 1/3 (its normal's z) and contacts on them balance only from
/// μ = 1/(2√2) ([`crate::wrench::balance`]).
pub fn regular_tetrahedron(source: &str, a: Real) -> Mesh {
    let s = a / (2.0 * Real::sqrt(2.0));
    let v = vec![
        Point3::new(s, s, s),
        Point3::new(s, -s, -s),
        Point3::new(-s, s, -s),
        Point3::new(-s, -s, s),
    ];
    let mut faces = vec![[0u32, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]];
    for f in &mut faces {
        let [a, b, c] = f.map(|i| v[i as usize]);
        if (b - a)
            .cross(&(c - a))
            .dot(&(a.coords + b.coords + c.coords))
            < 0.0
        {
            f.swap(1, 2);
        }
    }
    Mesh::new(source, v, faces)
}

/// The tetrahedron on the origin and the three unit axes, outward, source `tetra`: the
/// smallest closed mesh, for unit tests.
#[cfg(test)]
pub(crate) fn tetra() -> Mesh {
    let v = vec![
        Point3::new(0.0, 0.0, 0.0),
        Point3::new(1.0, 0.0, 0.0),
        Point3::new(0.0, 1.0, 0.0),
        Point3::new(0.0, 0.0, 1.0),
    ];
    Mesh::new("tetra", v, vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
}

/// Collapses zero-radius rings (pointed ends) so that no triangle is degenerate.
fn drop_degenerate_rings(mesh: &mut Mesh) {
    let weld = super::topology::weld_map(mesh);
    mesh.faces = mesh
        .faces
        .iter()
        .map(|f| f.map(|v| weld[v as usize]))
        .filter(|f| f[0] != f[1] && f[1] != f[2] && f[0] != f[2])
        .collect();
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::topology::analyze;

    #[test]
    fn box_is_closed_with_exact_volume() {
        let m = box_mesh("b", [0.05, 0.1, 0.2]);
        assert!(analyze(&m).is_watertight_manifold());
        assert!((m.volume() - 0.1 * 0.2 * 0.4).abs() < 1e-12);
        assert!((m.area() - 2.0 * (0.1 * 0.2 + 0.1 * 0.4 + 0.2 * 0.4)).abs() < 1e-12);
    }

    #[test]
    fn cylinder_volume_converges_to_pi_r2_h() {
        let m = cylinder_mesh("c", 0.03, 0.1, 256);
        let r = analyze(&m);
        assert!(r.is_watertight_manifold(), "{r:?}");
        let exact = std::f64::consts::PI * 0.03 * 0.03 * 0.1;
        assert!(((m.volume() - exact) / exact).abs() < 1e-3);
        assert!(m.volume() > 0.0, "outward orientation");
    }

    #[test]
    fn sphere_is_closed_and_outward() {
        let m = sphere_mesh("s", 0.05, 64);
        let r = analyze(&m);
        assert!(r.is_watertight_manifold(), "{r:?}");
        assert_eq!(r.degenerate_faces, 0);
        let exact = 4.0 / 3.0 * std::f64::consts::PI * 0.05f64.powi(3);
        assert!(((m.volume() - exact) / exact).abs() < 1e-2);
    }
}
