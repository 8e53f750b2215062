//! A closed triangle mesh of a complete cloud's fitted surface, so that a cloud is planned on
//! as a mesh is: the solvers' signed-distance grid, the exact screened certificate and the
//! patch normals all need a closed solid, and the fitted surface is only defined near its
//! points.
//!
//! # Construction
//! On a grid of spacing `h` over the cloud's bounds (padded by `ρ + 2h`, the lowest node
//! layer at `z = −h/2`, under the table):
//!
//! 0. **The mirror.** The object stands on the table, so a camera never sees its bottom, and
//!    its points stop a little above z = 0 ([`super::TABLE_CLEARANCE`]). The cloud is joined
//!    by its mirror image in the table plane (`z → −z`, normals likewise): the two together
//!    are closed across the table, with the sides running straight down through it.
//! 1. **Near nodes**, within `ρ = WALK_REACH · R` of a point of the joined cloud (`R` the
//!    support radius), take its implicit function `f` of [`super::surface`] (the same as the
//!    cloud's own more than `R` above the table). A point within `R` of the lowest height a
//!    cloud keeps ([`super::TABLE_CLEARANCE`]) counts as the segment down to its mirror
//!    image: a cloud whose lowest points stand more than `ρ` above the table (a dense cloud's
//!    `ρ` is under the 2 mm clearance, and a segmented camera cloud loses a few millimetres
//!    there) leaves a gap between them and their mirror that the band must still close.
//!    `WALK_REACH · R` is the reach the closest-point walk of [`CloudSurface::query`] keeps
//!    to, so the zero set meshed here is the one that walk finds, and none of the sheets `f`
//!    has past the data (a face's tangent plane running on beyond a rim). Where the points
//!    have holes wider than that, the band leaks ([`MAX_LEAK`]) and `ρ` widens
//!    ([`SEAL_REACHES`]).
//! 2. **Far nodes** are outside (`+ρ`) when a flood fill through far nodes reaches them from
//!    the grid's sides or top, inside (`−ρ`) otherwise: the near band of the joined cloud
//!    seals the object's interior. The lowest layer is no source: under the object it lies
//!    inside the mirror image.
//! 3. **The table.** The solid is the object above the table, `max(g, −z)`: the intersection
//!    of the field `g` of steps 1–2 with the half-space `z ≥ 0`, so the mesh is closed along
//!    the table even though a cloud has no points under the object.
//! 4. **Marching tetrahedra.** Each grid cube is split into the six tetrahedra around its
//!    main diagonal (the same split in every cube, so neighbouring cubes cut their shared face
//!    the same way), and each tetrahedron's edges with a sign change get the vertex where the
//!    linear interpolant vanishes, shared with every tetrahedron on that edge. The triangles
//!    are oriented from the negative nodes towards the positive ones (outward). Every edge of
//!    the result is then shared by exactly two triangles: the mesh is closed and 2-manifold.
//! 5. **Largest piece.** Stray pieces (a bubble where the normals disagree) are dropped; only
//!    the connected component with the most triangles is kept.
//!
//! `h` is half the median point spacing, clamped to [[`MIN_SPACING`], [`MAX_SPACING`]] and
//! raised until the grid holds at most [`MAX_NODES`] nodes. The support radius of the joined
//! cloud is the cloud's, or larger where the first band would be under two grid spacings
//! across (a cloud denser than 1.5 mm: a band without a node across it does not seal). The
//! mesh lies within the linear interpolation error of `f` (about `h² κ / 8` for curvature
//! `κ`, 0.03 mm on a 3.3 cm can at `h` = 3 mm) of the fitted surface.

use super::surface::WALK_REACH;
use super::{bounds, median_spacing, CloudError, CloudSurface, CloudSurfaceConfig, PointCloud};
use crate::geometry::mesh::Mesh;
use crate::math::{find_root, Point3, Real, Vec3};
use std::collections::{HashMap, VecDeque};

