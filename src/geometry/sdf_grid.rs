//! A sampled signed-distance grid: a fast approximation of any [`SignedDistanceField`] for an
//! optimiser's inner loop (certification keeps the exact field).
//!
//! # Math
//! The field D is sampled once at the nodes xᵢⱼₖ = o + h·(i, j, k) of a regular grid covering
//! the object's bounding box padded by `pad`. Inside the grid D is the trilinear interpolant
//!
//! ```text
//!   D̃(x) = Σ_{a,b,c ∈ {0,1}} w_a(u) w_b(v) w_c(w) D(x_{i+a, j+b, k+c}),   w_0(t) = 1 − t, w_1(t) = t,
//! ```
//!
//! with (u, v, w) the position inside the cell, and its gradient ∇D̃ (exact for D̃; the
//! normal is ∇D̃/‖∇D̃‖). Where D is smooth with principal curvatures κ the error is about
//! h²κ/8 (0.03 mm for h = 1.5 mm on a 33 mm can); at creases it is at most of order h.
//!
//! Outside the grid every point is at least `pad` from the object's bounding box, so D(x) ≥
//! f + ‖x − c‖ with c the closest grid point and f the smallest node value on the grid's
//! boundary (the segment from x to any surface point crosses the boundary). That lower bound
//! is returned there: far from the object the answer never overstates the clearance.
//!
//! # A rigorous lower bound
//! When the sampled field is 1-Lipschitz (the signed distance of a surface without boundary),
//! each node value differs from D(x) by at most the node's distance to x, so
//!
//! ```text
//!   D(x) ≥ D̃(x) − e(x),   e(x) = Σ w_a(u) w_b(v) w_c(w) ‖x_{i+a, j+b, k+c} − x‖ ≤ √3·h,
//! ```
//!
//! which [`SdfGrid::lower_bound`] returns (less the node values' `f32` rounding), and the
//! outside bound beyond the grid. The clearance tests use it to skip exact queries that
//! cannot change their answer.
//!
//! # Far from the surface
//! Exact queries far from a mesh are the slow ones (a nearest-triangle search there tests
//! many boxes), and an optimiser only needs the field near the surface. So the grid is built
//! in two passes: D exactly at every 4th node along each axis (spacing H = 4h), then each
//! node of a coarse cell whose eight corners all have |D| > `EXACT_BAND` + √3·H/2 (the whole
//! cell lies beyond the band) gets the coarse interpolant less √3·H/2, and every other node
//! D itself. For a 1-Lipschitz D that value is a lower bound of D at the node: the
//! interpolant's error is at most Σ w‖x − c‖ ≤ (Σ w‖x − c‖²)^½ ≤ √3·H/2. With node values
//! at or below D the interpolant of the nodes, and so the lower bound above and the outside
//! bound, stay below D. Within `EXACT_BAND` of the surface every node is exact.

use super::field::SdfQuery;
use super::field::SignedDistanceField;
use crate::math::{Point3, Real, Vec3};

/// Why a grid could not be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SdfGridError {
    /// Spacing or padding is not a positive finite length.
    #[error("signed-distance grid: {name} = {value} m must be positive and finite")]
    BadLength {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: Real,
    },
    /// The bounds are not finite or are inverted.
    #[error("signed-distance grid: bounds are not finite or lo > hi")]
    BadBounds,
    /// The grid would have more nodes than `MAX_NODES`.
    #[error("signed-distance grid: {nodes} nodes exceed the limit of {max}; raise the spacing")]
    TooLarge {
        /// Nodes asked for.
        nodes: usize,
        /// The limit.
        max: usize,
    },
    /// Stored node values do not fill the grid.
    #[error("signed-distance grid: {got} node values for a grid of {expected} nodes")]
    WrongCount {
        /// Values given.
        got: usize,
        /// Nodes of the grid.
        expected: usize,
    },
    /// The field returned a non-finite value at a node.
    #[error("signed-distance grid: the field is not finite at node ({x}, {y}, {z}) m")]
    NonFinite {
        /// Node position.
        x: Real,
        /// Node position.
        y: Real,
        /// Node position.
        z: Real,
    },
}

/// Nodes within this of the surface hold the exact field; farther ones may hold a lower
/// bound of it (module docs, "Far from the surface"), metres.
pub const EXACT_BAND: Real = 0.02;

