//! Surface sampling with normals, deterministic for a seed.
//!
//! * [`sample_area_weighted`]: i.i.d. points, uniform with respect to surface area. A face is
//!   drawn with probability `A_f / A` by inverting the cumulative area table, then a point of
//!   it by the square-root trick: for `r₁, r₂ ~ U[0,1)`, `s = √r₁`,
//!   `x = (1 − s) a + s (1 − r₂) b + s r₂ c`, which is uniform on the triangle.
//! * [`sample_poisson_disk`]: dart throwing over a dense area-weighted candidate set (about
//!   `30 A / r²` candidates, forty times a saturated packing), accepting a candidate when no
//!   accepted point lies within Euclidean distance `r`, with a uniform grid of cell `r`
//!   for the test. Candidates come in random order, so the result is a random maximal
//!   Poisson-disk set: pairwise distance `≥ r`, and every candidate within `r` of a sample.
//! * [`sample_poisson_count`]: weighted sample elimination (Yuksel 2015) for a target count
//!   `n`: `5n` area-weighted candidates, each weighted by
//!   `Σ_j (1 − d̂_ij / 2r_max)⁸` over neighbours closer than `2 r_max`, with
//!   `r_max = √(A / (2√3 n))` (the spacing of a hexagonal packing of `n` points) and
//!   `d̂ = max(d, r_min)`, `r_min = 0.65 r_max (1 − (1/5)^1.5)`; the heaviest candidate is
//!   removed and its neighbours' weights updated until `n` remain.
//!
//! The normal of a sample is its face's unit normal, outward for an outward mesh. Every
//! random number comes from a `ChaCha8Rng` seeded with the caller's `seed`.

use super::mesh::{Mesh, MeshDefect};
use crate::math::{Point3, Real, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::{BinaryHeap, HashMap};

/// One point on the surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceSample {
    /// Position on the surface.
    pub point: Point3,
    /// Unit normal of the face the point lies on.
    pub normal: Vec3,
    /// Index of that face in `mesh.faces`.
    pub face: u32,
}

/// Why a mesh cannot be sampled.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SampleError {
    /// The mesh is empty, has a non-finite vertex, or a face index out of range.
    #[error(transparent)]
    Structure(#[from] MeshDefect),
    /// Every triangle has zero area.
    #[error("{mesh}: the surface has zero area")]
    ZeroArea {
        /// The mesh's source.
        mesh: String,
    },
    /// The Poisson-disk spacing is not a positive finite length.
    #[error("Poisson-disk spacing must be positive and finite, got {0}")]
    BadSpacing(Real),
}

/// Most candidates [`sample_poisson_disk`] draws; a smaller spacing thins coverage.
pub const MAX_POISSON_CANDIDATES: usize = 4_000_000;
/// Candidates per `r²` of area in [`sample_poisson_disk`].
pub const CANDIDATE_DENSITY: Real = 30.0;
/// Candidates per output point in [`sample_poisson_count`].
const ELIMINATION_RATIO: usize = 5;

/// Draws faces by area and points uniformly on them.
struct AreaSampler<'m> {
    mesh: &'m Mesh,
    /// `cdf[f]` = area of faces `0..=f` (times two).
    cdf: Vec<Real>,
}

impl<'m> AreaSampler<'m> {
    fn new(mesh: &'m Mesh) -> Result<Self, SampleError> {
        mesh.check_structure()?;
        let mut acc = 0.0;
        let cdf: Vec<Real> = (0..mesh.faces.len())
            .map(|f| {
                acc += mesh.face_cross(f).norm();
                acc
            })
            .collect();
        if acc <= 0.0 || !acc.is_finite() {
            return Err(SampleError::ZeroArea {
                mesh: mesh.source.clone(),
            });
        }
        Ok(Self { mesh, cdf })
    }

    /// Total area in m².
    fn area(&self) -> Real {
        0.5 * self.cdf[self.cdf.len() - 1]
    }

