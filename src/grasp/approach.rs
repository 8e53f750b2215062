//! The approach to a grasp: the open hand it closes from (the pregrasp), recomputed from q
//! and the contact forces alone, and the checks that the hand gets there cleanly.
//!
//! A grasp is executed by moving the open hand to its wrist pose, then closing the fingers
//! to θ and squeezing along the paper's rule θ_sq = θ + k Jᵀf. If the fingers close along a
//! different path from the one they squeeze along, or the open hand already overlaps the
//! object, the first finger to arrive pushes the (free) object before the others hold it.
//! So the pregrasp opens each planner finger along the reverse of its squeeze direction:
//! closing, grasping and squeezing are then one straight line in joint space.
//!
//! # Math
//! For planner finger i with contact force fᵢ (on the object, pointing into it) and J_θ,ᵢ the
//! joint columns of its tip centre's Jacobian ([`Kinematics::point_jacobian`]), the opening
//! direction is
//!
//! ```text
//!   uᵢ = −J_θ,ᵢᵀ fᵢ / ‖J_θ,ᵢᵀ fᵢ‖        (−J_θ,ᵢᵀ n̂ᵢ when fᵢ carries no force)
//! ```
//!
//! with held joints' components set to zero, and θ_pre = clamp(θ + sᵢ uᵢ) to the joint
//! limits, where sᵢ is the smallest step (found by doubling, then bisection) whose tip retreat
//! along the outward normal, (Kᵢ(θ_pre) − Kᵢ(θ))·n̂ᵢ, reaches `opening`. To first order the
//! retreat is −sᵢ n̂ᵢᵀ J_θ,ᵢ J_θ,ᵢᵀ fᵢ / ‖J_θ,ᵢᵀ fᵢ‖, positive for a force along −n̂ᵢ (J Jᵀ is
//! positive semi-definite), so a finger stops short of `opening` only at its joint limits or
//! where friction tilts its force far from the normal.
//!
//! [`check_approach`] then requires, at θ_pre and at the midpoint of the closing path:
//! every shape clear of the object and the table, and no two shapes that no joint connects
//! overlapping; at θ_pre the planner fingers' tips and pads too, and each planner tip
//! retreated at least `min_opening`. The wrist does not move. Object clearances come from the
//! solvers' sampled field ([`Scene::solver_object_collider`]) and, for any shape it puts
//! within 5 mm of the surface, from the exact field and mesh, as in the grasp's own checks.
//!
//! Each planner tip must also close in on its contact. With d(s) the signed distance of its
//! centre at θ(s) = θ_pre + s (θ − θ_pre), sampled at s = 0, ¼, ½ and ¾,
//!
//! ```text
//!   d(s) ≥ d(1) + (1 − s) · min_closing_gap
//! ```
//!
//! The retreat is measured along the contact normal only, so on a curved or slanted surface a
//! tip whose opening is mostly tangential can reach the full retreat while it still skims the
//! surface. Closing, such a tip meets the object before its contact and shoves it aside: a
//! mustard bottle grasp whose thumb swept 50 mm along the surface to open 15 mm turned the
//! bottle 69° in MuJoCo before the push began, although the same grasp held from a pregrasp
//! opened straight along the normals. The tip distances are read on the exact field, as the
//! tip band's are.

use super::certify::{clearance_failure, passes, self_collision_failure, Check, Failure};
use super::scene::Scene;
use crate::hand::collision::Obstacle;
use crate::hand::{HandConfig, Kinematics};
use crate::math::{Real, Vec3};
use crate::wrench::contact::tip_contact;
use crate::wrench::Contact;

/// How far the pregrasp opens each finger and how far it must get.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ApproachConfig {
    /// The tip retreat along the contact normal the pregrasp aims at, metres.
    pub opening: Real,
    /// The smallest retreat a certified pregrasp reaches, metres; the pregrasp falls back to
    /// it when the full opening overlaps something.
    pub min_opening: Real,
    /// How much farther from the object than at the grasp each planner tip centre is at the
    /// pregrasp, at least, metres; along the closing path the bound falls linearly to zero
    /// (module docs).
    pub min_closing_gap: Real,
}

impl Default for ApproachConfig {
    /// 15 mm aimed at (DexGraspBench's pregrasp distance), 5 mm required: a finger close to
    /// the table often has room for little more, and such grasps held in MuJoCo as well
    /// (README, "Certification"). A closing gap of half the least opening: a tip that opens
    /// straight along its normal clears it twice over.
    fn default() -> Self {
        Self {
            opening: 0.015,
            min_opening: 0.005,
            min_closing_gap: 0.0025,
        }
    }
}

/// The pregrasp of a grasp and how far each planner tip opened.
#[derive(Clone, Debug, PartialEq)]
pub struct Approach {
    /// The open hand: the grasp's wrist pose, planner fingers opened.
    pub pregrasp: HandConfig,
    /// Each planner tip's retreat along its contact's outward normal, metres, in contact
    /// order.
    pub opening: Vec<Real>,
}

