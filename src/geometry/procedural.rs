//! Seeded procedural objects: random closed shapes that the Allegro hand can span, for
//! datasets beyond the six catalogue objects (`gen_dataset --objects procedural:N`).
//!
//! Shape `k` of a run seeded with `s` is named `procedural_kkkk` (four digits, more when
//! needed) and depends only on `(s, k)`: its kind cycles through [`ProceduralKind::ALL`] by
//! `k`, and its dimensions and density are drawn from a ChaCha8 stream seeded by
//! [`named_seed`]`(s, "procedural", "shape", k)`. So `procedural:5` is a prefix of
//! `procedural:10`, and adding shapes never changes the earlier ones.
//!
//! # Sizes
//! Every bounding-box side lies in [[`MIN_SIDE`], [`MAX_SIDE`]] = 3–20 cm, and at least one
//! side (the grasp width) is at most [`MAX_GRASP_WIDTH`] = 10 cm, inside the Allegro's
//! thumb-to-finger span of about 3–12 cm.
//!
//! # Mass
//! Uniform density drawn in [[`MIN_DENSITY`], [`MAX_DENSITY`]] = 200–1200 kg/m³ (foam to
//! dense plastic), times the mesh's enclosed volume.

use super::mesh::Mesh;
use super::object::Object;
use super::primitives::{box_mesh, cylinder_mesh, loft, revolve};
use crate::math::{Iso3, Point3, Real, Vec3};
use crate::seed::named_seed;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// Smallest bounding-box side of a procedural shape, metres.
pub const MIN_SIDE: Real = 0.03;
/// Largest bounding-box side of a procedural shape, metres.
pub const MAX_SIDE: Real = 0.20;
/// Every procedural shape has a bounding-box side at most this long, metres.
pub const MAX_GRASP_WIDTH: Real = 0.10;
/// Lightest density drawn, kg/m³.
pub const MIN_DENSITY: Real = 200.0;
/// Heaviest density drawn, kg/m³.
pub const MAX_DENSITY: Real = 1200.0;

/// Segments around the round shapes: a polygon of 64 sides holds 99.8 % of the disc's area.
const SEGMENTS: usize = 64;
/// Rings from pole to pole of the ellipsoid and superquadric (even, so the equator is a ring).
const RINGS: usize = 48;
/// Rings over each capsule hemisphere.
const CAP_RINGS: usize = 16;
/// Points around the torus segment's tube.
const TUBE_SEGMENTS: usize = 32;

/// The prefix of an `--objects` entry that asks for procedural shapes.
pub const SPEC_PREFIX: &str = "procedural:";

/// A `procedural:N` or `procedural:N@SEED` entry that cannot be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ProceduralError {
    /// The count or the seed is not a number, or the count is zero.
    #[error("--objects `{spec}`: {reason}; write procedural:N (N ≥ 1 shapes from the run's --seed) or procedural:N@SEED")]
    BadSpec {
        /// The entry as given.
        spec: String,
        /// What is wrong with it.
        reason: String,
    },
}

/// How many procedural shapes, and from which seed (`None`: the run's seed).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ProceduralSpec {
    /// Shapes 0 … count − 1.
    pub count: usize,
    /// Their seed; `None` takes the run's.
    pub seed: Option<u64>,
}

impl ProceduralSpec {
    /// Reads `procedural:N` or `procedural:N@SEED`; `Ok(None)` for any other text (a catalogue
    /// name).
    pub fn parse(spec: &str) -> Result<Option<Self>, ProceduralError> {
        let Some(rest) = spec.strip_prefix(SPEC_PREFIX) else {
            return Ok(None);
        };
        let bad = |reason: String| ProceduralError::BadSpec {
            spec: spec.to_string(),
            reason,
        };
        let (count, seed) = match rest.split_once('@') {
            Some((c, s)) => (c, Some(s)),
            None => (rest, None),
        };
        let count: usize = count
            .parse()
            .map_err(|e| bad(format!("count `{count}`: {e}")))?;
        if count == 0 {
            return Err(bad("the count is 0".into()));
        }
        let seed = seed
            .map(|s| {
                s.parse::<u64>()
                    .map_err(|e| bad(format!("seed `{s}`: {e}")))
            })
            .transpose()?;
        Ok(Some(Self { count, seed }))
    }
}