/// Finest grid spacing, metres.
pub const MIN_SPACING: Real = 0.0015;
/// Coarsest grid spacing before the node limit, metres.
pub const MAX_SPACING: Real = 0.003;
/// Most grid nodes; the spacing grows until the grid fits.
pub const MAX_NODES: usize = 8_000_000;

/// The near band's reach `ρ` in support radii, tried in order until the band seals
/// ([`MAX_LEAK`]): the first is the closest-point walk's [`WALK_REACH`]; a wider band closes
/// holes between the points that the flood fill would pass through into the interior.
pub const SEAL_REACHES: [Real; 3] = [WALK_REACH, 0.75, 1.0];

/// A band leaks when more than this fraction of its inner edge (near nodes deeper than `ρ/2`
/// with a far neighbour) touches far nodes the flood fill reached: the interior is then
/// open to the outside, and the mesh would be a hollow shell a band thick. A leak floods the
/// whole interior, so nearly all of the edge touches it (0.9996–1.0 on clouds of the boxes
/// and the potted meat can at the first band); where `f` reads deep inside past a recessed
/// lid's rim, a few per cent do in a sealed band (3–5 % on the soup and potted meat cans).
pub const MAX_LEAK: Real = 0.5;

/// The six tetrahedra of a unit cube around its diagonal from corner 0 to corner 7, as
/// corner indices (bit 0: +x, bit 1: +y, bit 2: +z). Each is a path 0 → 7 along the three
/// axes in one order.
const TETS: [[usize; 4]; 6] = [
    [0, 1, 3, 7],
    [0, 1, 5, 7],
    [0, 2, 3, 7],
    [0, 2, 6, 7],
    [0, 4, 5, 7],
    [0, 4, 6, 7],
];

/// A closed mesh of `surface` (module docs), named after `source`.
///
/// Errors: a cloud with fewer than two distinct points, or whose band leaks at every reach
/// of [`SEAL_REACHES`] (a side never seen, a flat patch, holes wider than the support
/// radius), naming the leaking fraction and the fix.
pub fn reconstruct(surface: &CloudSurface, source: &str) -> Result<Mesh, CloudError> {
    let points = surface.points();
    let spacing = median_spacing(points);
    let radius = surface.support_radius();
    if !(spacing.is_finite() && spacing > 0.0 && radius.is_finite() && radius > 0.0) {
        return Err(CloudError::BadParameter(format!(
            "{source}: no surface to mesh (median point spacing {spacing} m)"
        )));
    }
    let (lo, hi) = bounds(points);
    // The spacing, and a support radius whose first band spans at least two spacings (a
    // dense cloud's is thinner than the coarsest grid allowed, and a band without a node
    // across it lets the flood fill through).
    let mut h = (0.5 * spacing).clamp(MIN_SPACING, MAX_SPACING);
    let radius = loop {
        let r = radius.max(2.0 * h / SEAL_REACHES[0]);
        if Grid::new(&lo, &hi, r * SEAL_REACHES[SEAL_REACHES.len() - 1], h).len() <= MAX_NODES {
            break r;
        }
        h *= 1.25;
    };
    let mirrored = mirrored(surface, radius, source)?;
    let mut leaked = 0.0;
    for reach in SEAL_REACHES {
        let rho = reach * radius;
        let grid = Grid::new(&lo, &hi, rho, h);
        let (values, leak) = node_values(&mirrored, &grid, rho);
        leaked = leak;
        if leak > MAX_LEAK {
            continue;
        }
        let mesh = largest_component(march(&grid, &values, source));
        if mesh.faces.is_empty() {
            break;
        }
        tracing::debug!(
            "{source}: meshed the fitted surface on a {:.2} mm grid, band {:.1} mm: {} vertices, {} triangles",
            1e3 * h,
            1e3 * rho,
            mesh.vertices.len(),
            mesh.faces.len()
        );
        return Ok(mesh);
    }
    Err(CloudError::BadParameter(format!(
        "{source}: no closed mesh of the fitted surface: even at a band of {} support radii, {:.0} % of the band's inner edge is open to the outside (the cloud has holes wider than its support radius, or leaves a side unseen); a denser cloud that covers the sides and top meshes",
        SEAL_REACHES[SEAL_REACHES.len() - 1],
        100.0 * leaked
    )))
}