/// Bumped whenever [`SdfGrid::build`] would store other node values for the same field and
/// parameters (a new band, pass or rounding), so that grids kept on disk by
/// [`crate::geometry::cache`] from an earlier build are not read back.
pub const BUILD_VERSION: u32 = 2;

/// The first pass samples every `COARSE`-th node along each axis.
pub(crate) const COARSE: usize = 4;

/// Largest grid accepted (16 M nodes, 64 MiB of `f32`).
pub const MAX_NODES: usize = 1 << 24;

/// The position of node `n` of the grid at `origin` with `spacing`.
fn node_position(origin: Point3, spacing: Real, n: [usize; 3]) -> Point3 {
    origin + Vec3::new(n[0] as Real, n[1] as Real, n[2] as Real) * spacing
}

/// Nodes along each axis of the first pass over a grid of `dims` nodes: every `COARSE`-th
/// and the last.
fn coarse_dims(dims: [usize; 3]) -> [usize; 3] {
    dims.map(|d| (d - 1).div_ceil(COARSE) + 1)
}

/// The grid index along axis `a` of the first pass's index `c`.
fn fine_index(dims: [usize; 3], a: usize, c: usize) -> usize {
    (c * COARSE).min(dims[a] - 1)
}

/// The grid node of the first pass's node `c`.
fn coarse_node(dims: [usize; 3], c: [usize; 3]) -> [usize; 3] {
    [0, 1, 2].map(|a| fine_index(dims, a, c[a]))
}

/// The (x, y, z) indices of node `i` of a grid of `dims` nodes, x varying fastest.
fn node_indices(i: usize, dims: [usize; 3]) -> [usize; 3] {
    let (x, rest) = (i % dims[0], i / dims[0]);
    [x, rest % dims[1], rest / dims[1]]
}

/// A sampled signed-distance grid over a box (module docs).
#[derive(Clone, Debug)]
pub struct SdfGrid {
    origin: Point3,
    spacing: Real,
    dims: [usize; 3],
    values: Vec<f32>,
    /// Smallest node value on the boundary: D ≥ this + distance to the grid outside it.
    outside_floor: Real,
    /// The node extreme opposite `origin` (kept, as every query tests against it).
    top: Point3,
}

impl SdfGrid {
    /// Samples `field` on the box `[lo − pad, hi + pad]` at `spacing` (metres). `lo`, `hi`
    /// should bound the object so that everything outside the grid is at least `pad` away.
    /// Nodes are evaluated on all available threads; the result does not depend on how many.
    pub fn build(
        field: &dyn SignedDistanceField,
        lo: Point3,
        hi: Point3,
        pad: Real,
        spacing: Real,
    ) -> Result<Self, SdfGridError> {
        let (origin, dims, nodes) = Self::layout(lo, hi, pad, spacing)?;
        let position = |n: [usize; 3]| node_position(origin, spacing, n);
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        // Pass 1: the exact field at every COARSE-th node along each axis (and the last).
        let cdims = coarse_dims(dims);
        let fine = |a: usize, c: usize| fine_index(dims, a, c);
        let coarse_index = |c: [usize; 3]| (c[2] * cdims[1] + c[1]) * cdims[0] + c[0];
        let coarse_nodes = cdims[0] * cdims[1] * cdims[2];
        let mut coarse = vec![0.0 as Real; coarse_nodes];
        let chunk = coarse_nodes.div_ceil(threads).max(1);
        std::thread::scope(|s| {
            for (c, out) in coarse.chunks_mut(chunk).enumerate() {
                s.spawn(move || {
                    for (k, v) in out.iter_mut().enumerate() {
                        let cn = node_indices(c * chunk + k, cdims);
                        *v = field.query(&position(coarse_node(dims, cn))).distance;
                    }
                });
            }
        });
        // Pass 2: a node of pass 1 keeps its value. A node of a coarse cell whose corners all
        // lie farther than EXACT_BAND plus half the cell's diagonal from the surface (so the
        // whole cell lies beyond the band) takes the coarse interpolant less that
        // half-diagonal, a lower bound of D (module docs); every other node the exact field.
        let coarse = &coarse;
        let half_diagonal = 0.5 * 3f64.sqrt() * COARSE as Real * spacing;
        let far = EXACT_BAND + half_diagonal;
        let far_bound = |n: [usize; 3]| -> Option<Real> {
            let cell = [0, 1, 2].map(|a| (n[a] / COARSE).min(cdims[a] - 2));
            let t = [0, 1, 2].map(|a| {
                let (lo, hi) = (fine(a, cell[a]), fine(a, cell[a] + 1));
                (n[a] - lo) as Real / (hi - lo) as Real
            });
            let mut interpolant = 0.0;
            for corner in 0..8 {
                let o = [corner & 1, (corner >> 1) & 1, corner >> 2];
                let value = coarse[coarse_index([0, 1, 2].map(|a| cell[a] + o[a]))];
                // NaN fails too: its node is queried, and the check below reports it.
                if value.abs().partial_cmp(&far) != Some(std::cmp::Ordering::Greater) {
                    return None;
                }
                let w: Real = (0..3)
                    .map(|a| if o[a] == 1 { t[a] } else { 1.0 - t[a] })
                    .product();
                interpolant += w * value;
            }
            Some(interpolant - half_diagonal)
        };
        let mut values = vec![0.0f32; nodes];
        let chunk = nodes.div_ceil(threads).max(1);
        std::thread::scope(|s| {
            for (c, out) in values.chunks_mut(chunk).enumerate() {
                s.spawn(move || {
                    for (k, v) in out.iter_mut().enumerate() {
                        let n = node_indices(c * chunk + k, dims);
                        // The coarse node at or after n along each axis: n itself when pass 1
                        // sampled it.
                        let cn = n.map(|x| x.div_ceil(COARSE));
                        let d = if coarse_node(dims, cn) == n {
                            coarse[coarse_index(cn)]
                        } else {
                            far_bound(n).unwrap_or_else(|| field.query(&position(n)).distance)
                        };
                        *v = d as f32;
                    }
                });
            }
        });
        Self::assemble(origin, spacing, dims, values)
    }