/// Clearances the sampled solver field puts below this are measured again exactly, metres:
/// several grid spacings, more than its error anywhere.
const NEAR: Real = 0.005;

/// The largest step along u tried, radians (a full joint range).
const MAX_STEP: Real = 2.0;
/// Bisection steps after the bracket is found (the step to about MAX_STEP / 2¹⁰).
const BISECTIONS: usize = 10;

/// The fractions s of the closing path where each planner tip's distance is checked.
const CLOSING_SAMPLES: [Real; 4] = [0.0, 0.25, 0.5, 0.75];

/// The approach of grasp `q` with `contacts` and `forces` (on the object, world frame, in
/// planner-finger order) and its failures: the pregrasp opened by `cfg.opening` when it
/// passes [`check_approach`], else the one opened by `cfg.min_opening` (a finger close to
/// the table or the palm often has room for the smaller opening only).
pub fn approach(
    scene: &Scene,
    q: &HandConfig,
    contacts: &[Contact],
    forces: &[Vec3],
    cfg: &ApproachConfig,
    clearance_tol: Real,
) -> (Approach, Vec<Failure>) {
    let wide = pregrasp(scene, q, contacts, forces, cfg.opening);
    let failures = check_approach(scene, q, &wide, cfg, clearance_tol);
    if failures.is_empty() || cfg.min_opening >= cfg.opening {
        return (wide, failures);
    }
    let narrow = pregrasp(scene, q, contacts, forces, cfg.min_opening);
    let failures = check_approach(scene, q, &narrow, cfg, clearance_tol);
    (narrow, failures)
}

/// The pregrasp of grasp `q` with `contacts` and `forces` (on the object, world frame, in
/// planner-finger order) that opens each planner tip by `opening` metres (module docs).
pub fn pregrasp(
    scene: &Scene,
    q: &HandConfig,
    contacts: &[Contact],
    forces: &[Vec3],
    opening: Real,
) -> Approach {
    let model = scene.model;
    let kin = Kinematics::new(model, q);
    let mut pre = q.clone();
    for (i, &t) in model.planner_fingers.iter().enumerate() {
        let (Some(contact), Some(force)) = (contacts.get(i), forces.get(i)) else {
            continue;
        };
        let link = model.fingertips[t].link;
        let center = kin.fingertip_center(model, t);
        let jac = kin.point_jacobian(model, link, &center);
        let push = if force.iter().all(|v| v.is_finite()) && force.dot(&contact.normal) < 0.0 {
            *force
        } else {
            -contact.normal
        };
        let mut u: Vec<Real> = (0..model.joints.len())
            .map(|j| -jac.column(6 + j).dot(&push))
            .collect();
        for &(j, _) in &model.held_joints {
            u[j] = 0.0;
        }
        let norm = u.iter().map(|v| v * v).sum::<Real>().sqrt();
        if norm.is_nan() || norm <= 0.0 {
            continue;
        }
        let base = pre.clone();
        let step = |s: Real| {
            let mut c = base.clone();
            for (v, du) in c.joints.iter_mut().zip(&u) {
                *v += s * du / norm;
            }
            c.clamp_to_limits(model);
            c
        };
        let retreat = |c: &HandConfig| {
            let k = Kinematics::new(model, c);
            (k.fingertip_center(model, t) - center).dot(&contact.normal)
        };
        // Double until the retreat reaches the opening (or the step is a full range), then
        // bisect between the last short step and the first long one.
        let (mut lo, mut hi) = (0.0, 0.05);
        while hi < MAX_STEP && retreat(&step(hi)) < opening {
            lo = hi;
            hi *= 2.0;
        }
        let hi = hi.min(MAX_STEP);
        let mut hi_ok = hi;
        if retreat(&step(hi)) >= opening {
            for _ in 0..BISECTIONS {
                let mid = 0.5 * (lo + hi_ok);
                if retreat(&step(mid)) >= opening {
                    hi_ok = mid;
                } else {
                    lo = mid;
                }
            }
        }
        pre = step(hi_ok);
    }
    let kin_pre = Kinematics::new(model, &pre);
    let opening = model
        .planner_fingers
        .iter()
        .enumerate()
        .map(|(i, &t)| match contacts.get(i) {
            Some(c) => {
                (kin_pre.fingertip_center(model, t) - kin.fingertip_center(model, t)).dot(&c.normal)
            }
            None => Real::NAN,
        })
        .collect();
    Approach {
        pregrasp: pre,
        opening,
    }
}

