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
use crate::hand::Kinematics;
use crate::math::{Point3, Real};
use crate::wrench::contact::{tip_contact, TipContact};
use nalgebra::{DVector, Matrix3xX};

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

/// Adds the band (when `band`) and clearance hinges; returns whether they all hold.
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
) -> bool {
    let (lo, hi) = config.inset_band(scene);
    let mut ok = true;
    for (tc, jac) in tips.iter().zip(jacobians).filter(|_| band) {
        let s = tc.signed_distance;
        let grad = jac.tr_mul(&tc.contact.normal);
        let wb = config.band_weight;
        if s < lo {
            rows.push(wb * (lo - s), -wb * grad);
            ok &= lo - s <= config.tolerance;
        } else if s > hi {
            rows.push(wb * (s - hi), wb * grad);
            ok &= s - hi <= config.tolerance;
        }
    }
    let wc = config.clearance_weight;
    let reach = config.clearance_margin + config.tolerance;
    for (k, shape) in collider.shapes.iter().enumerate() {
        // Cheap lower bounds first: a shape whose bound clears the margin adds no hinge, so
        // its exact clearance (and Jacobian) is never computed.
        let center = collider.shape_pose(kin, k).translation.vector;
        let bound = shape.bounding_radius();
        let table_bound = center.z - bound - collider.config.table_height;
        let object_bound =
            (Point3::from(center) - scene.com_world).norm() - scene.object_radius - bound;
        let mut entries = Vec::with_capacity(2);
        if object_bound < reach {
            entries.extend(collider.object_clearance_with(
                scene.model,
                kin,
                scene.solver_object_collider(),
                k,
                false,
            ));
        }
        if table_bound < reach {
            entries.push(collider.table_clearance_with(scene.model, kin, k, false));
        }
        // A Jacobian only for a hinge that is pushed (most entries clear their floor).
        let gradient = |c: &ShapeClearance| {
            if collider.config.gradients {
                collider.clearance_gradient(scene.model, kin, c)
            } else {
                DVector::zeros(0)
            }
        };
        // A planner tip's pad may press into the object as deep as its sphere may.
        let pad_floor = shape.pad_of.map(|t| lo - scene.model.fingertips[t].radius);
        for c in entries {
            let floor = match (c.obstacle, pad_floor) {
                (Obstacle::Object, Some(f)) => f,
                _ => config.clearance_margin,
            };
            let gap = floor - c.distance;
            if gap > 0.0 {
                ok &= gap <= config.tolerance;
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
                        ok &= gap <= config.tolerance;
                        let gs = jacobians[i].tr_mul(&tips[i].contact.normal);
                        rows.push(wc * gap, wc * (gs - gradient(&c)));
                    }
                }
            }
        }
    }
    for c in scene
        .self_collision
        .evaluate(scene.model, collider, kin, reach)
    {
        let gap = config.clearance_margin - c.distance;
        if gap > 0.0 {
            ok &= gap <= config.tolerance;
            rows.push(wc * gap, -wc * c.gradient);
        }
    }
    ok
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
    use crate::hand::HandModel;
    use crate::math::Vec3;
    use crate::optimisation::wrist_seeds;

    /// The values-only collider and tips give the same hinge values and verdict as the full
    /// ones, with every gradient empty, at configurations where hinges are active.
    #[test]
    fn values_only_hinges_match_the_full_ones() {
        let model = HandModel::allegro_right();
        let object = Object::from_catalogue("005_tomato_soup_can", None).unwrap();
        let pose = stable_rest_poses(&object.mesh, &object.com, &RestPoseConfig::default())
            .unwrap()
            .remove(0);
        let scene = Scene::new(&model, &object, pose.body_to_world);
        let c = scene.com_world;
        let targets = [
            c + Vec3::new(0.041, 0.0, 0.0),
            c + Vec3::new(-0.04, 0.012, 0.01),
            c + Vec3::new(-0.04, -0.012, -0.01),
        ];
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
                    &scene, &collider, &config, &kin, &t_full, &j_full, true, &mut full,
                );
                let ok_vals = push_constraints(
                    &scene, &scorer, &config, &kin, &t_vals, &j_vals, true, &mut vals,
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
}