/// The kinds of procedural shape, in the order shape indices cycle through them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ProceduralKind {
    /// A box.
    Box,
    /// A circular cylinder along z.
    Cylinder,
    /// An ellipsoid `(x/a)² + (y/b)² + (z/c)² = 1`.
    Ellipsoid,
    /// A superquadric (see [`superquadric_mesh`]).
    Superquadric,
    /// A truncated cone along z, wider at the bottom.
    Cone,
    /// A thick circular arc of tube, closed by flat end caps (see [`torus_segment_mesh`]).
    TorusSegment,
    /// A cylinder with hemispherical ends along z.
    Capsule,
}

impl ProceduralKind {
    /// Every kind; shape `k` has kind `ALL[k % 7]`.
    pub const ALL: [ProceduralKind; 7] = [
        Self::Box,
        Self::Cylinder,
        Self::Ellipsoid,
        Self::Superquadric,
        Self::Cone,
        Self::TorusSegment,
        Self::Capsule,
    ];

    /// The kind of shape `index`.
    pub fn of_index(index: usize) -> Self {
        Self::ALL[index % Self::ALL.len()]
    }
}

/// One procedural shape: its mesh (centred near the origin, source `procedural:SEED:INDEX`)
/// and density.
#[derive(Clone, Debug)]
pub struct ProceduralShape {
    /// `procedural_0000`, `procedural_0001`, …
    pub name: String,
    /// The seed it was drawn from.
    pub seed: u64,
    /// Its index under that seed.
    pub index: usize,
    /// Its kind.
    pub kind: ProceduralKind,
    /// Uniform density, kg/m³.
    pub density: Real,
    /// The closed, outward, manifold surface.
    pub mesh: Mesh,
    /// The exact volume of the smooth shape the mesh approximates, m³, where it has a closed
    /// form the tests check against (every kind but the superquadric).
    pub analytic_volume: Option<Real>,
}

impl ProceduralShape {
    /// The name of shape `index`.
    pub fn name_of(index: usize) -> String {
        format!("procedural_{index:04}")
    }

    /// The mesh source of shape `index` under `seed`: `procedural:SEED:INDEX`.
    pub fn source_of(seed: u64, index: usize) -> String {
        format!("procedural:{seed}:{index}")
    }

    /// The `(seed, index)` of a mesh source `procedural:SEED:INDEX`; `None` for any other.
    pub fn parse_source(source: &str) -> Option<(u64, usize)> {
        let (seed, index) = source.strip_prefix(SPEC_PREFIX)?.split_once(':')?;
        Some((seed.parse().ok()?, index.parse().ok()?))
    }

    /// Mass in kg: density × the mesh's enclosed volume.
    pub fn mass(&self) -> Real {
        self.density * self.mesh.volume()
    }

    /// The object to grasp, its body frame the mesh frame.
    pub fn to_object(&self) -> Object {
        Object::from_mesh(
            self.name.clone(),
            self.mesh.clone(),
            Iso3::identity(),
            self.mass(),
        )
    }
}

/// Shapes `0 … n − 1` under `seed` (see the module docs).
pub fn procedural_shapes(seed: u64, n: usize) -> Vec<ProceduralShape> {
    (0..n).map(|k| procedural_shape(seed, k)).collect()
}