    fn sample(&self, rng: &mut ChaCha8Rng) -> SurfaceSample {
        let (point, face) = self.sample_point(rng);
        SurfaceSample {
            point,
            normal: self.mesh.face_cross(face as usize).normalize(),
            face,
        }
    }

    /// The point and face of [`AreaSampler::sample`], without the normal (the same random
    /// numbers).
    fn sample_point(&self, rng: &mut ChaCha8Rng) -> (Point3, u32) {
        let total = self.cdf[self.cdf.len() - 1];
        let u = rng.random::<Real>() * total;
        // First face whose cumulative area exceeds u: never a zero-area face.
        let f = self
            .cdf
            .partition_point(|&c| c <= u)
            .min(self.cdf.len() - 1);
        let [a, b, c] = self.mesh.triangle(f);
        let s = rng.random::<Real>().sqrt();
        let r2 = rng.random::<Real>();
        let point =
            Point3::from(a.coords * (1.0 - s) + b.coords * (s * (1.0 - r2)) + c.coords * (s * r2));
        (point, f as u32)
    }
}

/// `n` i.i.d. points uniform over the surface area, each with its face's unit normal.
pub fn sample_area_weighted(
    mesh: &Mesh,
    n: usize,
    seed: u64,
) -> Result<Vec<SurfaceSample>, SampleError> {
    let sampler = AreaSampler::new(mesh)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    Ok((0..n).map(|_| sampler.sample(&mut rng)).collect())
}

/// Uniform hash grid over points, cell size `cell`.
struct Grid {
    inv_cell: Real,
    cells: HashMap<[i64; 3], Vec<u32>>,
}

impl Grid {
    fn new(cell: Real) -> Self {
        Self {
            inv_cell: 1.0 / cell,
            cells: HashMap::new(),
        }
    }

    fn key(&self, p: &Point3) -> [i64; 3] {
        [p.x, p.y, p.z].map(|x| (x * self.inv_cell).floor() as i64)
    }

    fn insert(&mut self, p: &Point3, id: u32) {
        self.cells.entry(self.key(p)).or_default().push(id);
    }

    /// Calls `f` with every id in the 27 cells around `p`, in a fixed order.
    fn for_near(&self, p: &Point3, mut f: impl FnMut(u32)) {
        let [x, y, z] = self.key(p);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(ids) = self.cells.get(&[x + dx, y + dy, z + dz]) {
                        ids.iter().for_each(|&i| f(i));
                    }
                }
            }
        }
    }
}

/// A dense uniform grid over a box, cell size `cell`, each cell a linked list of point ids:
/// the Poisson-disk test probes 27 cells per candidate, millions of times per mesh, so the
/// cells are array slots rather than hash-map entries.
struct DenseGrid {
    origin: Point3,
    inv_cell: Real,
    dims: [usize; 3],
    /// First id in each cell, `u32::MAX` when empty.
    head: Vec<u32>,
    /// Next id in the same cell, by id.
    next: Vec<u32>,
}

/// Largest [`DenseGrid`] built (cells); a finer spacing over a larger box uses the hash grid.
const MAX_DENSE_CELLS: usize = 1 << 24;

impl DenseGrid {
    /// A grid over `[lo, hi]` with one spare cell on every side, `None` when it would exceed
    /// [`MAX_DENSE_CELLS`].
    fn new(lo: Point3, hi: Point3, cell: Real) -> Option<Self> {
        let origin = lo - Vec3::repeat(cell);
        let extent = hi - origin + Vec3::repeat(cell);
        let dims = [0, 1, 2].map(|a| (extent[a] / cell).ceil().max(1.0) as usize + 1);
        let cells = dims.iter().try_fold(1usize, |n, &d| n.checked_mul(d))?;
        (cells <= MAX_DENSE_CELLS).then(|| Self {
            origin,
            inv_cell: 1.0 / cell,
            dims,
            head: vec![u32::MAX; cells],
            next: Vec::new(),
        })
    }

