//! Candidate contact points, the network-input cloud, and the hand's span (paper §3.3.1).
//!
//! - Candidates: `n` well-spread surface points with their normals (exactly `n` by weighted
//!   sample elimination, [`crate::geometry::sample::sample_poisson_count`]), placed in the
//!   world by the rest pose; the points within `table_margin` of the table (z < margin) are left out, since no fingertip
//!   reaches under the object.
//! - Cloud: the same sampler with another seed and `cloud_points` points, world frame, table at
//!   z = 0, the face on the table left out ([`crate::geometry::camera::complete_cloud`]):
//!   the input the network sees, as `infer` observes a mesh.
//! - Hand span: the largest distance between each pair of planner tip centres over the joint
//!   ranges, estimated from forward kinematics at random joint values. A contact pair further
//!   apart than that (plus twice the band's depth, since contacts lie up to d_max from the
//!   tip centres) cannot be reached by that pair of fingers.

use crate::geometry::camera::sample_above_table;
use crate::geometry::object::Object;
use crate::geometry::patch::{patch_normal_world, PatchConfig};
use crate::geometry::sample::SampleError;
use crate::geometry::sdf::ObjectSdf;
use crate::hand::{HandConfig, HandModel, Kinematics};
use crate::math::{Iso3, Point3, Real, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Surface points with outward unit normals, world frame.
#[derive(Clone, Debug, PartialEq)]
pub struct SurfacePoints {
    /// Points, metres.
    pub points: Vec<Point3>,
    /// Unit outward normals, same length.
    pub normals: Vec<Vec3>,
}

impl SurfacePoints {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when there are no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

/// `n` surface points of `object` placed by `body_to_world` (module docs), unfiltered.
pub fn sample_surface(
    object: &Object,
    body_to_world: &Iso3,
    n: usize,
    seed: u64,
) -> Result<SurfacePoints, SampleError> {
    sample_candidates(object, body_to_world, n, Real::NEG_INFINITY, seed)
}

/// The candidate set: `n` points sampled on the whole surface, those below `table_margin`
/// (world z) left out, the rest in sampling order (the sampler of the complete cloud,
/// [`sample_above_table`], with the candidates' own margin).
pub fn sample_candidates(
    object: &Object,
    body_to_world: &Iso3,
    n: usize,
    table_margin: Real,
    seed: u64,
) -> Result<SurfacePoints, SampleError> {
    let (points, normals) = sample_above_table(object, body_to_world, n, table_margin, seed)?;
    Ok(SurfacePoints { points, normals })
}

/// The candidates a pad can rest on: those whose contact patch of radius
/// `patch.radius + slack` has a stable normal ([`crate::geometry::patch`]; `slack` covers
/// how far the final contact may slide from the candidate), each with its normal replaced
/// by the patch normal, which is the normal the certificate's wrench QP uses. Points on an
/// edge or a rim would fail the certificate's normal-stability check after the whole IK
/// and bilevel work; they are dropped here instead. Returns the kept points in input order
/// and how many were dropped.
pub fn stable_candidates(
    cands: &SurfacePoints,
    sdf: &ObjectSdf,
    body_to_world: &Iso3,
    patch: &PatchConfig,
    slack: Real,
) -> (SurfacePoints, usize) {
    let wide = PatchConfig {
        radius: patch.radius + slack,
        ..*patch
    };
    keep_candidates(cands, |p, _| {
        patch_normal_world(sdf, body_to_world, p, wide.radius)
            .ok()
            .filter(|n| n.is_stable(&wide))
            .map(|n| n.normal)
    })
}

/// The candidates for which `keep` gives a normal, each with that normal, in input order,
/// and how many were dropped.
pub fn keep_candidates(
    cands: &SurfacePoints,
    mut keep: impl FnMut(&Point3, &Vec3) -> Option<Vec3>,
) -> (SurfacePoints, usize) {
    let mut kept = SurfacePoints {
        points: Vec::with_capacity(cands.len()),
        normals: Vec::with_capacity(cands.len()),
    };
    for (p, n) in cands.points.iter().zip(&cands.normals) {
        if let Some(normal) = keep(p, n) {
            kept.points.push(*p);
            kept.normals.push(normal);
        }
    }
    let dropped = cands.len() - kept.len();
    (kept, dropped)
}

/// Whether a tip centred `offset` out along the outward normal at `point` (world) touches
/// the surface where a pad can rest. With p′ and n̂ the surface point closest to `point` and
/// its normal (as [`crate::optimisation::project_placement`] projects a placement), the tip
/// centred at t = p′ + n̂·offset (IK's target, [`crate::optimisation::ik::targets`]) touches
/// the surface at c = the point closest to t, where the certificate finds its contact. Where
/// the surface curves inward more tightly than `offset` (a can's lid inside its rim), c is
/// not p′ but the rim, and the certificate then rejects the grasp as on an edge after all of
/// IK's work. True when c has a stable normal by `patch` (the certificate's own patch).
pub fn tip_fits(
    sdf: &ObjectSdf,
    body_to_world: &Iso3,
    point: &Point3,
    offset: Real,
    patch: &PatchConfig,
) -> bool {
    let local = body_to_world.inverse_transform_point(point);
    let q = sdf.query(&local);
    let touched = sdf.query(&(q.closest + q.normal * offset)).closest;
    patch_normal_world(sdf, body_to_world, &(body_to_world * touched), patch.radius)
        .is_ok_and(|n| n.is_stable(patch))
}

/// The candidates whose tip fits ([`tip_fits`]), in input order, and how many were dropped.
pub fn fitting_candidates(
    cands: &SurfacePoints,
    sdf: &ObjectSdf,
    body_to_world: &Iso3,
    offset: Real,
    patch: &PatchConfig,
) -> (SurfacePoints, usize) {
    keep_candidates(cands, |p, n| {
        tip_fits(sdf, body_to_world, p, offset, patch).then_some(*n)
    })
}

/// Largest tip-centre distance of each planner-finger pair: `max[a][b]` for fingers a, b in
/// contact order (thumb, index, middle for the Allegro hand).
#[derive(Clone, Debug, PartialEq)]
pub struct HandSpan {
    /// Symmetric, zero diagonal, metres.
    pub max: Vec<Vec<Real>>,
}

impl HandSpan {
    /// Estimates the span from `samples` joint vectors drawn uniformly within the limits (held
    /// joints at their values), deterministic in `seed`. The sampled maximum is at most the
    /// true one; `slack` (metres, added to every entry) covers the gap.
    pub fn estimate(model: &HandModel, samples: usize, slack: Real, seed: u64) -> Self {
        let k = model.planner_fingers.len();
        let mut max = vec![vec![0.0; k]; k];
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut q = HandConfig::neutral(model, Iso3::identity());
        let mut kin = Kinematics::new(model, &q);
        for _ in 0..samples {
            for (v, j) in q.joints.iter_mut().zip(&model.joints) {
                *v = if j.upper > j.lower {
                    rng.random_range(j.lower..=j.upper)
                } else {
                    j.lower
                };
            }
            for &(j, v) in &model.held_joints {
                q.joints[j] = v;
            }
            kin.update(model, &q);
            let tips = kin.planner_tip_centers(model);
            for a in 0..k {
                for b in a + 1..k {
                    let d = (tips[a] - tips[b]).norm();
                    if d > max[a][b] {
                        max[a][b] = d;
                        max[b][a] = d;
                    }
                }
            }
        }
        for (a, row) in max.iter_mut().enumerate() {
            for (b, v) in row.iter_mut().enumerate() {
                if a != b {
                    *v += slack;
                }
            }
        }
        Self { max }
    }

    /// True when contacts `p` (contact order) may be reached: each pair no further apart than
    /// its span plus `2 · depth` (contacts lie up to `depth` from their tip centres).
    pub fn admits(&self, p: &[Point3], depth: Real) -> bool {
        for a in 0..p.len() {
            for b in a + 1..p.len() {
                if (p[a] - p[b]).norm() > self.max[a][b] + 2.0 * depth {
                    return false;
                }
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn candidates_leave_out_the_table_band_and_are_deterministic() {
        let object = Object::from_catalogue("009_gelatin_box", None).unwrap();
        let pose = Iso3::translation(0.0, 0.0, 0.0125);
        let a = sample_candidates(&object, &pose, 200, 0.015, 5).unwrap();
        let b = sample_candidates(&object, &pose, 200, 0.015, 5).unwrap();
        assert_eq!(a, b);
        assert!(a.len() < 200 && a.len() > 20, "{}", a.len());
        assert!(a.points.iter().all(|p| p.z >= 0.015));
        let all = sample_surface(&object, &pose, 200, 5).unwrap();
        let low = all.points.iter().filter(|p| p.z < 0.015).count();
        assert_eq!(a.len() + low, 200);
    }

    /// Distance from a point on the surface of the axis-aligned box `[lo, hi]` to the nearest
    /// edge of the face it lies on.
    fn edge_distance(p: &Point3, lo: &Point3, hi: &Point3) -> Real {
        let gaps: Vec<Real> = (0..3).map(|a| (p[a] - lo[a]).min(hi[a] - p[a])).collect();
        // The face is the axis with the smallest gap; the edge distance is the smaller of the
        // other two.
        let face = (0..3).min_by(|&a, &b| gaps[a].total_cmp(&gaps[b])).unwrap();
        (0..3)
            .filter(|&a| a != face)
            .map(|a| gaps[a])
            .fold(Real::INFINITY, Real::min)
    }

    /// A slab whose floor (z = 20 mm, x < 0) meets a 3 mm step (x ≥ 0): a tip centred
    /// o = 10 mm above the floor at a distance s from the step is nearer the step's convex top
    /// edge, (s² + (o − 3 mm)²)^½ < o, exactly when s < √51 mm ≈ 7.14 mm.
    fn step_slab() -> Object {
        let outline = [
            (-0.06, 0.0),
            (0.03, 0.0),
            (0.03, 0.023),
            (0.0, 0.023),
            (0.0, 0.02),
            (-0.06, 0.02),
        ];
        let ring = |y: Real| -> Vec<Point3> {
            outline
                .iter()
                .rev()
                .map(|&(x, z)| Point3::new(x, y, z))
                .collect()
        };
        let centre = |y: Real| Point3::new(0.001, y, 0.01);
        let mesh = crate::geometry::primitives::loft(
            "step slab",
            &[ring(-0.04), ring(0.04)],
            centre(-0.04),
            centre(0.04),
        );
        Object::from_mesh("step slab", mesh, Iso3::identity(), 0.1)
    }

    #[test]
    fn a_tip_fits_on_a_floor_only_where_it_clears_the_step_beside_it() {
        let slab = step_slab();
        let pose = Iso3::identity();
        assert!(slab.sdf.signed_distance(&Point3::new(-0.03, 0.0, 0.01)) < 0.0);
        let patch = PatchConfig::default();
        let fits =
            |x: Real, z: Real| tip_fits(&slab.sdf, &pose, &Point3::new(x, 0.0, z), 0.01, &patch);
        // The boundary is at s = 7.14 mm; below it the tip touches the step's edge.
        for s in [0.002, 0.004, 0.006, 0.0068] {
            assert!(!fits(-s, 0.02), "s = {s}");
        }
        for s in [0.0076, 0.009, 0.012, 0.03] {
            assert!(fits(-s, 0.02), "s = {s}");
        }
        // The step's own top, 15 mm from its edges, and a floor point with no step nearby
        // under a shallower tip (o = 5 mm: the edge is nearer only for s < √21 mm ≈ 4.58 mm).
        assert!(fits(0.015, 0.023));
        assert!(tip_fits(
            &slab.sdf,
            &pose,
            &Point3::new(-0.005, 0.0, 0.02),
            0.005,
            &patch
        ));
        assert!(!tip_fits(
            &slab.sdf,
            &pose,
            &Point3::new(-0.004, 0.0, 0.02),
            0.005,
            &patch
        ));
        let cands = SurfacePoints {
            points: [0.002, 0.009, 0.004, 0.012]
                .iter()
                .map(|&s| Point3::new(-s, 0.0, 0.02))
                .collect(),
            normals: vec![Vec3::z(); 4],
        };
        let (kept, dropped) = fitting_candidates(&cands, &slab.sdf, &pose, 0.01, &patch);
        assert_eq!(dropped, 2);
        assert_eq!(kept.points, vec![cands.points[1], cands.points[3]]);
    }

    #[test]
    fn stable_candidates_keep_the_faces_and_drop_the_edges_of_a_box() {
        // The built-in gelatin box: a box, so the patch analysis of `geometry::patch` gives
        // the answer. A 6 mm patch (4 mm + 2 mm slack) varies by more than 20° when its centre
        // lies within about 0.93 × 6 = 5.6 mm of an edge, and by 0 on a face farther than 6 mm.
        let object = Object::from_catalogue("009_gelatin_box", None).unwrap();
        let pose = Iso3::translation(0.0, 0.0, 0.0125);
        let cands = sample_surface(&object, &pose, 600, 3).unwrap();
        let patch = PatchConfig::default();
        let (kept, dropped) = stable_candidates(&cands, &object.sdf, &pose, &patch, 0.002);
        assert_eq!(kept.len() + dropped, cands.len());
        let (lo, hi) = object.mesh.aabb().unwrap();
        let mut kept_iter = kept.points.iter().zip(&kept.normals).peekable();
        let (mut near_kept, mut far_dropped) = (0, 0);
        for (p, n) in cands.points.iter().zip(&cands.normals) {
            let body = pose.inverse_transform_point(p);
            let d = edge_distance(&body, &lo, &hi);
            let is_kept = kept_iter.peek().is_some_and(|(k, _)| *k == p);
            if is_kept {
                let (_, kn) = kept_iter.next().unwrap();
                // On a flat face the patch normal is the face normal.
                if d > 0.0065 {
                    assert!((kn - n).norm() < 1e-6, "{kn} vs {n}");
                }
                near_kept += usize::from(d < 0.0055);
            } else {
                far_dropped += usize::from(d > 0.0065);
            }
        }
        assert!(
            kept_iter.next().is_none(),
            "kept points keep the input order"
        );
        assert_eq!(
            near_kept, 0,
            "a candidate within 5.5 mm of an edge was kept"
        );
        assert_eq!(
            far_dropped, 0,
            "a candidate farther than 6.5 mm from an edge was dropped"
        );
        assert!(
            dropped > 50 && kept.len() > 300,
            "{dropped} dropped, {} kept",
            kept.len()
        );
    }

    #[test]
    fn hand_span_is_symmetric_and_bounds_sampled_configurations() {
        let model = HandModel::allegro_right();
        let span = HandSpan::estimate(&model, 5000, 0.0, 1);
        assert_eq!(span.max.len(), 3);
        for a in 0..3 {
            assert_eq!(span.max[a][a], 0.0);
            for b in 0..3 {
                assert_eq!(span.max[a][b], span.max[b][a]);
            }
        }
        // Index and middle sit side by side: their span is the smallest.
        assert!(span.max[1][2] < span.max[0][1] && span.max[1][2] < span.max[0][2]);
        // Independent configurations never exceed the estimate by much.
        let other = HandSpan::estimate(&model, 2000, 0.0, 99);
        for a in 0..3 {
            for b in 0..3 {
                assert!(other.max[a][b] <= span.max[a][b] + 0.005);
            }
        }
    }
}
