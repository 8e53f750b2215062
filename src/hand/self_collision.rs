//! Self-collision: signed distances between the hand's own collision shapes.
//!
//! # Which pairs
//! Links joined by a fixed joint form one rigid body. Two shapes are a *pair* when they sit
//! on different bodies that no joint connects (neither body is the other's parent): finger
//! against finger, a finger's outer links against the palm, the thumb against the index.
//! Shapes on a body and on its parent body overlap at the joint by design, and so do pairs
//! that already overlap at the zero configuration (joints at 0, clamped to their limits):
//! both are left out. The Allegro hand has no pair of the second kind (tested).
//!
//! # Distance and gradient
//! For shapes A and B, φ = parry's signed distance (`query::contact`, negative: penetration
//! depth) with witness points a ∈ A, b ∈ B and unit normal n̂ from A towards B. To first order
//! φ changes by n̂ᵀ (J_b − J_a) δ, with J_a, J_b the point Jacobians of the material points at
//! a and b ([`Kinematics::point_jacobian`]); exact where the witness pair is unique.
//! Pairs whose bounding balls are farther apart than `reach` are not computed: their
//! clearance is at least that.

use super::collision::HandCollider;
use super::kinematics::Kinematics;
use super::model::{HandModel, JointKind};
use super::HandConfig;
use crate::math::{iso_to_parry, point_from_glam, vec_from_glam, Iso3, Point3, Real, Vec3};
use nalgebra::DVector;

/// The clearance between the two shapes of one self-collision pair.
#[derive(Clone, Debug)]
pub struct PairClearance {
    /// Index of the first shape in [`HandCollider::shapes`].
    pub a: usize,
    /// Index of the second shape.
    pub b: usize,
    /// Signed distance, metres (negative: penetration depth).
    pub distance: Real,
    /// Witness point on `a` (world).
    pub on_a: Point3,
    /// Witness point on `b` (world).
    pub on_b: Point3,
    /// Unit normal from `a` towards `b`.
    pub normal: Vec3,
    /// ∂φ/∂δ, length 6 + n (empty without gradients).
    pub gradient: DVector<Real>,
}

/// The pairs of shapes that must not overlap.
#[derive(Clone, Debug)]
pub struct SelfCollision {
    /// Shape index pairs (`a < b`).
    pub pairs: Vec<(usize, usize)>,
}

impl SelfCollision {
    /// The pairs of `collider`'s shapes on bodies that no joint connects and that do not
    /// already overlap at the zero configuration (module docs).
    pub fn new(model: &HandModel, collider: &HandCollider) -> Self {
        let body = rigid_bodies(model);
        let parent_body = |b: usize| model.links[b].parent.map(|p| body[p]);
        let mut candidates = Vec::new();
        for a in 0..collider.shapes.len() {
            for b in a + 1..collider.shapes.len() {
                let (ba, bb) = (body[collider.shapes[a].link], body[collider.shapes[b].link]);
                if ba != bb && parent_body(ba) != Some(bb) && parent_body(bb) != Some(ba) {
                    candidates.push((a, b));
                }
            }
        }
        let zero = Kinematics::new(model, &HandConfig::neutral(model, Iso3::identity()));
        let pose = |s: usize| collider.shape_pose(&zero, s);
        // A pair whose distance cannot be computed is kept, so that it is checked.
        candidates.retain(|&(a, b)| {
            let d = distance(collider, a, b, &pose(a), &pose(b)).0;
            d >= 0.0 || d.is_nan()
        });
        Self { pairs: candidates }
    }

    /// The clearance of every pair whose bounding balls are within `reach` of each other
    /// (all pairs for `reach = ∞`), with gradients unless the collider's
    /// [`super::collision::ClearanceConfig::gradients`] is off.
    pub fn evaluate(
        &self,
        model: &HandModel,
        collider: &HandCollider,
        kin: &Kinematics,
        reach: Real,
    ) -> Vec<PairClearance> {
        let mut out = Vec::new();
        for &(a, b) in &self.pairs {
            let (pa, pb) = (collider.shape_pose(kin, a), collider.shape_pose(kin, b));
            if ball_gap(collider, a, b, &pa, &pb) >= reach {
                continue;
            }
            let mut c = pair_clearance(collider, a, b, &pa, &pb);
            if collider.config.gradients {
                c.gradient = pair_gradient(model, collider, kin, &c);
            }
            out.push(c);
        }
        out
    }
}

/// The gap between the bounding balls of shapes `a` and `b` at world poses `pa`, `pb`: their
/// clearance is at least this.
pub fn ball_gap(collider: &HandCollider, a: usize, b: usize, pa: &Iso3, pb: &Iso3) -> Real {
    (pa.translation.vector - pb.translation.vector).norm()
        - collider.shapes[a].bounding_radius()
        - collider.shapes[b].bounding_radius()
}

/// The clearance of shapes `a` and `b` at world poses `pa`, `pb`, without its gradient.
pub fn pair_clearance(
    collider: &HandCollider,
    a: usize,
    b: usize,
    pa: &Iso3,
    pb: &Iso3,
) -> PairClearance {
    let (distance, on_a, on_b, normal) = distance(collider, a, b, pa, pb);
    PairClearance {
        a,
        b,
        distance,
        on_a,
        on_b,
        normal,
        gradient: DVector::zeros(0),
    }
}

/// ∂φ/∂δ = n̂ᵀ (J_b − J_a) of a pair clearance (module docs), the gradient
/// [`SelfCollision::evaluate`] gives it.
pub fn pair_gradient(
    model: &HandModel,
    collider: &HandCollider,
    kin: &Kinematics,
    c: &PairClearance,
) -> DVector<Real> {
    let ja = kin.point_jacobian(model, collider.shapes[c.a].link, &c.on_a);
    let jb = kin.point_jacobian(model, collider.shapes[c.b].link, &c.on_b);
    DVector::from_iterator(
        ja.ncols(),
        (0..ja.ncols()).map(|k| c.normal.dot(&(jb.column(k) - ja.column(k)))),
    )
}

/// φ, the witness points and the normal from `a` towards `b` of shapes `a` and `b` at
/// world poses `pa` and `pb`.
fn distance(
    collider: &HandCollider,
    a: usize,
    b: usize,
    pa: &Iso3,
    pb: &Iso3,
) -> (Real, Point3, Point3, Vec3) {
    let far = 1.0;
    match parry3d_f64::query::contact(
        &iso_to_parry(pa),
        collider.shapes[a].parry_shape().as_ref(),
        &iso_to_parry(pb),
        collider.shapes[b].parry_shape().as_ref(),
        far,
    ) {
        Ok(Some(c)) => (
            c.dist,
            point_from_glam(c.point1),
            point_from_glam(c.point2),
            vec_from_glam(c.normal1),
        ),
        // Every hand shape is convex, so parry answers; a failure is no clearance.
        _ => {
            let (ca, cb) = (
                Point3::from(pa.translation.vector),
                Point3::from(pb.translation.vector),
            );
            (
                Real::NAN,
                ca,
                cb,
                (cb - ca).try_normalize(0.0).unwrap_or(Vec3::z()),
            )
        }
    }
}

/// For each link, the index of the link that roots its rigid body (the nearest ancestor, or
/// itself, not attached by a fixed joint).
fn rigid_bodies(model: &HandModel) -> Vec<usize> {
    let mut body = Vec::with_capacity(model.links.len());
    for (l, link) in model.links.iter().enumerate() {
        body.push(match (link.joint, link.parent) {
            (JointKind::Fixed, Some(p)) => body[p],
            _ => l,
        });
    }
    body
}
