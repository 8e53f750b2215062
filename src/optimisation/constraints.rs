//! The kinematic constraints shared by IK and the bilevel step, as hinge residuals.
//!
//! # Math
//! For planner tip i with centre Kᵢ(q), signed distance sᵢ = D(Kᵢ) and outward normal n̂ᵢ,
//! ∂sᵢ/∂δ = n̂ᵢᵀ J_Kᵢ. The distance band of §3.4 (Kᵢ(q) ∈ ∂O as D ∈ [d_min, d_max]) is kept
//! inside the inset band [d_min + ι, d_max − ι] through w_b·max(0, d_min + ι − sᵢ) and
//! w_b·max(0, sᵢ − d_max + ι). Each clearance φₖ of §3.2 (non-tip links to the object, every
//! shape to the table) enters as w_c·max(0, m − φₖ) with gradient −w_c ∇φₖ; a planner tip's
//! pad capsule against the object uses the floor d_min + ι − r instead of m (it may press in
//! as deep as the sphere's band allows) and, when `pad_press_slack` is set and the band is
//! enforced, the coupled hinge φ_pad ≥ (sᵢ − r) − slack (no deeper than its sphere; gradient
//! ∇sᵢ − ∇φ_pad); each
//! self-collision pair φₐᵦ the same hinge as a
//! clearance ([`crate::hand::self_collision`]). Only violated
//! hinges add rows. The constraints hold when every hinge is at most `tolerance` (before
//! weighting).

use super::RefineConfig;
use crate::grasp::Scene;
use crate::hand::collision::{HandCollider, Obstacle, ShapeClearance};
use crate::hand::self_collision::{ball_gap, pair_clearance, pair_gradient};
use crate::hand::Kinematics;
use crate::math::{Iso3, Point3, Real};
use crate::wrench::contact::{tip_contact, TipContact};
use nalgebra::{DVector, Matrix3xX};

/// Which groups of `push_constraints`' hinges exceed the tolerance: IK's own reading of
/// why a configuration fails, on the solvers' field.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Violations {
    /// A planner tip's signed distance outside the inset band.
    pub band: bool,
    /// A shape into the object (a pad deeper than its floor or than its tip sphere).
    pub object: bool,
    /// A shape into the table.
    pub table: bool,
    /// Two hand shapes that no joint connects.
    pub hand: bool,
}

impl Violations {
    /// Every hinge within the tolerance.
    pub fn hold(&self) -> bool {
        !(self.band || self.object || self.table || self.hand)
    }
}

/// Rows of a residual vector under construction.
#[derive(Default)]
pub(crate) struct Rows {
    pub values: Vec<Real>,
    pub gradients: Vec<DVector<Real>>,
}

impl Rows {
    pub fn push(&mut self, value: Real, gradient: DVector<Real>) {
        self.values.push(value);
        self.gradients.push(gradient);
    }

    /// Adds w·(x − t) for a point with Jacobian `jac` (three rows).
    pub fn push_point(&mut self, weight: Real, x: &Point3, t: &Point3, jac: &Matrix3xX<Real>) {
        for a in 0..3 {
            self.push(weight * (x[a] - t[a]), weight * jac.row(a).transpose());
        }
    }
}

/// The planner tips' contacts and centre Jacobians at `kin`.
pub(crate) fn tips(scene: &Scene, kin: &Kinematics) -> (Vec<TipContact>, Vec<Matrix3xX<Real>>) {
    tip_contacts(scene, kin, true)
}

/// The planner tips' contacts at `kin` with empty (3 × 0) Jacobians, for
/// [`push_constraints`] with a [`values_only`] collider: the hinge values without gradients.
pub(crate) fn tip_values(
    scene: &Scene,
    kin: &Kinematics,
) -> (Vec<TipContact>, Vec<Matrix3xX<Real>>) {
    tip_contacts(scene, kin, false)
}