/// The surface of the cloud joined by its mirror image in the table (step 0 of the module
/// docs), with support radius `radius`.
fn mirrored(
    surface: &CloudSurface,
    radius: Real,
    source: &str,
) -> Result<CloudSurface, CloudError> {
    let flip = |v: &Vec3| Vec3::new(v.x, v.y, -v.z);
    let points: Vec<Point3> = surface
        .points()
        .iter()
        .copied()
        .chain(surface.points().iter().map(|p| Point3::new(p.x, p.y, -p.z)))
        .collect();
    let normals: Vec<Vec3> = surface
        .normals()
        .iter()
        .copied()
        .chain(surface.normals().iter().map(flip))
        .collect();
    let config = CloudSurfaceConfig {
        support_radius: Some(radius),
        ..CloudSurfaceConfig::default()
    };
    CloudSurface::new(&PointCloud::new(source, points, Some(normals)), config)
}

/// The sampling grid: node `(i, j, k)` at `origin + h (i, j, k)`.
struct Grid {
    origin: Point3,
    h: Real,
    dims: [usize; 3],
}

impl Grid {
    fn new(lo: &Point3, hi: &Point3, rho: Real, h: Real) -> Self {
        let pad = rho + 2.0 * h;
        // The lowest layer half a spacing under the table, so no node lies on it.
        let origin = Point3::new(lo.x - pad, lo.y - pad, -0.5 * h);
        let extent = Point3::new(hi.x + pad, hi.y + pad, hi.z + pad) - origin;
        let dims = [0, 1, 2].map(|a| (extent[a] / h).ceil() as usize + 1);
        Self { origin, h, dims }
    }