/// θ(s) = θ_pre + s (θ − θ_pre) on the closing path from `pregrasp` (s = 0) to `q` (s = 1),
/// at `q`'s wrist pose.
fn closing_config(q: &HandConfig, pregrasp: &HandConfig, s: Real) -> HandConfig {
    HandConfig {
        wrist: q.wrist,
        joints: pregrasp
            .joints
            .iter()
            .zip(&q.joints)
            .map(|(a, b)| a + s * (b - a))
            .collect(),
    }
}

/// The planner tips that do not close in on their contacts: d(s) < d(1) + (1 − s) ·
/// `min_closing_gap` at some sampled s (module docs), the first such s per tip.
fn closing_failures(
    scene: &Scene,
    q: &HandConfig,
    approach: &Approach,
    cfg: &ApproachConfig,
) -> Vec<Failure> {
    let model = scene.model;
    let distance = |kin: &Kinematics, t: usize| {
        let center = kin.fingertip_center(model, t);
        tip_contact(&scene.object.sdf, &scene.body_to_world, &center).signed_distance
    };
    let kin = Kinematics::new(model, q);
    let at_grasp: Vec<Real> = model
        .planner_fingers
        .iter()
        .map(|&t| distance(&kin, t))
        .collect();
    let mut failed = vec![false; at_grasp.len()];
    let mut out = Vec::new();
    for s in CLOSING_SAMPLES {
        let kin = Kinematics::new(model, &closing_config(q, &approach.pregrasp, s));
        for (i, &t) in model.planner_fingers.iter().enumerate() {
            let above = distance(&kin, t) - at_grasp[i];
            let need = (1.0 - s) * cfg.min_closing_gap;
            // The same 0.1 mm slack as the opening check's.
            if failed[i] || passes(above, need - 1e-4) {
                continue;
            }
            failed[i] = true;
            out.push(Failure {
                check: Check::Approach,
                message: format!(
                    "closing, {:.0} % of the way: the {} tip is {:.1} mm farther from the object than at the grasp, < {:.1} mm (it skims the surface instead of closing on its contact)",
                    100.0 * s,
                    model.fingertips[t].finger,
                    1e3 * above,
                    1e3 * need
                ),
            });
        }
    }
    out
}

/// The failures of `approach` for grasp `q` (module docs), each of kind [`Check::Approach`];
/// `clearance_tol` is the certificate's. (The tolerance on the opening is 0.1 mm: the
/// bisection stops within a few hundredths of a millimetre above the opening asked for.)
pub fn check_approach(
    scene: &Scene,
    q: &HandConfig,
    approach: &Approach,
    cfg: &ApproachConfig,
    clearance_tol: Real,
) -> Vec<Failure> {
    let model = scene.model;
    let mut out = Vec::new();
    for (i, &t) in model.planner_fingers.iter().enumerate() {
        let o = approach.opening.get(i).copied().unwrap_or(Real::NAN);
        if !passes(o, cfg.min_opening - 1e-4) {
            out.push(Failure {
                check: Check::Approach,
                message: format!(
                    "pregrasp: the {} tip opens only {:.1} mm < {:.1} mm from its contact (a limit stops it)",
                    model.fingertips[t].finger,
                    1e3 * o,
                    1e3 * cfg.min_opening
                ),
            });
        }
    }
    out.extend(closing_failures(scene, q, approach, cfg));
    let mid = closing_config(q, &approach.pregrasp, 0.5);
    let exact = scene.exact_object_collider();
    for (stage, config, tips_too) in [
        ("pregrasp", &approach.pregrasp, true),
        ("halfway closed", &mid, false),
    ] {
        let kin = Kinematics::new(model, config);
        for mut c in
            scene
                .collider
                .evaluate(model, &kin, Some(scene.solver_object_collider()), true)
        {
            // The solvers' sampled field is about 50× cheaper and accurate far from the
            // surface; near it the clearance is measured again on the exact field and mesh.
            if c.obstacle == Obstacle::Object && c.distance < NEAR {
                if let Some(exact) = scene.collider.object_clearance(model, &kin, exact, c.shape) {
                    c = exact;
                }
            }
            let shape = &scene.collider.shapes[c.shape];
            // Pads are built for planner tips only (`HandShape::pad_of`).
            let touching_finger = shape.planner_tip.is_some() || shape.pad_of.is_some();
            if (tips_too || !touching_finger) && !passes(c.distance, -clearance_tol) {
                out.push(Failure {
                    check: Check::Approach,
                    message: format!("{stage}: {}", clearance_failure(scene, &c, clearance_tol)),
                });
            }
        }
        let reach = scene.collider.config.margin;
        for c in scene
            .self_collision
            .evaluate(model, &scene.collider, &kin, reach)
        {
            if !passes(c.distance, -clearance_tol) {
                out.push(Failure {
                    check: Check::Approach,
                    message: format!(
                        "{stage}: {}",
                        self_collision_failure(scene, &c, clearance_tol)
                    ),
                });
            }
        }
    }
    out
}