/// The planner tips' contacts at `kin`, with their centre Jacobians when `jacobians`.
fn tip_contacts(
    scene: &Scene,
    kin: &Kinematics,
    jacobians: bool,
) -> (Vec<TipContact>, Vec<Matrix3xX<Real>>) {
    let model = scene.model;
    model
        .planner_fingers
        .iter()
        .map(|&t| {
            let c = kin.fingertip_center(model, t);
            let jac = if jacobians {
                kin.point_jacobian(model, model.fingertips[t].link, &c)
            } else {
                Matrix3xX::zeros(0)
            };
            (
                tip_contact(&scene.object.sdf, &scene.body_to_world, &c),
                jac,
            )
        })
        .unzip()
}

/// `collider` without gradients: [`push_constraints`] with it and [`tip_values`] gives the
/// same hinge values and verdict with empty gradients, without a single Jacobian.
pub(crate) fn values_only(collider: &HandCollider) -> HandCollider {
    let mut c = collider.clone();
    c.config.gradients = false;
    c
}

/// What one solve remembers of each shape's last measured object clearance (the shape's pose
/// then and the distance found) and of each self-collision pair's (both poses and their
/// distance), so that a shape or pair that cannot have come within the hinge threshold since
/// is not measured again.
///
/// Every point of a shape within `r` of its origin moves by at most
/// δ = ‖t₁ − t₀‖ + 2‖vec(q₀⁻¹q₁)‖·r between poses (t₀, q₀) and (t₁, q₁) (‖R₁ − R₀‖₂ = 2 sin θ/2
/// for the rotation angle θ between them). The clearance moves by at most the field's
/// Lipschitz constant times δ: 1 for a signed distance, up to √3 for its trilinear grid, so
/// [`CLEARANCE_MEMORY_LIPSCHITZ`] = 2 covers both. A shape last at d₀ with
/// d₀ − 2δ ≥ m + tolerance therefore adds no hinge, as a fresh measurement would not; a pair
/// moves by at most the sum of its two shapes' δ.
#[derive(Clone, Debug, Default)]
pub(crate) struct ClearanceMemory {
    last: Vec<Option<(Iso3, Real)>>,
    /// Per self-collision pair: both poses and the distance then.
    pairs: Vec<Option<(Iso3, Iso3, Real)>>,
    /// Object and pair clearances not measured again.
    skipped: usize,
}

/// δ of [`ClearanceMemory`]: no point within `r` of a frame's origin moves farther than this
/// from pose `then` to pose `now`.
fn motion_bound(then: &Iso3, now: &Iso3, r: Real) -> Real {
    let turn = then.rotation.inverse() * now.rotation;
    (now.translation.vector - then.translation.vector).norm() + 2.0 * turn.imag().norm() * r
}

/// The Lipschitz constant [`ClearanceMemory`] assumes of the measured clearance in the
/// shape's motion.
const CLEARANCE_MEMORY_LIPSCHITZ: Real = 2.0;

impl ClearanceMemory {
    /// Whether shape `k`, now at `pose` (bounding radius `r`), stays at or beyond `reach`.
    fn still_clear(&self, k: usize, pose: &Iso3, r: Real, reach: Real) -> bool {
        let Some(Some((then, d0))) = self.last.get(k) else {
            return false;
        };
        d0 - CLEARANCE_MEMORY_LIPSCHITZ * motion_bound(then, pose, r) >= reach
    }

    /// Whether self-collision pair `k`, now at `pa`, `pb` (bounding radii `ra`, `rb`), stays
    /// at or beyond `reach`: the pair's distance moves by at most the sum of the two shapes'
    /// motion bounds.
    fn pair_still_clear(
        &self,
        k: usize,
        pa: &Iso3,
        pb: &Iso3,
        ra: Real,
        rb: Real,
        reach: Real,
    ) -> bool {
        let Some(Some((a0, b0, d0))) = self.pairs.get(k) else {
            return false;
        };
        let delta = motion_bound(a0, pa, ra) + motion_bound(b0, pb, rb);
        d0 - CLEARANCE_MEMORY_LIPSCHITZ * delta >= reach
    }