    fn key(&self, p: &Point3) -> [usize; 3] {
        [0, 1, 2].map(|a| {
            let k = ((p[a] - self.origin[a]) * self.inv_cell).floor().max(0.0) as usize;
            k.min(self.dims[a] - 1)
        })
    }

    fn insert(&mut self, p: &Point3, id: u32) {
        let [x, y, z] = self.key(p);
        let c = x + self.dims[0] * (y + self.dims[1] * z);
        debug_assert_eq!(id as usize, self.next.len());
        self.next.push(self.head[c]);
        self.head[c] = id;
    }

    /// Whether `f` holds for every id in the 27 cells around `p` (stops at the first that
    /// fails).
    fn all_near(&self, p: &Point3, mut f: impl FnMut(u32) -> bool) -> bool {
        let [x, y, z] = self.key(p);
        let range = |k: usize, a: usize| k.saturating_sub(1)..=(k + 1).min(self.dims[a] - 1);
        for zz in range(z, 2) {
            for yy in range(y, 1) {
                let row = self.dims[0] * (yy + self.dims[1] * zz);
                for xx in range(x, 0) {
                    let mut i = self.head[row + xx];
                    while i != u32::MAX {
                        if !f(i) {
                            return false;
                        }
                        i = self.next[i as usize];
                    }
                }
            }
        }
        true
    }
}