    /// The grid [`SdfGrid::build`] gives for `lo`, `hi`, `pad` and `spacing`, with its node
    /// values (x fastest) read back from storage ([`crate::geometry::cache`]); an error when
    /// their count differs from the grid's or one is not finite.
    pub(crate) fn from_values(
        lo: Point3,
        hi: Point3,
        pad: Real,
        spacing: Real,
        values: Vec<f32>,
    ) -> Result<Self, SdfGridError> {
        let (origin, dims, nodes) = Self::layout(lo, hi, pad, spacing)?;
        if values.len() != nodes {
            return Err(SdfGridError::WrongCount {
                got: values.len(),
                expected: nodes,
            });
        }
        Self::assemble(origin, spacing, dims, values)
    }

    /// The node values, x fastest then y then z.
    pub fn values(&self) -> &[f32] {
        &self.values
    }

    /// Reads the field again at `checks` nodes spread over the grid (a fixed pseudo-random
    /// choice) and at as many nodes of the first pass, and returns the first that disagrees
    /// with what [`SdfGrid::build`] stores there: the first pass's nodes and every node within
    /// [`EXACT_BAND`] of the surface hold the field's value to the bit, the others at most it.
    /// A grid read back from storage is checked so before it is used.
    pub fn disagreement(&self, field: &dyn SignedDistanceField, checks: usize) -> Option<String> {
        let dims = self.dims;
        let nodes = self.values.len();
        let position = |n: [usize; 3]| node_position(self.origin, self.spacing, n);
        let cdims = coarse_dims(dims);
        let coarse_nodes = cdims[0] * cdims[1] * cdims[2];
        // Knuth's multiplicative step: distinct, spread indices without a generator.
        let pick = |k: usize, n: usize| (k.wrapping_mul(2_654_435_761) ^ (k >> 3)) % n;
        for k in 0..checks {
            let n = coarse_node(dims, node_indices(pick(k, coarse_nodes), cdims));
            let exact = field.query(&position(n)).distance as f32;
            let stored = self.at(n[0], n[1], n[2]) as f32;
            if stored.to_bits() != exact.to_bits() {
                return Some(format!(
                    "node {n:?} holds {stored} m, the field gives {exact} m"
                ));
            }
            let n = node_indices(pick(k + checks, nodes), dims);
            let exact = field.query(&position(n)).distance;
            let stored = self.at(n[0], n[1], n[2]);
            let agrees = if exact.abs() <= EXACT_BAND {
                (stored as f32).to_bits() == (exact as f32).to_bits()
            } else {
                stored <= (exact as f32) as Real
            };
            if !agrees {
                return Some(format!(
                    "node {n:?} holds {stored} m, the field gives {exact} m"
                ));
            }
        }
        None
    }

