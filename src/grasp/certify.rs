//! Certification of a grasp from its configuration q alone (issue 4, step 4).
//!
//! [`certify`] never reads an optimiser's state: it runs forward kinematics, queries the
//! object's signed distance at each planner tip centre, evaluates every collision clearance,
//! checks the joint limits and held joints, and solves a fresh wrench QP
//! ([`certify_wrench`]) on the tips' contacts. Every check that fails is reported in words,
//! naming the constraint, the finger, link or joint, and the value against its bound.
//!
//! | check | passes when |
//! |---|---|
//! | tip band | `d_min − band_tol ≤ d(Kᵢ) ≤ d_max + band_tol` for each planner tip |
//! | object clearance | every non-tip shape's clearance ≥ `−clearance_tol` |
//! | table clearance | every shape's clearance (tips included) ≥ `−clearance_tol` |
//! | joint limits | `lower − joint_tol ≤ θⱼ ≤ upper + joint_tol` |
//! | held joints | `|θⱼ − held| ≤ joint_tol` |
//! | wrench | J ≤ ε, both ratios ≤ 1 %, forces inside the true cone and ≥ f_min |

use super::scene::Scene;
use crate::hand::collision::{Obstacle, ShapeClearance};
use crate::hand::{HandConfig, Kinematics};
use crate::math::{Point3, Real, Vec3};
use crate::wrench::certificate::{certify_wrench, WrenchTolerances};
use crate::wrench::contact::tip_contact;
use crate::wrench::{Contact, WrenchConfig};

/// Thresholds of [`certify`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CertifyConfig {
    /// Lower end of the tip-centre signed-distance band, metres.
    pub d_min: Real,
    /// Upper end of the tip-centre signed-distance band, metres.
    pub d_max: Real,
    /// Slack of the band check, metres.
    pub band_tol: Real,
    /// How far a clearance may go below 0 and still pass, metres.
    pub clearance_tol: Real,
    /// Slack of the joint-limit and held-joint checks, radians (metres for prismatic joints).
    pub joint_tol: Real,
    /// The wrench QP's parameters.
    pub wrench: WrenchConfig,
    /// The wrench certificate's thresholds.
    pub wrench_tol: WrenchTolerances,
}

/// Fractions of the tip radius bounding the default band: the sphere pressed 1.2–4.8 mm into
/// the surface for r = 12 mm.
pub const BAND_FRACTIONS: (Real, Real) = (0.6, 0.9);

impl CertifyConfig {
    /// The defaults for `scene`: band [0.6 r, 0.9 r] with r the smallest planner tip radius,
    /// 0.1 mm band tolerance, 0.5 mm clearance tolerance, 1e-9 rad joint tolerance,
    /// [`WrenchConfig::refinement`] with L = the object's radius, and
    /// [`WrenchTolerances::default`] (ε = 1e-7, ratios ≤ 1 %).
    pub fn for_scene(scene: &Scene) -> Self {
        let r = scene
            .model
            .planner_tips()
            .map(|t| t.radius)
            .fold(Real::INFINITY, Real::min);
        let r = if r.is_finite() { r } else { 0.0 };
        Self {
            d_min: BAND_FRACTIONS.0 * r,
            d_max: BAND_FRACTIONS.1 * r,
            band_tol: 1e-4,
            clearance_tol: 5e-4,
            joint_tol: 1e-9,
            wrench: WrenchConfig::refinement(scene.object_radius),
            wrench_tol: WrenchTolerances::default(),
        }
    }
}

/// The metrics of `dexgrasp.grasps/1`, recomputed from q, plus Ferrari–Canny Q1.
#[derive(Clone, Debug, PartialEq)]
pub struct GraspMetrics {
    /// J of the fresh wrench QP, N² (NaN when it could not be computed).
    pub wrench_residual: Real,
    /// ‖Σf‖ / mean‖f‖, a fraction.
    pub force_ratio: Real,
    /// ‖Σ(p−c)×f‖ / mean‖(p−c)×f‖, a fraction.
    pub torque_ratio: Real,
    /// Signed distance of each planner tip centre to the object, metres, in contact order.
    pub tip_signed_distances: Vec<Real>,
    /// Smallest clearance of any non-tip shape to the object or the table, metres.
    pub min_link_clearance: Real,
    /// Ferrari–Canny ε (see [`crate::wrench::certificate::WrenchCertificate::q1`]).
    pub q1: Real,
}

/// The outcome of [`certify`]: everything a grasp record needs, recomputed from q.
#[derive(Clone, Debug)]
pub struct Certificate {
    /// True only when no check failed.
    pub certified: bool,
    /// Every failed check in words; empty when certified.
    pub failures: Vec<String>,
    /// Planner tip centres (world), in contact order.
    pub tip_centers: Vec<Point3>,
    /// Each tip's closest surface point and outward normal (world), in contact order.
    pub contacts: Vec<Contact>,
    /// Forces the fingers apply to the object from the fresh QP, newtons (world); they point
    /// into the object (f · n < 0). NaN when the QP could not be set up.
    pub forces: Vec<Vec3>,
    /// The recomputed metrics.
    pub metrics: GraspMetrics,
}