/// Shape `index` under `seed`, a function of the two alone.
pub fn procedural_shape(seed: u64, index: usize) -> ProceduralShape {
    let mut rng = ChaCha8Rng::seed_from_u64(named_seed(seed, "procedural", "shape", index));
    let kind = ProceduralKind::of_index(index);
    let source = ProceduralShape::source_of(seed, index);
    let half_width = 0.5 * MAX_GRASP_WIDTH;
    let min_half = 0.5 * MIN_SIDE;
    let mut u = |lo: Real, hi: Real| rng.random_range(lo..=hi);
    let (mesh, analytic_volume) = match kind {
        ProceduralKind::Box => {
            let size = [
                u(MIN_SIDE, MAX_GRASP_WIDTH),
                u(MIN_SIDE, MAX_GRASP_WIDTH),
                u(MIN_SIDE, MAX_SIDE),
            ];
            let m = box_mesh(&source, size.map(|s| 0.5 * s));
            (m, Some(size[0] * size[1] * size[2]))
        }
        ProceduralKind::Cylinder => {
            let (r, h) = (u(min_half, half_width), u(MIN_SIDE, MAX_SIDE));
            (cylinder_mesh(&source, r, h, SEGMENTS), Some(PI * r * r * h))
        }
        ProceduralKind::Ellipsoid => {
            let h = [
                u(min_half, half_width),
                u(min_half, half_width),
                u(min_half, 0.5 * MAX_SIDE),
            ];
            let m = superquadric_mesh(&source, h, 1.0, 1.0, RINGS, SEGMENTS);
            (m, Some(4.0 / 3.0 * PI * h[0] * h[1] * h[2]))
        }
        ProceduralKind::Superquadric => {
            let h = [
                u(min_half, half_width),
                u(min_half, half_width),
                u(min_half, 0.5 * MAX_SIDE),
            ];
            // From nearly a box (0.3; below it the edges turn into creases finer than the
            // mesh) to a pinched diamond (1.5), convex throughout (e < 2).
            let (e1, e2) = (u(0.3, 1.5), u(0.3, 1.5));
            (superquadric_mesh(&source, h, e1, e2, RINGS, SEGMENTS), None)
        }
        ProceduralKind::Cone => {
            let r1 = u(min_half, half_width);
            let r2 = r1 * u(0.2, 0.8);
            let h = u(MIN_SIDE, MAX_SIDE);
            let m = revolve(&source, &[(r1, -0.5 * h), (r2, 0.5 * h)], SEGMENTS);
            (m, Some(PI * h / 3.0 * (r1 * r1 + r1 * r2 + r2 * r2)))
        }
        ProceduralKind::TorusSegment => {
            // ρ ≤ 3 cm keeps the thickness 2ρ within the grasp width; R ≥ 1.6 ρ keeps the
            // hole open and, with the sweep ≤ 270°, the end caps 1.41 R > 2ρ apart.
            let rho = u(min_half, 0.03);
            let big = u(1.6 * rho, 0.5 * MAX_SIDE - rho);
            let sweep = u(FRAC_PI_2, 1.5 * PI);
            let m = torus_segment_mesh(&source, big, rho, sweep, TUBE_SEGMENTS);
            // Pappus: the tube's cross-section area times the length of the arc it sweeps.
            (m, Some(PI * rho * rho * big * sweep))
        }
        ProceduralKind::Capsule => {
            let r = u(min_half, half_width);
            let len = u(0.01, MAX_SIDE - 2.0 * r);
            let m = capsule_mesh(&source, r, len, SEGMENTS);
            (m, Some(PI * r * r * len + 4.0 / 3.0 * PI * r.powi(3)))
        }
    };
    let density = u(MIN_DENSITY, MAX_DENSITY);
    ProceduralShape {
        name: ProceduralShape::name_of(index),
        seed,
        index,
        kind,
        density,
        mesh,
        analytic_volume,
    }
}

/// `sgn(w)·|w|^e`, the signed power of the superquadric parametrisation (`+0.0` at zero, so
/// that points on an axis weld by exact bits).
fn signed_pow(w: Real, e: Real) -> Real {
    if w == 0.0 {
        0.0
    } else {
        w.signum() * w.abs().powf(e)
    }
}