    fn remember_pair(&mut self, k: usize, pa: Iso3, pb: Iso3, distance: Real) {
        store(&mut self.pairs, k, (pa, pb, distance));
    }

    fn remember(&mut self, k: usize, pose: Iso3, distance: Real) {
        store(&mut self.last, k, (pose, distance));
    }
}

/// `slots[k] = Some(value)`, growing `slots` as needed.
fn store<T: Clone>(slots: &mut Vec<Option<T>>, k: usize, value: T) {
    if slots.len() <= k {
        slots.resize(k + 1, None);
    }
    slots[k] = Some(value);
}

/// Adds the band (when `band`) and clearance hinges; returns which groups of them exceed the
/// tolerance ([`Violations::hold`]: none). With a
/// `memory`, shapes that cannot have reached the hinge threshold since their last
/// measurement in it are skipped ([`ClearanceMemory`]); the rows are the same.
#[allow(clippy::too_many_arguments)]
pub(crate) fn push_constraints(
    scene: &Scene,
    collider: &HandCollider,
    config: &RefineConfig,
    kin: &Kinematics,
    tips: &[TipContact],
    jacobians: &[Matrix3xX<Real>],
    band: bool,
    rows: &mut Rows,
    mut memory: Option<&mut ClearanceMemory>,
) -> Violations {
    let (lo, hi) = config.inset_band(scene);
    let mut violated = Violations::default();
    for (tc, jac) in tips.iter().zip(jacobians).filter(|_| band) {
        let s = tc.signed_distance;
        let grad = jac.tr_mul(&tc.contact.normal);
        let wb = config.band_weight;
        if s < lo {
            rows.push(wb * (lo - s), -wb * grad);
            violated.band |= lo - s > config.tolerance;
        } else if s > hi {
            rows.push(wb * (s - hi), wb * grad);
            violated.band |= s - hi > config.tolerance;
        }
    }
    let wc = config.clearance_weight;
    let reach = config.clearance_margin + config.tolerance;
    // A Jacobian only for a hinge that is pushed (most entries clear their floor).
    let gradient = |c: &ShapeClearance| {
        if collider.config.gradients {
            collider.clearance_gradient(scene.model, kin, c)
        } else {
            DVector::zeros(0)
        }
    };
    // Each shape's pose once, for its object and table tests and its self-collision pairs.
    let poses: Vec<Iso3> = (0..collider.shapes.len())
        .map(|k| collider.shape_pose(kin, k))
        .collect();
    for (k, shape) in collider.shapes.iter().enumerate() {
        // Cheap lower bounds first: a shape whose bound clears the margin adds no hinge, so
        // its exact clearance (and Jacobian) is never computed.
        let pose = poses[k];
        let center = pose.translation.vector;
        let bound = shape.bounding_radius();
        let table_bound = center.z - bound - collider.config.table_height;
        let object_bound =
            (Point3::from(center) - scene.com_world).norm() - scene.object_radius - bound;
        let mut entries: [Option<ShapeClearance>; 2] = [None, None];
        if object_bound < reach {
            // A pad's distance enters its press hinge at any value, so it is always measured.
            let remembered = shape.pad_of.is_none()
                && memory
                    .as_ref()
                    .is_some_and(|m| m.still_clear(k, &pose, bound, reach));
            if remembered {
                if let Some(m) = memory.as_mut() {
                    m.skipped += 1;
                }
            } else {
                let c = collider.object_clearance_at(
                    scene.model,
                    kin,
                    scene.solver_object_collider(),
                    k,
                    &pose,
                    false,
                );
                if let (Some(m), Some(c)) = (memory.as_mut(), &c) {
                    m.remember(k, pose, c.distance);
                }
                entries[0] = c;
            }
        }
        if table_bound < reach {
            entries[1] = Some(collider.table_clearance_at(scene.model, kin, k, &pose, false));
        }
        // A planner tip's pad may press into the object as deep as its sphere may.
        let pad_floor = shape.pad_of.map(|t| lo - scene.model.fingertips[t].radius);
        for c in entries.into_iter().flatten() {
            let floor = match (c.obstacle, pad_floor) {
                (Obstacle::Object, Some(f)) => f,
                _ => config.clearance_margin,
            };
            let gap = floor - c.distance;
            if gap > 0.0 {
                let over = gap > config.tolerance;
                match c.obstacle {
                    Obstacle::Object => violated.object |= over,
                    Obstacle::Table => violated.table |= over,
                }
                rows.push(wc * gap, -wc * gradient(&c));
            }
            // The pad presses in no deeper than its tip sphere (plus a slack): the contact
            // the object feels is the sphere's, with the planned point and normal.
            if let (Obstacle::Object, Some(t), Some(slack)) =
                (c.obstacle, shape.pad_of, config.pad_press_slack)
            {
                if let Some(i) = scene.model.planner_fingers.iter().position(|&p| p == t) {
                    let r = scene.model.fingertips[t].radius;
                    let sphere_gap = tips[i].signed_distance - r;
                    let gap = sphere_gap - slack - c.distance;
                    if gap > 0.0 && band {
                        violated.object |= gap > config.tolerance;
                        let gs = jacobians[i].tr_mul(&tips[i].contact.normal);
                        rows.push(wc * gap, wc * (gs - gradient(&c)));
                    }
                }
            }
        }
    }
    // The self-collision pairs as SelfCollision::evaluate gives them, with each gradient only
    // for a pushed hinge and, with a memory, a pair skipped while it cannot have come within
    // reach (each shape's points move at most its own motion bound).
    let (model, pairs) = (scene.model, &scene.self_collision.pairs);
    for (k, &(a, b)) in pairs.iter().enumerate() {
        let (pa, pb) = (poses[a], poses[b]);
        if ball_gap(collider, a, b, &pa, &pb) >= reach {
            continue;
        }
        let (ra, rb) = (
            collider.shapes[a].bounding_radius(),
            collider.shapes[b].bounding_radius(),
        );
        if let Some(m) = memory.as_mut() {
            if m.pair_still_clear(k, &pa, &pb, ra, rb, reach) {
                m.skipped += 1;
                continue;
            }
        }
        let c = pair_clearance(collider, a, b, &pa, &pb);
        if let Some(m) = memory.as_mut() {
            m.remember_pair(k, pa, pb, c.distance);
        }
        let gap = config.clearance_margin - c.distance;
        if gap > 0.0 {
            violated.hand |= gap > config.tolerance;
            let g = if collider.config.gradients {
                pair_gradient(model, collider, kin, &c)
            } else {
                DVector::zeros(0)
            };
            rows.push(wc * gap, -wc * g);
        }
    }
    violated
}

