//! The convex hull the object rests on: distinct vertices, the solidity check, and the
//! hull's support function and solid angles ([`super`] module docs).

use super::RestPoseError;
use crate::geometry::mesh::Mesh;
use crate::math::{is_finite3, to_glam, vec_from_glam, Point3, Real, Vec3};
use parry3d_f64::transformation::try_convex_hull;
use std::collections::{HashMap, HashSet};

/// The mesh vertices without exact duplicates (quickhull rejects duplicates).
pub(super) fn distinct_points(mesh: &Mesh) -> Result<Vec<Vec3>, RestPoseError> {
    let mut seen = HashSet::with_capacity(mesh.vertices.len());
    let mut out = Vec::with_capacity(mesh.vertices.len());
    for p in &mesh.vertices {
        if !is_finite3(&p.coords) {
            return Err(RestPoseError::NonFinite("vertex"));
        }
        // `+ 0.0` folds −0 into +0 so that equal positions hash equal.
        let key = [p.x + 0.0, p.y + 0.0, p.z + 0.0].map(f64::to_bits);
        if seen.insert(key) {
            out.push(p.coords);
        }
    }
    if out.len() < 4 {
        return Err(RestPoseError::TooFewPoints(out.len()));
    }
    Ok(out)
}

/// Checks that the points span 3-D space and returns their extent along the first axis found.
pub(super) fn check_solid(points: &[Vec3]) -> Result<Real, RestPoseError> {
    let p0 = points[0];
    let farthest = |key: &dyn Fn(&Vec3) -> Real| {
        points
            .iter()
            .copied()
            .max_by(|a, b| key(a).total_cmp(&key(b)))
            .unwrap_or(p0)
    };
    let p1 = farthest(&|p| (p - p0).norm_squared());
    let scale = (p1 - p0).norm();
    let axis = (p1 - p0) / scale;
    let off_line = |p: &Vec3| (p - p0 - axis * axis.dot(&(p - p0))).norm();
    let p2 = farthest(&off_line);
    if off_line(&p2) <= 1e-9 * scale {
        return Err(RestPoseError::Coplanar);
    }
    let normal = axis.cross(&(p2 - p0)).normalize();
    let off_plane = |p: &Vec3| normal.dot(&(p - p0)).abs();
    if off_plane(&farthest(&off_plane)) <= 1e-9 * scale {
        return Err(RestPoseError::Coplanar);
    }
    Ok(scale)
}

/// The convex hull: vertices, CCW triangles and their area vectors.
pub(super) struct Hull {
    pub(super) points: Vec<Vec3>,
    /// `points` as plain arrays, for the hot loops (nalgebra is slow unoptimised).
    pub(super) flat: Vec<[Real; 3]>,
    pub(super) tris: Vec<[u32; 3]>,
    /// `(b − a) × (c − a)` per triangle.
    pub(super) cross: Vec<Vec3>,
    /// Unit outward normal, `None` for a (near) zero-area triangle.
    pub(super) normal: Vec<Option<Vec3>>,
    /// Edge-adjacent triangles per triangle.
    pub(super) neighbours: Vec<Vec<usize>>,
    pub(super) diameter: Real,
}

impl Hull {
    pub(super) fn new(points: &[Vec3], scale: Real) -> Result<Self, RestPoseError> {
        let glam: Vec<_> = points.iter().map(|p| to_glam(&Point3::from(*p))).collect();
        let (verts, tris) = try_convex_hull(&glam)?;
        let points: Vec<Vec3> = verts.into_iter().map(vec_from_glam).collect();
        let (lo, hi) = points.iter().fold(
            (
                Vec3::repeat(Real::INFINITY),
                Vec3::repeat(Real::NEG_INFINITY),
            ),
            |(lo, hi), p| (lo.inf(p), hi.sup(p)),
        );
        let diameter = (hi - lo).norm().max(scale);
        let area_eps = 1e-14 * diameter * diameter;
        let cross: Vec<Vec3> = tris
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| points[i as usize]);
                (b - a).cross(&(c - a))
            })
            .collect();
        let normal: Vec<Option<Vec3>> = cross
            .iter()
            .map(|x| (x.norm() > area_eps).then(|| x.normalize()))
            .collect();
        if normal.iter().flatten().count() < 4 {
            return Err(RestPoseError::Coplanar);
        }
        let mut edges: HashMap<(u32, u32), Vec<usize>> = HashMap::with_capacity(tris.len() * 2);
        for (t, tri) in tris.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                edges.entry((a.min(b), a.max(b))).or_default().push(t);
            }
        }
        let mut neighbours = vec![Vec::new(); tris.len()];
        for shared in edges.values() {
            for &t in shared {
                neighbours[t].extend(shared.iter().copied().filter(|&s| s != t));
            }
        }
        // Sorted, so that the facets do not depend on the hash map's order.
        neighbours.iter_mut().for_each(|n| n.sort_unstable());
        let flat = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        Ok(Self {
            points,
            flat,
            tris,
            cross,
            normal,
            neighbours,
            diameter,
        })
    }

    /// max_v n · v over the hull vertices.
    pub(super) fn support(&self, n: &Vec3) -> Real {
        let n = [n.x, n.y, n.z];
        self.flat
            .iter()
            .map(|p| dot3(p, &n))
            .fold(Real::NEG_INFINITY, Real::max)
    }

    /// Largest signed distance from `c` to the planes of the hull triangles (negative inside).
    pub(super) fn max_plane_distance(&self, c: &Vec3) -> Real {
        self.tris
            .iter()
            .zip(&self.normal)
            .filter_map(|(t, n)| n.map(|n| n.dot(&(c - self.points[t[0] as usize]))))
            .fold(Real::NEG_INFINITY, Real::max)
    }

    /// Solid angle of triangle `t` seen from `c` (Van Oosterom–Strackee).
    pub(super) fn solid_angle(&self, t: usize, c: &Vec3) -> Real {
        let [a, b, d] = self.tris[t].map(|i| self.points[i as usize] - c);
        let (la, lb, ld) = (a.norm(), b.norm(), d.norm());
        let num = a.dot(&b.cross(&d)).abs();
        let den = la * lb * ld + a.dot(&b) * ld + a.dot(&d) * lb + b.dot(&d) * la;
        2.0 * num.atan2(den)
    }
}

#[inline]
pub(super) fn dot3(a: &[Real; 3], b: &[Real; 3]) -> Real {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