/// The superquadric with half-extents `h = (a, b, c)` and shape exponents `e1` (north–south)
/// and `e2` (east–west): the surface
///
/// `(|x/a|^(2/e2) + |y/b|^(2/e2))^(e2/e1) + |z/c|^(2/e1) = 1`,
///
/// meshed through its parametrisation, with `fᵉ(w) = sgn(w)·|w|^e`,
///
/// `x = a·fᵉ¹(cos η)·fᵉ²(cos ω)`, `y = b·fᵉ¹(cos η)·fᵉ²(sin ω)`, `z = c·fᵉ¹(sin η)`,
///
/// over `rings − 1` latitude rings `η ∈ (−π/2, π/2)` closed by the poles `(0, 0, ±c)` and
/// `segments` longitudes `ω ∈ [0, 2π)`. `e = 1` gives the ellipsoid, `e → 0` the box, `e = 2`
/// the octahedron; between 0 and 2 the solid is convex. The bounding box is `2a × 2b × 2c`
/// when `rings` is even (the equator is a ring) and `segments` a multiple of 4.
pub fn superquadric_mesh(
    source: &str,
    h: [Real; 3],
    e1: Real,
    e2: Real,
    rings: usize,
    segments: usize,
) -> Mesh {
    let [a, b, c] = h;
    let rings: Vec<Vec<Point3>> = (1..rings)
        .map(|i| {
            let eta = -FRAC_PI_2 + PI * i as Real / rings as Real;
            let (ce, z) = (signed_pow(eta.cos(), e1), c * signed_pow(eta.sin(), e1));
            (0..segments)
                .map(|k| {
                    let w = TAU * k as Real / segments as Real;
                    let (cw, sw) = exact_cos_sin(k, segments, w);
                    Point3::new(a * ce * signed_pow(cw, e2), b * ce * signed_pow(sw, e2), z)
                })
                .collect()
        })
        .collect();
    loft(
        source,
        &rings,
        Point3::new(0.0, 0.0, -c),
        Point3::new(0.0, 0.0, c),
    )
}

/// `(cos w, sin w)` for `w = 2π·k/n`, exactly 0 or ±1 on the axes, so the superquadric's
/// extreme points lie exactly on its bounding box.
fn exact_cos_sin(k: usize, n: usize, w: Real) -> (Real, Real) {
    if n.is_multiple_of(4) && (4 * k).is_multiple_of(n) {
        return [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)][4 * k / n];
    }
    (w.cos(), w.sin())
}

/// A capsule along z centred at the origin: a cylinder of `radius` and length `length`
/// between two hemispheres, total length `length + 2·radius`.
pub fn capsule_mesh(source: &str, radius: Real, length: Real, segments: usize) -> Mesh {
    let half = 0.5 * length;
    let mut profile = Vec::with_capacity(2 * CAP_RINGS + 2);
    for i in 0..=CAP_RINGS {
        let t = FRAC_PI_2 * i as Real / CAP_RINGS as Real;
        profile.push((radius * t.sin(), -half - radius * t.cos()));
    }
    for i in (0..=CAP_RINGS).rev() {
        let t = FRAC_PI_2 * i as Real / CAP_RINGS as Real;
        profile.push((radius * t.sin(), half + radius * t.cos()));
    }
    revolve(source, &profile, segments)
}

/// A torus segment: the tube of radius `tube` around the arc of radius `radius` in the xy
/// plane from angle 0 to `sweep` (radians, < 2π), closed by flat discs at both ends.
///
/// The tube's surface is `c(θ) + tube·(cos α·r̂(θ) − sin α·ẑ)` with `c(θ) = radius·r̂(θ)`,
/// `r̂(θ) = (cos θ, sin θ, 0)`; each ring runs counter-clockwise about the arc's tangent
/// `r̂ × (−ẑ)`, so the normals point outward. Rings are spaced at most 2π/64 apart.
///
/// # Panics
/// With `tube ≥ radius` (the tube would cross itself) or fewer than 3 tube segments.
pub fn torus_segment_mesh(
    source: &str,
    radius: Real,
    tube: Real,
    sweep: Real,
    segments: usize,
) -> Mesh {
    assert!(
        tube < radius && segments >= 3,
        "torus segment needs tube < radius"
    );
    let steps = ((sweep / TAU * 64.0).ceil() as usize).max(1);
    let centre = |t: Real| Point3::new(radius * t.cos(), radius * t.sin(), 0.0);
    let rings: Vec<Vec<Point3>> = (0..=steps)
        .map(|i| {
            let t = sweep * i as Real / steps as Real;
            let r_hat = Vec3::new(t.cos(), t.sin(), 0.0);
            (0..segments)
                .map(|k| {
                    let a = TAU * k as Real / segments as Real;
                    centre(t) + tube * (a.cos() * r_hat - a.sin() * Vec3::z())
                })
                .collect()
        })
        .collect();
    loft(source, &rings, centre(0.0), centre(sweep))
}