    fn len(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    #[inline]
    fn index(&self, i: usize, j: usize, k: usize) -> usize {
        (k * self.dims[1] + j) * self.dims[0] + i
    }

    #[inline]
    fn node(&self, i: usize, j: usize, k: usize) -> Point3 {
        self.origin + Vec3::new(i as Real, j as Real, k as Real) * self.h
    }

    /// The up to six nodes sharing a face of the grid with node `id`, in the order −x, +x,
    /// −y, +y, −z, +z.
    fn neighbours(&self, id: usize) -> impl Iterator<Item = usize> {
        let [nx, ny, nz] = self.dims;
        let (i, j, k) = (id % nx, (id / nx) % ny, id / (nx * ny));
        let layer = nx * ny;
        [
            (i > 0).then(|| id - 1),
            (i + 1 < nx).then(|| id + 1),
            (j > 0).then(|| id - nx),
            (j + 1 < ny).then(|| id + nx),
            (k > 0).then(|| id - layer),
            (k + 1 < nz).then(|| id + layer),
        ]
        .into_iter()
        .flatten()
    }

    fn position(&self, n: usize) -> Point3 {
        let i = n % self.dims[0];
        let j = (n / self.dims[0]) % self.dims[1];
        let k = n / (self.dims[0] * self.dims[1]);
        self.node(i, j, k)
    }
}

/// Steps 1–3 of the module docs: `max(g, −z)` at every node, and the fraction of the band's
/// inner edge open to the outside ([`MAX_LEAK`]).
fn node_values(surface: &CloudSurface, grid: &Grid, rho: Real) -> (Vec<Real>, Real) {
    let n = grid.len();
    let [nx, ny, nz] = grid.dims;
    // Near nodes: stamp the nodes within ρ of each point, or for a point within the support
    // radius of the lowest a cloud keeps, of the segment from it to its mirror image.
    let mut near = vec![false; n];
    let reach = (rho / grid.h).ceil() as isize;
    let low = super::TABLE_CLEARANCE + surface.support_radius();
    for p in surface.points() {
        let (top, bottom) = if p.z.abs() < low {
            (p.z.abs(), -p.z.abs())
        } else {
            (p.z, p.z)
        };
        let c = (p - grid.origin) / grid.h;
        let (ci, cj) = (c.x.round() as isize, c.y.round() as isize);
        let k_lo = ((bottom - grid.origin.z) / grid.h).floor() as isize - reach;
        let k_hi = ((top - grid.origin.z) / grid.h).ceil() as isize + reach;
        for k in k_lo.max(0)..=k_hi.min(nz as isize - 1) {
            for j in (cj - reach).max(0)..=(cj + reach).min(ny as isize - 1) {
                for i in (ci - reach).max(0)..=(ci + reach).min(nx as isize - 1) {
                    let (i, j, k) = (i as usize, j as usize, k as usize);
                    let id = grid.index(i, j, k);
                    let x = grid.node(i, j, k);
                    let on_segment = Point3::new(p.x, p.y, x.z.clamp(bottom, top));
                    if !near[id] && (x - on_segment).norm_squared() < rho * rho {
                        near[id] = true;
                    }
                }
            }
        }
    }
    let mut values = vec![Real::NAN; n];
    for (id, v) in values.iter_mut().enumerate() {
        if near[id] {
            if let Some(f) = surface.implicit_value(&grid.position(id)) {
                *v = f;
            }
        }
    }
    // Far nodes: outside where a fill from the sides and top reaches them.
    let mut outside = vec![false; n];
    let mut queue = VecDeque::new();
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                // Not the lowest layer: under the object it lies inside the mirror image.
                let boundary = i == 0 || j == 0 || i == nx - 1 || j == ny - 1 || k == nz - 1;
                let id = grid.index(i, j, k);
                if boundary && values[id].is_nan() {
                    outside[id] = true;
                    queue.push_back(id);
                }
            }
        }
    }
    while let Some(id) = queue.pop_front() {
        for m in grid.neighbours(id) {
            if !outside[m] && values[m].is_nan() {
                outside[m] = true;
                queue.push_back(m);
            }
        }
    }
    let (mut edge, mut open) = (0usize, 0usize);
    for id in 0..n {
        // Deep near nodes only (NaN, a far node, is not one).
        if values[id].is_nan() || values[id] >= -0.5 * rho {
            continue;
        }
        let mut far = grid
            .neighbours(id)
            .filter(|&m| values[m].is_nan())
            .peekable();
        if far.peek().is_some() {
            edge += 1;
            open += usize::from(far.any(|m| outside[m]));
        }
    }
    let leak = if edge == 0 {
        0.0
    } else {
        open as Real / edge as Real
    };
    for (id, v) in values.iter_mut().enumerate() {
        if v.is_nan() {
            *v = if outside[id] { rho } else { -rho };
        }
        let z = grid.position(id).z;
        *v = v.max(-z);
    }
    (values, leak)
}