/// The collider the solvers use: the scene's, with boxes refined only while their cheap bound
/// is below the hinge threshold m + tolerance. Beyond it the bound already clears the
/// threshold, so the set of active hinges is the same as with full refinement.
pub(crate) fn solver_collider(scene: &Scene, config: &RefineConfig) -> HandCollider {
    let mut collider = scene.collider.clone();
    collider.config.margin = collider
        .config
        .margin
        .min(config.clearance_margin + config.tolerance);
    collider
}

impl Rows {
    /// The stacked residuals (m × `dof` Jacobian).
    pub fn into_residuals(self, dof: usize, satisfied: bool) -> super::solver::Residuals {
        let mut jacobian = nalgebra::DMatrix::zeros(self.values.len(), dof);
        for (k, g) in self.gradients.iter().enumerate() {
            jacobian.set_row(k, &g.transpose());
        }
        super::solver::Residuals {
            values: DVector::from_vec(self.values),
            jacobian,
            satisfied,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::object::Object;
    use crate::geometry::rest_pose::{stable_rest_poses, RestPoseConfig};
    use crate::hand::{HandConfig, HandModel};
    use crate::math::Vec3;
    use crate::optimisation::wrist_seeds;

    /// The built-in soup can in its likeliest rest pose, with the Allegro hand.
    fn soup_can() -> (HandModel, Object, Iso3) {
        let object = Object::from_catalogue("005_tomato_soup_can", None).unwrap();
        let pose = stable_rest_poses(&object.mesh, &object.com, &RestPoseConfig::default())
            .unwrap()
            .remove(0);
        (HandModel::allegro_right(), object, pose.body_to_world)
    }

    /// Thumb on one side of the can, index and middle on the other.
    fn opposed_targets(scene: &Scene) -> [Point3; 3] {
        let c = scene.com_world;
        [
            c + Vec3::new(0.041, 0.0, 0.0),
            c + Vec3::new(-0.04, 0.012, 0.01),
            c + Vec3::new(-0.04, -0.012, -0.01),
        ]
    }

    /// The hinge groups name what is wrong: a hand sunk through the table far from the can
    /// violates the band and the table, not the object; the same hand lifted high violates
    /// the band alone.
    #[test]
    fn violations_name_the_failing_groups() {
        let (model, object, pose) = soup_can();
        let scene = Scene::new(&model, &object, pose);
        let config = RefineConfig::default();
        let collider = solver_collider(&scene, &config);
        let away = |z: Real| HandConfig::neutral(&model, Iso3::translation(0.5, 0.0, z));
        let violated = |q: &HandConfig| {
            let kin = Kinematics::new(&model, q);
            let (t, j) = tips(&scene, &kin);
            push_constraints(
                &scene,
                &collider,
                &config,
                &kin,
                &t,
                &j,
                true,
                &mut Rows::default(),
                None,
            )
        };
        let sunk = violated(&away(0.0));
        assert_eq!(
            sunk,
            Violations {
                band: true,
                object: false,
                table: true,
                hand: false
            }
        );
        assert!(!sunk.hold());
        let high = violated(&away(0.5));
        assert_eq!(
            high,
            Violations {
                band: true,
                ..Violations::default()
            }
        );
        assert!(Violations::default().hold());
    }

    /// The values-only collider and tips give the same hinge values and verdict as the full
    /// ones, with every gradient empty, at configurations where hinges are active.
    #[test]
    fn values_only_hinges_match_the_full_ones() {
        let (model, object, pose) = soup_can();
        let scene = Scene::new(&model, &object, pose);
        let targets = opposed_targets(&scene);
        let mut active = 0;
        for slack in [None, Some(0.001)] {
            let config = RefineConfig {
                pad_press_slack: slack,
                ..RefineConfig::default()
            };
            let collider = solver_collider(&scene, &config);
            let scorer = values_only(&collider);
            for q in wrist_seeds(&model, &targets) {
                let kin = Kinematics::new(&model, &q);
                let (t_full, j_full) = tips(&scene, &kin);
                let (t_vals, j_vals) = tip_values(&scene, &kin);
                let (mut full, mut vals) = (Rows::default(), Rows::default());
                let ok_full = push_constraints(
                    &scene, &collider, &config, &kin, &t_full, &j_full, true, &mut full, None,
                );
                let ok_vals = push_constraints(
                    &scene, &scorer, &config, &kin, &t_vals, &j_vals, true, &mut vals, None,
                );
                assert_eq!(ok_full, ok_vals);
                assert_eq!(full.values, vals.values);
                assert!(vals.gradients.iter().all(|g| g.is_empty()));
                assert!(full.gradients.iter().all(|g| g.len() == model.dof()));
                active += full.values.len();
            }
        }
        assert!(
            active > 0,
            "no hinge was active: the comparison tested nothing"
        );
    }

    /// δ bounds the motion of every point in the ball, and is reached by pure turns and pure
    /// shifts (a looser bound would skip less; a tighter one would be wrong).
    #[test]
    fn the_motion_bound_covers_every_point_of_the_ball() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let unit = |rng: &mut rand_chacha::ChaCha8Rng| {
            Vec3::new(rng.random(), rng.random(), rng.random()).map(|x: Real| x - 0.5)
        };
        let r = 0.03;
        for _ in 0..200 {
            let then = Iso3::new(unit(&mut rng) * 0.2, unit(&mut rng) * 4.0);
            let now = Iso3::new(
                then.translation.vector + unit(&mut rng) * 0.01,
                (then.rotation * crate::math::UnitQuat::new(unit(&mut rng) * 0.2)).scaled_axis(),
            );
            let bound = motion_bound(&then, &now, r);
            for _ in 0..50 {
                let x = Point3::from(unit(&mut rng).normalize() * r * rng.random::<Real>());
                let moved = (now * x - then * x).norm();
                assert!(moved <= bound + 1e-12, "{moved} > {bound}");
            }
        }
        let then = Iso3::new(Vec3::new(0.1, 0.2, 0.3), Vec3::new(0.3, -0.2, 0.1));
        let turn = crate::math::UnitQuat::new(Vec3::new(0.0, 0.0, 0.25));
        let turned = Iso3::from_parts(then.translation, then.rotation * turn);
        // The point farthest from the axis, on the ball's rim, moves 2 sin(θ/2)·r.
        let x = Point3::new(r, 0.0, 0.0);
        let moved = (turned * x - then * x).norm();
        assert!((motion_bound(&then, &turned, r) - moved).abs() < 1e-12);
        assert!((moved - 2.0 * (0.125 as Real).sin() * r).abs() < 1e-12);
        let shifted = Iso3::from_parts(
            (then.translation.vector + Vec3::new(0.003, -0.004, 0.0)).into(),
            then.rotation,
        );
        assert!((motion_bound(&then, &shifted, r) - 0.005).abs() < 1e-12);
    }

    /// Along a path of small steps (as a solver takes), push_constraints with a memory gives
    /// the same rows and verdict as without, and skips measurements on the way.
    #[test]
    fn remembered_clearances_give_the_same_rows() {
        use rand::{Rng, SeedableRng};
        let (model, object, pose) = soup_can();
        let scene = Scene::new(&model, &object, pose);
        let targets = opposed_targets(&scene);
        let config = RefineConfig::default();
        let collider = solver_collider(&scene, &config);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (mut rows_compared, mut skipped) = (0, 0);
        for seed in wrist_seeds(&model, &targets).into_iter().take(4) {
            let mut memory = ClearanceMemory::default();
            let mut q = seed;
            for _ in 0..60 {
                let delta: Vec<Real> = (0..model.dof())
                    .map(|i| {
                        let scale = if i < 3 { 5e-4 } else { 5e-3 };
                        scale * (rng.random::<Real>() - 0.5)
                    })
                    .collect();
                q = q.retract(&delta);
                let kin = Kinematics::new(&model, &q);
                let (t, j) = tips(&scene, &kin);
                let (mut plain, mut kept) = (Rows::default(), Rows::default());
                let ok_plain = push_constraints(
                    &scene, &collider, &config, &kin, &t, &j, true, &mut plain, None,
                );
                let ok_kept = push_constraints(
                    &scene,
                    &collider,
                    &config,
                    &kin,
                    &t,
                    &j,
                    true,
                    &mut kept,
                    Some(&mut memory),
                );
                assert_eq!(ok_plain, ok_kept);
                assert_eq!(plain.values, kept.values);
                assert_eq!(plain.gradients, kept.gradients);
                rows_compared += plain.values.len();
            }
            skipped += memory.skipped;
        }
        assert!(
            rows_compared > 0 && skipped > 0,
            "{rows_compared} rows, {skipped} skipped"
        );
    }
}