    /// The origin, node counts and node total of the grid over `[lo − pad, hi + pad]` at
    /// `spacing`.
    fn layout(
        lo: Point3,
        hi: Point3,
        pad: Real,
        spacing: Real,
    ) -> Result<(Point3, [usize; 3], usize), SdfGridError> {
        for (name, value) in [("spacing", spacing), ("pad", pad)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(SdfGridError::BadLength { name, value });
            }
        }
        if !(lo
            .coords
            .iter()
            .chain(hi.coords.iter())
            .all(|x| x.is_finite()))
            || (0..3).any(|a| lo[a] > hi[a])
        {
            return Err(SdfGridError::BadBounds);
        }
        let origin = lo - Vec3::repeat(pad);
        let extent = hi - lo + Vec3::repeat(2.0 * pad);
        let dims = [0, 1, 2].map(|a| (extent[a] / spacing).ceil() as usize + 1);
        let nodes = dims.iter().try_fold(1usize, |n, &d| n.checked_mul(d));
        match nodes {
            Some(n) if n <= MAX_NODES => Ok((origin, dims, n)),
            n => Err(SdfGridError::TooLarge {
                nodes: n.unwrap_or(usize::MAX),
                max: MAX_NODES,
            }),
        }
    }

    /// The grid of node `values` laid out as `origin`, `spacing`, `dims`; an error naming
    /// the first node whose value is not finite.
    fn assemble(
        origin: Point3,
        spacing: Real,
        dims: [usize; 3],
        values: Vec<f32>,
    ) -> Result<Self, SdfGridError> {
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            let p = node_position(origin, spacing, node_indices(i, dims));
            return Err(SdfGridError::NonFinite {
                x: p.x,
                y: p.y,
                z: p.z,
            });
        }
        let mut outside_floor = Real::INFINITY;
        for (i, v) in values.iter().enumerate() {
            let on_boundary = node_indices(i, dims)
                .iter()
                .zip(&dims)
                .any(|(&c, &d)| c == 0 || c + 1 == d);
            if on_boundary {
                outside_floor = outside_floor.min(*v as Real);
            }
        }
        let top = node_position(origin, spacing, dims.map(|d| d - 1));
        Ok(Self {
            origin,
            spacing,
            dims,
            values,
            outside_floor,
            top,
        })
    }

    /// Node spacing h, metres.
    pub fn spacing(&self) -> Real {
        self.spacing
    }

    /// Nodes along x, y, z.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// The grid's box (node extremes).
    pub fn bounds(&self) -> (Point3, Point3) {
        (self.origin, self.top)
    }

    #[inline]
    fn at(&self, x: usize, y: usize, z: usize) -> Real {
        self.values[(z * self.dims[1] + y) * self.dims[0] + x] as Real
    }

    /// The cell holding `p` (its lowest node) and `p`'s position in it, each in [0, 1]; or,
    /// outside the grid, `p` minus its closest grid point (non-zero).
    #[inline]
    fn locate(&self, p: &Point3) -> Result<([usize; 3], [Real; 3]), Vec3> {
        // A NaN coordinate is neither below nor above, so it stays inside and reads NaN.
        if (0..3).any(|a| p[a] < self.origin[a] || p[a] > self.top[a]) {
            let c = p
                .coords
                .zip_zip_map(&self.origin.coords, &self.top.coords, |x, l, h| {
                    x.clamp(l, h)
                });
            return Err(p.coords - c);
        }
        let mut cell = [0usize; 3];
        let mut t = [0.0; 3];
        for a in 0..3 {
            // u ≥ 0 here, so truncation is the floor (and a NaN reads cell 0), without
            // baseline x86-64's call to libm's `floor`.
            let u = (p[a] - self.origin[a]) / self.spacing;
            let i = (u as usize).min(self.dims[a] - 2);
            cell[a] = i;
            t[a] = (u - i as Real).clamp(0.0, 1.0);
        }
        Ok((cell, t))
    }

    /// A value never above the sampled field's own D(p) when that field is 1-Lipschitz:
    /// D̃(p) − e(p) inside the grid, the outside bound beyond it (module docs, "A rigorous
    /// lower bound").
    pub fn lower_bound(&self, p: &Point3) -> Real {
        let ([x, y, z], t) = match self.locate(p) {
            Ok(cell) => cell,
            // The floor is an `f32` node value: its rounding as below.
            Err(out) => {
                return self.outside_floor - self.outside_floor.abs() * 1e-7 - 1e-9 + out.norm()
            }
        };
        let mut value = 0.0;
        let mut error = 0.0;
        let mut largest: Real = 0.0;
        for (a, b, c) in (0..8).map(|k| (k & 1, (k >> 1) & 1, k >> 2)) {
            let (da, db, dc) = (t[0] - a as Real, t[1] - b as Real, t[2] - c as Real);
            let w = (1.0 - da.abs()) * (1.0 - db.abs()) * (1.0 - dc.abs());
            let node = self.at(x + a, y + b, z + c);
            value += w * node;
            error += w * (da * da + db * db + dc * dc).sqrt();
            largest = largest.max(node.abs());
        }
        // f32 keeps 24 bits: each node is within 2⁻²⁴·|D| of the field, plus the sums' rounding.
        value - error * self.spacing - largest * 1e-7 - 1e-9
    }

    /// D̃ at `p`, with the lower bound outside the grid: [`SdfGrid::value_and_gradient`]'s
    /// value by the same arithmetic, so the two agree to the bit. Written out twice: a shared
    /// cell-reading helper returning the eight nodes made the lying cracker box's refinement
    /// 7 % slower.
    pub fn value(&self, p: &Point3) -> Real {
        let ([x, y, z], t) = match self.locate(p) {
            Ok(cell) => cell,
            Err(out) => return self.outside_floor + out.norm(),
        };
        let (dx, dxy) = (self.dims[0], self.dims[0] * self.dims[1]);
        let base = (z * self.dims[1] + y) * dx + x;
        let n = &self.values[base..=base + dxy + dx + 1];
        let v = |k: usize| n[k] as Real;
        let (c000, c100, c010, c110) = (v(0), v(1), v(dx), v(dx + 1));
        let (c001, c101, c011, c111) = (v(dxy), v(dxy + 1), v(dxy + dx), v(dxy + dx + 1));
        let [u, s, w] = t;
        let lerp = |a: Real, b: Real, t: Real| a + (b - a) * t;
        let (x00, x10) = (lerp(c000, c100, u), lerp(c010, c110, u));
        let (x01, x11) = (lerp(c001, c101, u), lerp(c011, c111, u));
        let (y0, y1) = (lerp(x00, x10, s), lerp(x01, x11, s));
        lerp(y0, y1, w)
    }

    /// D̃ and ∇D̃ at `p` (module docs), with the lower bound outside the grid.
    pub fn value_and_gradient(&self, p: &Point3) -> (Real, Vec3) {
        let ([x, y, z], t) = match self.locate(p) {
            Ok(cell) => cell,
            Err(out) => {
                let r = out.norm();
                return (self.outside_floor + r, out / r);
            }
        };
        // The cell's eight nodes, read from one slice: x + 1, y + 1 and z + 1 are offsets 1, dx
        // and dxy from its lowest node.
        let (dx, dxy) = (self.dims[0], self.dims[0] * self.dims[1]);
        let base = (z * self.dims[1] + y) * dx + x;
        let n = &self.values[base..=base + dxy + dx + 1];
        let v = |k: usize| n[k] as Real;
        let (c000, c100, c010, c110) = (v(0), v(1), v(dx), v(dx + 1));
        let (c001, c101, c011, c111) = (v(dxy), v(dxy + 1), v(dxy + dx), v(dxy + dx + 1));
        let [u, s, w] = t;
        let lerp = |a: Real, b: Real, t: Real| a + (b - a) * t;
        // Along x first, then y, then z; the gradient by differentiating each stage.
        let (x00, x10) = (lerp(c000, c100, u), lerp(c010, c110, u));
        let (x01, x11) = (lerp(c001, c101, u), lerp(c011, c111, u));
        let (y0, y1) = (lerp(x00, x10, s), lerp(x01, x11, s));
        let value = lerp(y0, y1, w);
        let gx0 = lerp(c100 - c000, c110 - c010, s);
        let gx1 = lerp(c101 - c001, c111 - c011, s);
        let gx = lerp(gx0, gx1, w);
        let gy = lerp(x10 - x00, x11 - x01, w);
        let gz = y1 - y0;
        (value, Vec3::new(gx, gy, gz) / self.spacing)
    }
}