/// Step 4 of the module docs.
fn march(grid: &Grid, values: &[Real], source: &str) -> Mesh {
    let [nx, ny, nz] = grid.dims;
    let mut vertices: Vec<Point3> = Vec::new();
    let mut faces: Vec<[u32; 3]> = Vec::new();
    let mut on_edge: HashMap<(usize, usize), u32> = HashMap::new();
    let mut vertex = |a: usize, b: usize, vertices: &mut Vec<Point3>| -> u32 {
        let key = (a.min(b), a.max(b));
        *on_edge.entry(key).or_insert_with(|| {
            let (va, vb) = (values[key.0], values[key.1]);
            // Kept off the nodes, so no two vertices of a triangle coincide.
            let t = (va / (va - vb)).clamp(1e-3, 1.0 - 1e-3);
            let (pa, pb) = (grid.position(key.0), grid.position(key.1));
            vertices.push(pa + (pb - pa) * t);
            (vertices.len() - 1) as u32
        })
    };
    for k in 0..nz - 1 {
        for j in 0..ny - 1 {
            for i in 0..nx - 1 {
                let corners: [usize; 8] = std::array::from_fn(|c| {
                    grid.index(i + (c & 1), j + ((c >> 1) & 1), k + ((c >> 2) & 1))
                });
                let inside = corners.map(|c| values[c] < 0.0);
                if inside.iter().all(|&x| x) || inside.iter().all(|&x| !x) {
                    continue;
                }
                for tet in &TETS {
                    let nodes = tet.map(|c| corners[c]);
                    let (ins, outs): (Vec<usize>, Vec<usize>) =
                        nodes.iter().partition(|&&n| values[n] < 0.0);
                    let tris: Vec<[(usize, usize); 3]> = match (ins.len(), outs.len()) {
                        (1, 3) => vec![[(ins[0], outs[0]), (ins[0], outs[1]), (ins[0], outs[2])]],
                        (3, 1) => vec![[(ins[0], outs[0]), (ins[1], outs[0]), (ins[2], outs[0])]],
                        (2, 2) => {
                            let (a, b, c, d) = (ins[0], ins[1], outs[0], outs[1]);
                            vec![[(a, c), (a, d), (b, d)], [(a, c), (b, d), (b, c)]]
                        }
                        _ => continue,
                    };
                    let centre = |set: &[usize]| {
                        set.iter()
                            .fold(Vec3::zeros(), |s, &n| s + grid.position(n).coords)
                            / set.len() as Real
                    };
                    let outward = centre(&outs) - centre(&ins);
                    for tri in tris {
                        let mut f = tri.map(|(a, b)| vertex(a, b, &mut vertices));
                        let [p0, p1, p2] = f.map(|v| vertices[v as usize]);
                        if (p1 - p0).cross(&(p2 - p0)).dot(&outward) < 0.0 {
                            f.swap(1, 2);
                        }
                        faces.push(f);
                    }
                }
            }
        }
    }
    Mesh::new(format!("mesh of {source}"), vertices, faces)
}