/// Certifies the grasp `q` in `scene` from q alone (module docs).
///
/// A configuration of the wrong size or with a non-finite value is an error; any failed
/// check is reported in [`Certificate::failures`]. A wrench QP that cannot be set up on the
/// tips' contacts (e.g. two contacts coincide) is a failure, not an error.
///
/// # Example
/// The Allegro hand at rest high above the built-in soup can is not a grasp: every planner
/// tip is far outside the contact band and nothing balances.
/// ```
/// use dexgrasp::geometry::object::Object;
/// use dexgrasp::grasp::certify::{certify, CertifyConfig};
/// use dexgrasp::grasp::Scene;
/// use dexgrasp::hand::{HandConfig, HandModel};
/// use dexgrasp::math::Iso3;
///
/// let model = HandModel::allegro_right();
/// let can = Object::from_catalogue("005_tomato_soup_can", None)?;
/// let scene = Scene::new(&model, &can, Iso3::translation(0.0, 0.0, 0.05));
/// let cfg = CertifyConfig::for_scene(&scene);
/// assert!((cfg.d_min - 0.0072).abs() < 1e-12 && (cfg.d_max - 0.0108).abs() < 1e-12);
///
/// let q = HandConfig::neutral(&model, Iso3::translation(0.0, 0.0, 0.4));
/// let cert = certify(&scene, &q, &cfg)?;
/// assert!(!cert.certified);
/// let band = cert.failures.iter().filter(|f| f.contains("tip signed distance"));
/// assert_eq!(band.count(), 3);
/// assert!(cert.metrics.tip_signed_distances.iter().all(|&d| d > 0.3));
/// assert!(cert.metrics.wrench_residual > cfg.wrench_tol.max_j);
/// # Ok::<(), dexgrasp::Error>(())
/// ```
pub fn certify(scene: &Scene, q: &HandConfig, cfg: &CertifyConfig) -> crate::Result<Certificate> {
    let model = scene.model;
    q.check(model)?;
    let kin = Kinematics::new(model, q);
    let mut failures = Vec::new();

    let mut tip_centers = Vec::new();
    let mut contacts = Vec::new();
    let mut distances = Vec::new();
    for &t in &model.planner_fingers {
        let center = kin.fingertip_center(model, t);
        let tc = tip_contact(&scene.object.sdf, &scene.body_to_world, &center);
        let d = tc.signed_distance;
        if !(d >= cfg.d_min - cfg.band_tol && d <= cfg.d_max + cfg.band_tol) {
            failures.push(format!(
                "{} tip signed distance {:.2} mm outside [{:.2}, {:.2}] mm",
                model.fingertips[t].finger,
                1e3 * d,
                1e3 * cfg.d_min,
                1e3 * cfg.d_max
            ));
        }
        tip_centers.push(center);
        contacts.push(tc.contact);
        distances.push(d);
    }

    let clearances = scene
        .collider
        .evaluate(model, &kin, Some(&scene.object_collider), true);
    let mut min_link_clearance = Real::INFINITY;
    for c in &clearances {
        let shape = &scene.collider.shapes[c.shape];
        if shape.planner_tip.is_none() {
            min_link_clearance = min_link_clearance.min(c.distance);
        }
        if !passes(c.distance, -cfg.clearance_tol) {
            failures.push(clearance_failure(scene, c, cfg.clearance_tol));
        }
    }

    for (jt, v) in model.joints.iter().zip(&q.joints) {
        if *v < jt.lower - cfg.joint_tol || *v > jt.upper + cfg.joint_tol {
            failures.push(format!(
                "joint {} = {v:.6} rad outside its limits [{:.6}, {:.6}] rad",
                jt.name, jt.lower, jt.upper
            ));
        }
    }
    for &(j, held) in &model.held_joints {
        let v = q.joints[j];
        if (v - held).abs() > cfg.joint_tol {
            failures.push(format!(
                "held joint {} = {v:.6} rad, must stay at {held:.6} rad",
                model.joints[j].name
            ));
        }
    }

    let nan = Real::NAN;
    let (forces, wrench_residual, force_ratio, torque_ratio, q1) =
        match certify_wrench(&contacts, &scene.com_world, &cfg.wrench, &cfg.wrench_tol) {
            Ok(w) => {
                failures.extend(w.failures.iter().map(|f| format!("wrench: {f}")));
                (
                    w.solution.forces,
                    w.solution.j,
                    w.force_ratio,
                    w.torque_ratio,
                    w.q1,
                )
            }
            Err(e) => {
                failures.push(format!("wrench: the QP could not be set up: {e}"));
                (vec![Vec3::repeat(nan); contacts.len()], nan, nan, nan, nan)
            }
        };

    Ok(Certificate {
        certified: failures.is_empty(),
        failures,
        tip_centers,
        contacts,
        forces,
        metrics: GraspMetrics {
            wrench_residual,
            force_ratio,
            torque_ratio,
            tip_signed_distances: distances,
            min_link_clearance,
            q1,
        },
    })
}

/// `x ≥ min`, false for NaN: a clearance that cannot be computed does not pass.
fn passes(x: Real, min: Real) -> bool {
    x >= min
}

/// "link link_2 (box 1) clearance to the object −1.23 mm < −0.50 mm".
fn clearance_failure(scene: &Scene, c: &ShapeClearance, tol: Real) -> String {
    let shape = &scene.collider.shapes[c.shape];
    let link = &scene.model.links[shape.link].name;
    let what = match shape.planner_tip {
        Some(t) => format!("{} tip", scene.model.fingertips[t].finger),
        None => "link".to_string(),
    };
    let obstacle = match c.obstacle {
        Obstacle::Object => "object",
        Obstacle::Table => "table",
    };
    format!(
        "{what} {link} (shape {}) clearance to the {obstacle} {:.2} mm < {:.2} mm",
        c.shape,
        1e3 * c.distance,
        -1e3 * tol
    )
}