impl SignedDistanceField for SdfGrid {
    fn distance(&self, p: &Point3) -> Real {
        self.value(p)
    }

    /// D̃, the normal ∇D̃/‖∇D̃‖ and the closest point estimate x − D̃·n̂.
    fn query(&self, p: &Point3) -> SdfQuery {
        let (distance, g) = self.value_and_gradient(p);
        let norm = g.norm();
        let normal = if norm > 1e-12 { g / norm } else { Vec3::z() };
        SdfQuery {
            distance,
            closest: p - normal * distance,
            normal,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::field::{HalfSpaceField, SphereField};

    #[test]
    fn a_plane_is_reproduced_exactly_inside_the_grid() {
        // Trilinear interpolation is exact for an affine field.
        let n = Vec3::new(1.0, 2.0, -0.5).normalize();
        let field = HalfSpaceField {
            normal: n,
            offset: 0.01,
        };
        let lo = Point3::new(-0.02, -0.02, -0.02);
        let grid = SdfGrid::build(&field, lo, Point3::new(0.02, 0.02, 0.02), 0.01, 0.003).unwrap();
        for k in 0..50 {
            let t = k as Real;
            let p = Point3::new(
                0.025 * (0.7 * t).sin(),
                0.025 * (1.3 * t).cos(),
                0.02 * t.sin(),
            );
            let q = grid.query(&p);
            let exact = field.query(&p).distance;
            // Within the band (and the interpolation's reach of it) exact; beyond it a lower
            // bound within √3·H of D.
            if exact.abs() < EXACT_BAND - 0.003 {
                assert!((q.distance - exact).abs() < 1e-6, "{p:?}");
                assert!((q.normal - n).norm() < 1e-5);
            } else {
                assert!(q.distance <= exact + 1e-6 && q.distance >= exact - far_slack(0.003));
            }
        }
    }

    /// The value-only read is the full read's value to the bit, inside the grid and beyond it
    /// (a probe's distance and its witness's, queried apart, must agree).
    #[test]
    fn the_value_alone_is_the_full_reads_value() {
        let ball = SphereField {
            center: Point3::new(0.003, -0.002, 0.001),
            radius: 0.012,
        };
        let lo = Point3::new(-0.02, -0.02, -0.02);
        let grid = SdfGrid::build(&ball, lo, Point3::new(0.02, 0.02, 0.02), 0.002, 0.004).unwrap();
        let mut outside = 0;
        for k in 0..400 {
            let t = k as Real;
            let p = Point3::new(
                0.03 * (0.37 * t).sin(),
                0.03 * (0.91 * t).cos(),
                0.026 * (0.53 * t).sin(),
            );
            outside += usize::from(grid.locate(&p).is_err());
            let (v, _) = grid.value_and_gradient(&p);
            assert_eq!(grid.value(&p).to_bits(), v.to_bits(), "{p:?}");
            assert_eq!(
                grid.distance(&p).to_bits(),
                grid.query(&p).distance.to_bits()
            );
        }
        assert!(outside > 0 && outside < 400, "{outside} of 400 outside");
    }

    /// The most a node beyond the band undercuts D (module docs): √3·H for H = 4h.
    fn far_slack(h: Real) -> Real {
        3f64.sqrt() * COARSE as Real * h + 1e-6
    }

    /// Far from a ball the nodes hold lower bounds of its distance within √3·H, and within
    /// `EXACT_BAND` of its surface its exact distance; some nodes do take the bound.
    #[test]
    fn nodes_beyond_the_band_hold_lower_bounds_and_those_within_it_the_field() {
        let ball = SphereField {
            center: Point3::new(0.003, -0.001, 0.002),
            radius: 0.02,
        };
        let (lo, hi) = (
            Point3::new(-0.05, -0.05, -0.05),
            Point3::new(0.05, 0.05, 0.05),
        );
        let h = 0.002;
        let grid = SdfGrid::build(&ball, lo, hi, 0.02, h).unwrap();
        let [nx, ny, nz] = grid.dims();
        let (glo, _) = grid.bounds();
        let mut bounded = 0;
        for z in 0..nz {
            for y in 0..ny {
                for x in 0..nx {
                    let p = glo + Vec3::new(x as Real, y as Real, z as Real) * h;
                    let exact = ball.query(&p).distance;
                    let v = grid.at(x, y, z);
                    if exact.abs() <= EXACT_BAND {
                        assert!((v - exact).abs() < 1e-6, "{p:?}: {v} against {exact}");
                    } else {
                        assert!(v <= exact + 1e-6 && v >= exact - far_slack(h), "{p:?}");
                    }
                    if v < exact - 1e-5 {
                        bounded += 1;
                    }
                }
            }
        }
        assert!(bounded > nx * ny * nz / 4, "{bounded} of {}", nx * ny * nz);
    }

    #[test]
    fn a_ball_is_matched_to_the_curvature_error_bound() {
        let ball = SphereField {
            center: Point3::new(0.001, -0.002, 0.0),
            radius: 0.033,
        };
        let (lo, hi) = (
            Point3::new(-0.035, -0.035, -0.035),
            Point3::new(0.035, 0.035, 0.035),
        );
        let h = 0.0015;
        let grid = SdfGrid::build(&ball, lo, hi, 0.01, h).unwrap();
        let mut worst: Real = 0.0;
        for k in 0..2000 {
            let t = k as Real;
            let dir = Vec3::new((0.37 * t).sin(), (0.71 * t).cos(), (0.13 * t).sin()).normalize();
            let r = 0.025 + 0.015 * ((0.011 * t).sin() * 0.5 + 0.5);
            let p = ball.center + dir * r;
            let e = (grid.query(&p).distance - ball.query(&p).distance).abs();
            worst = worst.max(e);
        }
        // h²κ/8 with κ = 1/(smallest radius queried) and a factor 3 for the three axes.
        assert!(worst < 3.0 * h * h / (8.0 * 0.025), "worst {worst}");
        assert!(worst > 0.0);
        // Outside the grid (the ball lies within [lo, hi]): a lower bound, never above the
        // true distance, and no lower than pad + the distance to the grid.
        let (glo, ghi) = grid.bounds();
        for p in [Point3::new(0.2, 0.0, 0.0), Point3::new(-0.1, 0.3, 0.05)] {
            let q = grid.query(&p);
            let c = Point3::from(
                p.coords
                    .zip_zip_map(&glo.coords, &ghi.coords, |x, l, h| x.clamp(l, h)),
            );
            assert!(q.distance <= ball.query(&p).distance + 1e-9);
            assert!(q.distance >= 0.01 + (p - c).norm() - 1e-6);
        }
    }

    /// The lower bound never exceeds the exact field, anywhere (inside the grid, on nodes,
    /// outside it), and is within √3·h of the interpolant: on a ball and on a box's mesh.
    #[test]
    fn the_lower_bound_is_below_the_field_and_within_its_error_bound() {
        use crate::geometry::primitives::box_mesh;
        use crate::geometry::sdf::ObjectSdf;
        let h = 0.0015;
        let ball = SphereField {
            center: Point3::new(0.001, -0.002, 0.0),
            radius: 0.033,
        };
        let cube = ObjectSdf::new(&box_mesh("box", [0.02, 0.03, 0.01]));
        let fields: [(&dyn SignedDistanceField, Real); 2] = [(&ball, 0.035), (&cube, 0.031)];
        for (field, half) in fields {
            let (lo, hi) = (
                Point3::new(-half, -half, -half),
                Point3::new(half, half, half),
            );
            let grid = SdfGrid::build(field, lo, hi, 0.006, h).unwrap();
            let (glo, ghi) = grid.bounds();
            let (mut slack_sum, mut inside_count) = (0.0, 0);
            for k in 0..4000 {
                let t = k as Real;
                let p = Point3::new(
                    0.045 * (0.37 * t).sin(),
                    0.045 * (0.71 * t + 1.0).cos(),
                    0.045 * (0.13 * t).sin(),
                );
                let exact = field.query(&p).distance;
                let bound = grid.lower_bound(&p);
                assert!(bound <= exact, "{p:?}: bound {bound} above {exact}");
                if (0..3).all(|a| p[a] > glo[a] && p[a] < ghi[a]) {
                    let interpolant = grid.value_and_gradient(&p).0;
                    assert!(interpolant - bound <= 3f64.sqrt() * h + 1e-6);
                    slack_sum += exact - bound;
                    inside_count += 1;
                }
            }
            // Not vacuous: inside the grid, on average within the error bound's scale.
            assert!(inside_count > 500, "{inside_count}");
            let mean = slack_sum / inside_count as Real;
            assert!(mean < 3f64.sqrt() * h, "{mean}");
            // On a node the interpolation error vanishes.
            let node = glo + Vec3::new(7.0, 9.0, 11.0) * h;
            assert!((grid.lower_bound(&node) - field.query(&node).distance).abs() < 1e-6);
        }
    }

    #[test]
    fn bad_parameters_are_errors() {
        let ball = SphereField {
            center: Point3::origin(),
            radius: 0.01,
        };
        let (lo, hi) = (
            Point3::new(-0.01, -0.01, -0.01),
            Point3::new(0.01, 0.01, 0.01),
        );
        assert!(matches!(
            SdfGrid::build(&ball, lo, hi, 0.01, 0.0),
            Err(SdfGridError::BadLength {
                name: "spacing",
                ..
            })
        ));
        assert!(matches!(
            SdfGrid::build(&ball, hi, lo, 0.01, 0.001),
            Err(SdfGridError::BadBounds)
        ));
        assert!(matches!(
            SdfGrid::build(&ball, lo, hi, 10.0, 1e-4),
            Err(SdfGridError::TooLarge { .. })
        ));
    }

    #[test]
    fn a_grid_read_back_is_the_built_one_and_a_changed_node_is_found() {
        // A ball far larger than the exact band, so both kinds of node are checked.
        let ball = SphereField {
            center: Point3::new(0.001, -0.002, 0.0005),
            radius: 0.06,
        };
        let (lo, hi) = (
            Point3::new(-0.06, -0.06, -0.06),
            Point3::new(0.06, 0.06, 0.06),
        );
        let built = SdfGrid::build(&ball, lo, hi, 0.01, 0.004).unwrap();
        assert_eq!(built.disagreement(&ball, 500), None);
        let back = SdfGrid::from_values(lo, hi, 0.01, 0.004, built.values().to_vec()).unwrap();
        assert_eq!(back.bounds(), built.bounds());
        assert_eq!(back.dims(), built.dims());
        for k in 0..40 {
            let t = k as Real;
            let p = Point3::new(
                0.07 * (0.9 * t).sin(),
                0.07 * (1.7 * t).cos(),
                0.05 * (0.4 * t).sin(),
            );
            assert_eq!(back.value_and_gradient(&p), built.value_and_gradient(&p));
            assert_eq!(
                back.lower_bound(&p).to_bits(),
                built.lower_bound(&p).to_bits()
            );
        }
        // One first-pass node off by a micrometre, then every node: found.
        let mut values = built.values().to_vec();
        values[0] += 1e-6;
        let one = SdfGrid::from_values(lo, hi, 0.01, 0.004, values).unwrap();
        // The first check reads the first node.
        assert!(one.disagreement(&ball, 1).is_some());
        let raised: Vec<f32> = built.values().iter().map(|v| v + 1e-6).collect();
        let all = SdfGrid::from_values(lo, hi, 0.01, 0.004, raised).unwrap();
        assert!(all.disagreement(&ball, 1).is_some());
        // Values that do not fill the grid, or are not finite.
        assert!(matches!(
            SdfGrid::from_values(lo, hi, 0.01, 0.004, vec![0.0; 7]),
            Err(SdfGridError::WrongCount { got: 7, .. })
        ));
        let mut nan = built.values().to_vec();
        nan[3] = f32::NAN;
        assert!(matches!(
            SdfGrid::from_values(lo, hi, 0.01, 0.004, nan),
            Err(SdfGridError::NonFinite { .. })
        ));
    }
}