/// Step 5 of the module docs: the connected component (through shared vertices) with the
/// most faces, its vertices renumbered in order of first use.
fn largest_component(mesh: Mesh) -> Mesh {
    let n = mesh.vertices.len();
    let mut parent: Vec<usize> = (0..n).collect();
    for f in &mesh.faces {
        let a = find_root(&mut parent, f[0] as usize);
        for &v in &f[1..] {
            let b = find_root(&mut parent, v as usize);
            if a != b {
                parent[b] = a;
            }
        }
    }
    let mut count: HashMap<usize, usize> = HashMap::new();
    let roots: Vec<usize> = mesh
        .faces
        .iter()
        .map(|f| find_root(&mut parent, f[0] as usize))
        .collect();
    for &r in &roots {
        *count.entry(r).or_default() += 1;
    }
    // The most faces, ties to the smallest root, so the choice is deterministic.
    let Some(best) = count
        .iter()
        .max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(a.0)))
        .map(|(&r, _)| r)
    else {
        return mesh;
    };
    let mut renumber = vec![u32::MAX; n];
    let mut vertices = Vec::new();
    let mut faces = Vec::new();
    for (f, &r) in mesh.faces.iter().zip(&roots) {
        if r != best {
            continue;
        }
        faces.push(f.map(|v| {
            let v = v as usize;
            if renumber[v] == u32::MAX {
                renumber[v] = vertices.len() as u32;
                vertices.push(mesh.vertices[v]);
            }
            renumber[v]
        }));
    }
    Mesh::new(mesh.source, vertices, faces)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::sdf::ObjectSdf;
    use crate::geometry::topology::is_boundary_free;

    /// Points `spacing` apart (jittered by up to `jitter` of it, deterministically) on the top
    /// and four sides of the box `[−a, a] × [−b, b] × [0, c]` standing on the table, with
    /// outward normals; none on the bottom or below the table clearance, as a camera ring
    /// sees it. `open_top` leaves the top out (an open tray).
    fn box_cloud(
        a: Real,
        b: Real,
        c: Real,
        spacing: Real,
        jitter: Real,
        open_top: bool,
    ) -> PointCloud {
        let mut state = 12345u64;
        let mut rand = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as Real / (1u64 << 53) as Real) - 0.5
        };
        let mut points = Vec::new();
        let mut normals = Vec::new();
        let mut face = |origin: Point3, u: Vec3, v: Vec3, n: Vec3, points: &mut Vec<Point3>| {
            let (lu, lv) = (u.norm(), v.norm());
            let (nu, nv) = ((lu / spacing) as usize, (lv / spacing) as usize);
            for i in 0..=nu {
                for j in 0..=nv {
                    let s = ((i as Real + jitter * rand()) / nu as Real).clamp(0.0, 1.0);
                    let t = ((j as Real + jitter * rand()) / nv as Real).clamp(0.0, 1.0);
                    let p = origin + u * s + v * t;
                    if p.z >= super::super::TABLE_CLEARANCE {
                        points.push(p);
                        normals.push(n);
                    }
                }
            }
        };
        let (x, y, z) = (Vec3::x(), Vec3::y(), Vec3::z());
        if !open_top {
            face(
                Point3::new(-a, -b, c),
                x * 2.0 * a,
                y * 2.0 * b,
                z,
                &mut points,
            );
        }
        face(Point3::new(a, -b, 0.0), y * 2.0 * b, z * c, x, &mut points);
        face(
            Point3::new(-a, -b, 0.0),
            y * 2.0 * b,
            z * c,
            -x,
            &mut points,
        );
        face(Point3::new(-a, b, 0.0), x * 2.0 * a, z * c, y, &mut points);
        face(
            Point3::new(-a, -b, 0.0),
            x * 2.0 * a,
            z * c,
            -y,
            &mut points,
        );
        PointCloud::new("box", points, Some(normals))
    }

    /// The points of `cloud` (with their normals) where `keep` holds.
    fn kept(cloud: &PointCloud, name: &str, keep: impl Fn(&Point3) -> bool) -> PointCloud {
        let normals = cloud.normals.as_ref().unwrap();
        let (points, normals) = cloud
            .points
            .iter()
            .zip(normals)
            .filter(|(p, _)| keep(p))
            .map(|(p, n)| (*p, *n))
            .unzip();
        PointCloud::new(name, points, Some(normals))
    }

    fn surface(cloud: &PointCloud) -> CloudSurface {
        CloudSurface::new(cloud, CloudSurfaceConfig::default()).unwrap()
    }

    const HULL: Real = 0.06 * 0.04 * 0.03;

    /// One band of `reconstruct` at `reach` support radii of `s`: its leak fraction and the
    /// volume of its mesh.
    fn band(s: &CloudSurface, reach: Real) -> (Real, Real) {
        let rho = reach * s.support_radius();
        let (lo, hi) = bounds(s.points());
        let h = (0.5 * median_spacing(s.points())).clamp(MIN_SPACING, MAX_SPACING);
        let grid = Grid::new(&lo, &hi, rho, h);
        let joined = mirrored(s, s.support_radius(), "box").unwrap();
        let (values, leak) = node_values(&joined, &grid, rho);
        (
            leak,
            largest_component(march(&grid, &values, "box")).volume(),
        )
    }

    /// A box seen all round but from below meshes to a closed 2-manifold whose volume is the
    /// box's to 3 % (the fitted surface rounds the edges over the support radius) and whose
    /// face centres lie on the box, away from its edges, within 0.1 mm.
    #[test]
    fn a_box_cloud_meshes_to_the_closed_box() {
        let cloud = box_cloud(0.03, 0.02, 0.03, 0.002, 0.3, false);
        let s = surface(&cloud);
        let mesh = reconstruct(&s, "box").unwrap();
        assert!(is_boundary_free(&mesh));
        let report = crate::geometry::topology::analyze(&mesh);
        assert!(report.is_watertight_manifold(), "{report:?}");
        let v = mesh.volume();
        assert!((v - HULL).abs() < 0.03 * HULL, "volume {v} against {HULL}");
        let truth = ObjectSdf::new(&crate::geometry::primitives::box_mesh(
            "box",
            [0.03, 0.02, 0.015],
        ));
        let lift = Vec3::new(0.0, 0.0, 0.015);
        let mut checked = 0;
        for f in 0..mesh.faces.len() {
            let [p, q, r] = mesh.triangle(f);
            let c = Point3::from((p.coords + q.coords + r.coords) / 3.0);
            // Only centres on one face, clear of its edges by the support radius (the fitted
            // surface rounds them) and of the table (its cap); the sides run straight down to
            // it, so those count.
            let off = [c.x.abs() - 0.03, c.y.abs() - 0.02, c.z - 0.03];
            let near_faces = off.iter().filter(|d| d.abs() < 0.002).count();
            let clear = off.iter().filter(|d| **d < -s.support_radius()).count();
            if near_faces != 1 || clear != 2 || c.z < 0.001 {
                continue;
            }
            let d =
                crate::geometry::field::SignedDistanceField::query(&truth, &(c - lift)).distance;
            assert!(d.abs() < 1e-4, "face centre {c:?} is {d} m off the box");
            checked += 1;
        }
        assert!(checked > 1000, "{checked}");
    }

    /// A hole in the top wider than the walk's reach: the first band leaks (the flood fill
    /// passes through it and the mesh would be a hollow shell), and a wider one closes the
    /// solid.
    #[test]
    fn a_hole_wider_than_the_first_band_is_sealed_by_a_wider_one() {
        let full = box_cloud(0.03, 0.02, 0.03, 0.002, 0.3, false);
        let r = surface(&full).support_radius();
        // Between the first band (0.5 R) and the second (0.75 R) from its centre.
        let (centre, hole) = (Point3::new(0.0, 0.0, 0.03), 0.62 * r);
        let cloud = kept(&full, "holed box", |p| (p - centre).norm() >= hole);
        let config = CloudSurfaceConfig {
            support_radius: Some(r),
            ..CloudSurfaceConfig::default()
        };
        let s = CloudSurface::new(&cloud, config).unwrap();
        let (first_leak, first_volume) = band(&s, SEAL_REACHES[0]);
        assert!(first_leak > MAX_LEAK, "the first band sealed: {first_leak}");
        // A shell a band thick: a third of the box or more lost.
        assert!(first_volume < 0.7 * HULL, "{first_volume}");
        let (second_leak, _) = band(&s, SEAL_REACHES[1]);
        assert!(second_leak <= MAX_LEAK, "{second_leak}");
        let mesh = reconstruct(&s, "box").unwrap();
        assert!(
            (mesh.volume() - HULL).abs() < 0.03 * HULL,
            "{}",
            mesh.volume()
        );
        assert!(is_boundary_free(&mesh));
        // Without the hole the first band seals.
        let (leak, _) = band(&surface(&full), SEAL_REACHES[0]);
        assert!(leak <= MAX_LEAK, "{leak}");
    }

    /// The lowest points 5 mm above the table, more than the band's reach: the segments from
    /// them to their mirror images still close the band along the table.
    #[test]
    fn a_cloud_cut_off_above_the_table_still_seals_along_it() {
        let cloud = box_cloud(0.03, 0.02, 0.03, 0.002, 0.3, false);
        let s0 = surface(&cloud);
        let cut = kept(&cloud, "cut box", |p| p.z >= 0.005);
        assert!(0.005 > WALK_REACH * s0.support_radius());
        let mesh = reconstruct(&surface(&cut), "cut box").unwrap();
        assert!(is_boundary_free(&mesh));
        assert!(
            (mesh.volume() - HULL).abs() < 0.03 * HULL,
            "{}",
            mesh.volume()
        );
    }

    /// An open tray encloses nothing (its inside was never seen): every band is open to the
    /// outside along its inner edge, and no closed mesh is claimed.
    #[test]
    fn a_cloud_that_encloses_nothing_is_an_error() {
        let cloud = box_cloud(0.03, 0.02, 0.03, 0.002, 0.3, true);
        let e = reconstruct(&surface(&cloud), "tray").unwrap_err();
        assert!(e.to_string().contains("tray: no closed mesh"), "{e}");
    }
}