/// A Poisson-disk set: no two points closer than `min_spacing` (Euclidean), and no gap wider
/// than about `2 · min_spacing`, with at most `max_points` points when given.
///
/// Draws `⌈30 A / r²⌉` candidates, capped at [`MAX_POISSON_CANDIDATES`].
pub fn sample_poisson_disk(
    mesh: &Mesh,
    min_spacing: Real,
    max_points: Option<usize>,
    seed: u64,
) -> Result<Vec<SurfaceSample>, SampleError> {
    if min_spacing <= 0.0 || !min_spacing.is_finite() {
        return Err(SampleError::BadSpacing(min_spacing));
    }
    let sampler = AreaSampler::new(mesh)?;
    let limit = max_points.unwrap_or(usize::MAX);
    let wanted = (CANDIDATE_DENSITY * sampler.area() / (min_spacing * min_spacing)).ceil();
    let candidates = if wanted.is_finite() {
        (wanted as usize).clamp(64, MAX_POISSON_CANDIDATES)
    } else {
        MAX_POISSON_CANDIDATES
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let r2 = min_spacing * min_spacing;
    let mut dense = mesh
        .aabb()
        .and_then(|(lo, hi)| DenseGrid::new(lo, hi, min_spacing));
    let mut grid = Grid::new(min_spacing);
    let mut out: Vec<SurfaceSample> = Vec::new();
    for _ in 0..candidates {
        if out.len() >= limit {
            break;
        }
        let (point, face) = sampler.sample_point(&mut rng);
        let far = |i: u32| (out[i as usize].point - point).norm_squared() >= r2;
        let free = match &dense {
            Some(d) => d.all_near(&point, far),
            None => {
                let mut free = true;
                grid.for_near(&point, |i| free &= far(i));
                free
            }
        };
        if free {
            match &mut dense {
                Some(d) => d.insert(&point, out.len() as u32),
                None => grid.insert(&point, out.len() as u32),
            }
            out.push(SurfaceSample {
                point,
                normal: mesh.face_cross(face as usize).normalize(),
                face,
            });
        }
    }
    Ok(out)
}

/// About `n` well-spread points (exactly `n`), by weighted sample elimination over `5n`
/// area-weighted candidates; see the module documentation.
pub fn sample_poisson_count(
    mesh: &Mesh,
    n: usize,
    seed: u64,
) -> Result<Vec<SurfaceSample>, SampleError> {
    let sampler = AreaSampler::new(mesh)?;
    if n == 0 {
        return Ok(Vec::new());
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let m = n.saturating_mul(ELIMINATION_RATIO);
    let cand: Vec<SurfaceSample> = (0..m).map(|_| sampler.sample(&mut rng)).collect();

    let r_max = (sampler.area() / (2.0 * 3f64.sqrt() * n as Real)).sqrt();
    let ratio = n as Real / m as Real;
    let r_min = r_max * 0.65 * (1.0 - ratio.powf(1.5));
    let reach = 2.0 * r_max;
    let mut grid = Grid::new(reach);
    for (i, s) in cand.iter().enumerate() {
        grid.insert(&s.point, i as u32);
    }
    let mut neighbours: Vec<Vec<(u32, Real)>> = vec![Vec::new(); m];
    let mut weight = vec![0.0; m];
    for (i, s) in cand.iter().enumerate() {
        grid.for_near(&s.point, |j| {
            let d = (cand[j as usize].point - s.point).norm();
            if j as usize != i && d < reach {
                let w = (1.0 - d.max(r_min) / reach).powi(8);
                neighbours[i].push((j, w));
                weight[i] += w;
            }
        });
    }
    // Max-heap on (weight, index); weights are ≥ 0, whose bit patterns order like the values.
    let mut heap: BinaryHeap<(u64, u32)> = weight
        .iter()
        .enumerate()
        .map(|(i, w): (usize, &Real)| (w.to_bits(), i as u32))
        .collect();
    let mut alive = vec![true; m];
    let mut left = m;
    while left > n {
        let Some((bits, i)) = heap.pop() else { break };
        let iu = i as usize;
        if !alive[iu] || bits != weight[iu].to_bits() {
            continue;
        }
        alive[iu] = false;
        left -= 1;
        for &(j, w) in &neighbours[iu] {
            let ju = j as usize;
            if alive[ju] {
                let reduced = weight[ju] - w;
                weight[ju] = if reduced > 0.0 { reduced } else { 0.0 };
                heap.push((weight[ju].to_bits(), j));
            }
        }
    }
    Ok(cand
        .into_iter()
        .zip(alive)
        .filter_map(|(s, a)| a.then_some(s))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::primitives::box_mesh;

    #[test]
    fn bad_meshes_are_errors_not_panics() {
        let empty = Mesh::new("e", vec![], vec![]);
        assert!(matches!(
            sample_area_weighted(&empty, 3, 0),
            Err(SampleError::Structure(MeshDefect::Empty { .. }))
        ));
        let flat = Mesh::new("flat", vec![Point3::origin(); 3], vec![[0, 1, 2]]);
        assert!(matches!(
            sample_poisson_count(&flat, 3, 0),
            Err(SampleError::ZeroArea { .. })
        ));
        let bad = Mesh::new("bad", vec![Point3::origin()], vec![[0, 0, 7]]);
        assert!(matches!(
            sample_area_weighted(&bad, 1, 0),
            Err(SampleError::Structure(MeshDefect::IndexOutOfRange { .. }))
        ));
        let b = box_mesh("b", [0.1, 0.1, 0.1]);
        assert!(matches!(
            sample_poisson_disk(&b, 0.0, None, 0),
            Err(SampleError::BadSpacing(_))
        ));
        assert!(matches!(
            sample_poisson_disk(&b, Real::NAN, None, 0),
            Err(SampleError::BadSpacing(_))
        ));
        assert!(sample_area_weighted(&b, 0, 0).unwrap().is_empty());
        assert!(sample_poisson_count(&b, 0, 0).unwrap().is_empty());
    }

    #[test]
    fn zero_area_faces_are_never_drawn() {
        let mut b = box_mesh("b", [0.1, 0.1, 0.1]);
        b.faces.insert(0, [0, 0, 1]);
        b.faces.push([3, 3, 3]);
        let s = sample_area_weighted(&b, 2000, 1).unwrap();
        assert!(s
            .iter()
            .all(|s| s.face != 0 && s.face as usize != b.faces.len() - 1));
    }

    #[test]
    fn elimination_returns_exactly_n() {
        let b = box_mesh("b", [0.1, 0.05, 0.02]);
        for n in [1, 7, 100] {
            assert_eq!(sample_poisson_count(&b, n, 3).unwrap().len(), n);
        }
    }
}
