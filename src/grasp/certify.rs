//! Certification of a grasp from its configuration q alone (issue 4, step 4; issue 11).
//!
//! [`certify`] never reads an optimiser's state: it runs forward kinematics, queries the
//! object's signed distance at each planner tip centre, evaluates every collision clearance
//! (the hand's shapes against the object, the table and each other), checks the joint limits
//! and held joints, takes each contact's normal over the pad's patch, solves a fresh wrench QP
//! ([`certify_wrench`]) and the disturbance margin on those contacts, and writes the balanced
//! squeeze forces at the grip force. Every check that fails is reported as a [`Failure`]:
//! its [`Check`] and, in words, the finger, link or joint and the value against its bound.
//!
//! | check | passes when |
//! |---|---|
//! | tip band | `d_min − band_tol ≤ d(Kᵢ) ≤ d_max + band_tol` for each planner tip sphere |
//! | object clearance | every non-tip shape's clearance ≥ `−clearance_tol`; each planner tip's pad capsule ≥ `d_min − r − band_tol` (it presses in no deeper than its sphere may) |
//! | table clearance | every shape's clearance (tips and pads included) ≥ `−clearance_tol` |
//! | self-collision | every pair of shapes that no joint connects ≥ `−clearance_tol` |
//! | joint limits | `lower − joint_tol ≤ θⱼ ≤ upper + joint_tol`, held joints within `joint_tol` |
//! | normal stability | the surface normal varies by at most `patch.max_variation` over the pad's patch (radius `patch.radius`) at each contact; the QP uses the patch normal |
//! | wrench | J ≤ ε, both ratios ≤ 1 %, forces inside the true cone and ≥ f_min |
//! | margin | the disturbance margin ([`disturbance_margin`]) ≥ `min_margin`, and the squeeze forces lie in the cones |
//! | unobserved contact | for a single camera view ([`crate::geometry::object::Object::observed`]): each contact lies within the view's tolerance of an observed point, and at most [`crate::geometry::cloud::shadow::MAX_OBSERVED_NORMAL_OFFSET`] from the nearest one along its normal ([`crate::geometry::cloud::shadow::ObservedView::normal_offset`]); and at most [`crate::geometry::cloud::shadow::MAX_PATCH_OFFSET`] along it from the mean observed point within `patch.radius` ([`crate::geometry::cloud::shadow::ViewContact::bounded`]) |
//! | normal stability, on a view | and the observed points' normals within `patch.radius` of it turn at most `patch.max_variation` from its normal ([`crate::geometry::cloud::shadow::ObservedView::normal_spread`]), their mean at most [`crate::geometry::cloud::shadow::MAX_OBSERVED_NORMAL_TURN_DEG`], or [`crate::geometry::cloud::shadow::ESTIMATED_NORMAL_TURN_SLACK_DEG`] more for normals estimated from the points, and then also the mean of a finer estimate over [`crate::geometry::cloud::FINE_NORMAL_NEIGHBOURS`] neighbours ([`crate::geometry::cloud::shadow::ObservedView::mean_normal_turn`], [`crate::geometry::cloud::shadow::ObservedView::turn_limit`], [`crate::geometry::cloud::shadow::ViewContact::fine_turn`]) |
//! | unobserved contact, on a complete cloud | for an object fitted to a complete cloud ([`crate::geometry::object::Object::cloud_surface`]): each contact lies at most [`crate::geometry::cloud::shadow::MAX_OBSERVED_NORMAL_OFFSET`] along its normal from the nearest cloud point ([`crate::geometry::cloud::CloudSurface::data_support`]) |
//! | normal stability, on a complete cloud | and the mean normal of the cloud points within `patch.radius` of it lies within [`crate::geometry::cloud::shadow::MAX_OBSERVED_NORMAL_TURN_DEG`] of its normal: the fitted surface rounds edges off over its support radius, and a contact on the rounding lies off the true face |
//! | approach | the pregrasp ([`approach`]: each planner finger opened along the reverse of its squeeze, 15 mm or else 5 mm) opens every planner tip ≥ `approach.min_opening`; each planner tip closes in on its contact, at fraction s of the way at least (1 − s)·`approach.min_closing_gap` farther from the object than at the grasp; and the pregrasp and the half-closed hand overlap neither the object, the table nor the hand |
//!
//! The forces written are the squeeze ([`squeeze_forces`]): balanced (Σf = 0, Στ = 0), as deep
//! inside the friction cones as possible, with total normal force `grip_force`. The margin
//! m says what that grip resists: a force m·`grip_force` on the object in any of ±x, ±y, ±z
//! (for example its weight, when m·`grip_force` ≥ m_obj·g).

use super::approach::{approach, Approach, ApproachConfig};
use super::scene::Scene;
use crate::geometry::cloud::shadow::{
    MAX_OBSERVED_NORMAL_OFFSET, MAX_PATCH_OFFSET, VIEW_SURFACE_ERROR,
};
use crate::geometry::cloud::{CLOUD_SURFACE_ERROR, FINE_NORMAL_NEIGHBOURS};
use crate::geometry::patch::{patch_normal_world, PatchConfig};
use crate::hand::collision::{Obstacle, ShapeClearance};
use crate::hand::self_collision::PairClearance;
use crate::hand::{HandConfig, Kinematics};
use crate::math::{Point3, Real, Vec3};
use crate::wrench::certificate::{certify_wrench, WrenchTolerances};
use crate::wrench::contact::tip_contact;
use crate::wrench::margin::{disturbance_margin, squeeze_forces, DIRECTION_LABELS};
use crate::wrench::metrics::{force_ratio, torque_ratio};
use crate::wrench::{Contact, WrenchConfig};

/// The friction coefficient every tool certifies with unless the user sets `--friction`.
pub const DEFAULT_FRICTION: Real = 0.3;

/// The total normal force of the written contact forces unless the user sets `--grip-force`,
/// newtons.
pub const DEFAULT_GRIP_FORCE: Real = 10.0;

/// The smallest disturbance margin certified by default (per newton of total normal force).
/// Chosen against the MuJoCo judge (see the README, "Certification").
pub const DEFAULT_MIN_MARGIN: Real = 0.01;

/// The certificate's physical settings a user chooses (`--friction`, `--grip-force`,
/// `--min-margin`); every other threshold is [`CertifyConfig::for_scene`]'s.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct CertifyOptions {
    /// Friction coefficient μ of the certification cone (and of the optimiser's QP).
    pub friction: Real,
    /// Total normal force of the written contact forces, newtons.
    pub grip_force: Real,
    /// The smallest disturbance margin accepted (per newton of total normal force).
    pub min_margin: Real,
}

impl Default for CertifyOptions {
    /// μ = [`DEFAULT_FRICTION`], [`DEFAULT_GRIP_FORCE`], [`DEFAULT_MIN_MARGIN`].
    fn default() -> Self {
        Self {
            friction: DEFAULT_FRICTION,
            grip_force: DEFAULT_GRIP_FORCE,
            min_margin: DEFAULT_MIN_MARGIN,
        }
    }
}

impl CertifyOptions {
    /// An error naming the setting when one is not finite and positive (the margin may be 0).
    pub fn validate(&self) -> Result<(), String> {
        let checks = [
            ("friction", self.friction, self.friction > 0.0),
            ("grip_force", self.grip_force, self.grip_force > 0.0),
            ("min_margin", self.min_margin, self.min_margin >= 0.0),
        ];
        for (name, v, ok) in checks {
            if !(v.is_finite() && ok) {
                return Err(format!("{name} = {v}: must be finite and positive"));
            }
        }
        Ok(())
    }
}

/// The constraints a grasp must meet, one per kind of [`Failure`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Check {
    /// A planner tip sphere's signed distance outside the band.
    Band,
    /// A hand shape into the object (a pad deeper than the band).
    ObjectClearance,
    /// A hand shape into the table.
    TableClearance,
    /// Two hand shapes that no joint connects overlap.
    SelfCollision,
    /// A joint outside its limits or a held joint moved.
    JointLimits,
    /// A contact where the surface normal varies too much over the pad's patch.
    NormalStability,
    /// The wrench QP: no balance inside the friction cones.
    Wrench,
    /// The disturbance margin below its threshold.
    Margin,
    /// The pregrasp or the closing path overlaps the object, the table or the hand, or a
    /// finger cannot open.
    Approach,
    /// A contact of a single-view object farther than its tolerance from every observed
    /// point: on the hidden side of its shadow volume, where the object may not be.
    Unobserved,
}

impl Check {
    /// Every check, in report order.
    pub const ALL: [Check; 10] = [
        Check::Band,
        Check::ObjectClearance,
        Check::TableClearance,
        Check::SelfCollision,
        Check::JointLimits,
        Check::NormalStability,
        Check::Wrench,
        Check::Margin,
        Check::Approach,
        Check::Unobserved,
    ];

    /// Its name in reports and JSON, e.g. `object clearance`.
    pub fn name(self) -> &'static str {
        match self {
            Check::Band => "band",
            Check::ObjectClearance => "object clearance",
            Check::TableClearance => "table clearance",
            Check::SelfCollision => "self-collision",
            Check::JointLimits => "joint limits",
            Check::NormalStability => "normal stability",
            Check::Wrench => "wrench",
            Check::Margin => "margin",
            Check::Approach => "approach",
            Check::Unobserved => "unobserved contact",
        }
    }
}

impl std::fmt::Display for Check {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// How many rejected samples failed each [`Check`] (a sample failing several counts in each),
/// and on how many each was evaluated: a sample IK rejects is read only on the checks IK
/// enforces ([`CheckCounts::add_checks`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CheckCounts {
    /// Samples counted.
    pub samples: usize,
    counts: [usize; Check::ALL.len()],
    evaluated: [usize; Check::ALL.len()],
}

impl CheckCounts {
    /// Counts the checks `cert` failed (once each), as one sample evaluated on every check.
    pub fn add(&mut self, cert: &Certificate) {
        self.add_checks(&Check::ALL, |c| cert.fails(c));
    }

    /// Counts one sample evaluated on the checks `evaluated` only, of which `fails` says
    /// which failed.
    pub fn add_checks(&mut self, evaluated: &[Check], fails: impl Fn(Check) -> bool) {
        self.samples += 1;
        for &c in evaluated {
            self.evaluated[c as usize] += 1;
            self.counts[c as usize] += usize::from(fails(c));
        }
    }

    /// Adds another set of counts.
    pub fn merge(&mut self, other: &CheckCounts) {
        self.samples += other.samples;
        for (a, b) in self.counts.iter_mut().zip(&other.counts) {
            *a += b;
        }
        for (a, b) in self.evaluated.iter_mut().zip(&other.evaluated) {
            *a += b;
        }
    }

    /// Samples that failed `check`.
    pub fn get(&self, check: Check) -> usize {
        // `ALL` lists the checks in declaration order, so the discriminant is the index.
        self.counts[check as usize]
    }

    /// Samples on which `check` was evaluated.
    pub fn evaluated(&self, check: Check) -> usize {
        self.evaluated[check as usize]
    }

    /// The checks every sample evaluated on them failed: the constraints no sample met.
    pub fn never_met(&self) -> Vec<Check> {
        Check::ALL
            .into_iter()
            .filter(|c| self.evaluated(*c) > 0 && self.get(*c) == self.evaluated(*c))
            .collect()
    }
}

impl std::fmt::Display for CheckCounts {
    /// "band 3, wrench 12 of 20, margin 15 of 20 (of 52)": only the checks some sample
    /// failed, with the samples evaluated on a check where that is not all of them.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let parts: Vec<String> = Check::ALL
            .into_iter()
            .filter(|c| self.get(*c) > 0)
            .map(|c| match self.evaluated(c) {
                n if n == self.samples => format!("{c} {}", self.get(c)),
                n => format!("{c} {} of {n}", self.get(c)),
            })
            .collect();
        if parts.is_empty() {
            write!(f, "none (of {})", self.samples)
        } else {
            write!(f, "{} (of {})", parts.join(", "), self.samples)
        }
    }
}

/// One failed check: which constraint and, in words, by how much.
#[derive(Clone, Debug, PartialEq)]
pub struct Failure {
    /// The constraint.
    pub check: Check,
    /// What failed, naming the finger, link or joint and the value against its bound.
    pub message: String,
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.check, self.message)
    }
}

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
    /// The wrench QP's parameters (μ is the certification friction).
    pub wrench: WrenchConfig,
    /// The wrench certificate's thresholds.
    pub wrench_tol: WrenchTolerances,
    /// The pad's contact patch and the largest normal variation over it.
    pub patch: PatchConfig,
    /// The smallest disturbance margin accepted (per newton of total normal force).
    pub min_margin: Real,
    /// Total normal force of the written contact forces, newtons.
    pub grip_force: Real,
    /// The pregrasp's opening and the least a certified one reaches.
    pub approach: ApproachConfig,
}

/// Fractions of the tip radius bounding the default band: the sphere pressed 1.2–4.8 mm into
/// the surface for r = 12 mm.
pub const BAND_FRACTIONS: (Real, Real) = (0.6, 0.9);

impl CertifyConfig {
    /// The defaults for `scene`: band [0.6 r, 0.9 r] with r the smallest planner tip radius
    /// (for a single view, [`crate::geometry::object::Object::observed`], its upper end
    /// lowered by [`VIEW_SURFACE_ERROR`]; for a complete cloud both ends moved in by
    /// [`CLOUD_SURFACE_ERROR`]),
    /// 0.1 mm band tolerance, 0.5 mm clearance tolerance, 1e-9 rad joint tolerance,
    /// [`WrenchConfig::refinement`] with L = the object's radius and μ = [`DEFAULT_FRICTION`],
    /// [`WrenchTolerances::default`] (ε = 1e-7, ratios ≤ 1 %), a 4 mm patch with at most 20°
    /// of normal variation, margin ≥ [`DEFAULT_MIN_MARGIN`] and a [`DEFAULT_GRIP_FORCE`] grip.
    pub fn for_scene(scene: &Scene) -> Self {
        let r = scene.model.smallest_planner_tip_radius();
        let r = if r.is_finite() { r } else { 0.0 };
        let mut wrench = WrenchConfig::refinement(scene.object_radius);
        wrench.mu = DEFAULT_FRICTION;
        // A view's front may lie outside the true surface (VIEW_SURFACE_ERROR): a tip
        // certified that much below d_max on the view is within d_max on the object. A
        // complete cloud's surface may lie either side (CLOUD_SURFACE_ERROR).
        let (raise, lower) = if scene.object.observed.is_some() {
            (0.0, VIEW_SURFACE_ERROR)
        } else if scene.object.cloud_surface().is_some() {
            (CLOUD_SURFACE_ERROR, CLOUD_SURFACE_ERROR)
        } else {
            (0.0, 0.0)
        };
        Self {
            d_min: BAND_FRACTIONS.0 * r + raise,
            d_max: BAND_FRACTIONS.1 * r - lower,
            band_tol: 1e-4,
            clearance_tol: 5e-4,
            joint_tol: 1e-9,
            wrench,
            wrench_tol: WrenchTolerances::default(),
            patch: PatchConfig::default(),
            min_margin: DEFAULT_MIN_MARGIN,
            grip_force: DEFAULT_GRIP_FORCE,
            approach: ApproachConfig::default(),
        }
    }

    /// The same thresholds with the user's friction, grip force and margin.
    pub fn with_options(mut self, options: &CertifyOptions) -> Self {
        self.wrench.mu = options.friction;
        self.grip_force = options.grip_force;
        self.min_margin = options.min_margin;
        self
    }
}

/// The metrics of `dexgrasp.grasps/1`, recomputed from q, plus Ferrari–Canny Q1 and the
/// disturbance margin.
#[derive(Clone, Debug, PartialEq)]
pub struct GraspMetrics {
    /// J of the fresh wrench QP, N² (NaN when it could not be computed).
    pub wrench_residual: Real,
    /// ‖Σf‖ / mean‖f‖ of the written (squeeze) forces, a fraction.
    pub force_ratio: Real,
    /// ‖Σ(p−c)×f‖ / mean‖(p−c)×f‖ of the written forces, a fraction.
    pub torque_ratio: Real,
    /// Signed distance of each planner tip centre to the object, metres, in contact order.
    pub tip_signed_distances: Vec<Real>,
    /// Smallest clearance of any shape not on a fingertip link to the object or the table,
    /// metres.
    pub min_link_clearance: Real,
    /// Smallest clearance between two hand shapes that no joint connects, metres.
    pub min_self_clearance: Real,
    /// Ferrari–Canny ε (see [`crate::wrench::certificate::WrenchCertificate::q1`]).
    pub q1: Real,
    /// The largest force on the object resisted in the weakest of ±x, ±y, ±z, per newton of
    /// total normal force (NaN when it could not be computed).
    pub disturbance_margin: Real,
    /// The normal's variation over each contact's patch, radians, in contact order.
    pub normal_variation: Vec<Real>,
}

/// The outcome of [`certify`]: everything a grasp record needs, recomputed from q.
#[derive(Clone, Debug)]
pub struct Certificate {
    /// True only when no check failed.
    pub certified: bool,
    /// Every failed check; empty when certified.
    pub failures: Vec<Failure>,
    /// Planner tip centres (world), in contact order.
    pub tip_centers: Vec<Point3>,
    /// Each tip's closest surface point and the patch's outward normal (world), in contact
    /// order.
    pub contacts: Vec<Contact>,
    /// The balanced squeeze forces the fingers apply to the object, total normal force
    /// `grip_force`, newtons (world); they point into the object (f · n < 0). NaN when they
    /// could not be computed.
    pub forces: Vec<Vec3>,
    /// The recomputed metrics.
    pub metrics: GraspMetrics,
    /// The pregrasp the hand closes from ([`approach`]); `None` when the contact forces
    /// could not be computed.
    pub approach: Option<Approach>,
}

impl Certificate {
    /// Whether some failure is of kind `check`.
    pub fn fails(&self, check: Check) -> bool {
        self.failures.iter().any(|f| f.check == check)
    }

    /// Every failure in words, joined by "; ".
    pub fn failure_summary(&self) -> String {
        let words: Vec<String> = self.failures.iter().map(|f| f.to_string()).collect();
        words.join("; ")
    }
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
/// use dexgrasp::grasp::certify::{certify, Check, CertifyConfig};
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
/// let band = cert.failures.iter().filter(|f| f.check == Check::Band);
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
    let mut fail = |check: Check, message: String| failures.push(Failure { check, message });

    let mut tip_centers = Vec::new();
    let mut contacts = Vec::new();
    let mut distances = Vec::new();
    let mut variation = Vec::new();
    for &t in &model.planner_fingers {
        let finger = &model.fingertips[t].finger;
        let center = kin.fingertip_center(model, t);
        let tc = tip_contact(&scene.object.sdf, &scene.body_to_world, &center);
        let d = tc.signed_distance;
        if !(d >= cfg.d_min - cfg.band_tol && d <= cfg.d_max + cfg.band_tol) {
            fail(
                Check::Band,
                format!(
                    "{finger} tip signed distance {:.2} mm outside [{:.2}, {:.2}] mm",
                    1e3 * d,
                    1e3 * cfg.d_min,
                    1e3 * cfg.d_max
                ),
            );
        }
        let mut contact = tc.contact;
        match patch_normal_world(
            &scene.object.sdf,
            &scene.body_to_world,
            &contact.point,
            cfg.patch.radius,
        ) {
            Ok(patch) => {
                if !patch.is_stable(&cfg.patch) {
                    fail(
                        Check::NormalStability,
                        format!(
                            "{finger} contact: the normal varies by {:.1}° > {:.1}° over the {:.1} mm patch (an edge or a rim)",
                            patch.variation.to_degrees(),
                            cfg.patch.max_variation.to_degrees(),
                            1e3 * cfg.patch.radius
                        ),
                    );
                }
                contact.normal = patch.normal;
                variation.push(patch.variation);
            }
            Err(e) => {
                fail(
                    Check::NormalStability,
                    format!("{finger} contact: no patch normal: {e}"),
                );
                variation.push(Real::NAN);
            }
        }
        if let Some(view) = &scene.object.observed {
            let local = scene.body_to_world.inverse_transform_point(&contact.point);
            let normal = scene
                .body_to_world
                .inverse_transform_vector(&contact.normal);
            let seen = view.measure(&local, &normal, cfg.patch.radius);
            if !seen.near(view.tolerance) {
                fail(
                    Check::Unobserved,
                    format!(
                        "{finger} contact {:.2} mm from the nearest observed point > {:.2} mm: on the hidden side of the view",
                        1e3 * seen.distance,
                        1e3 * view.tolerance
                    ),
                );
            }
            if !seen.on_surface() {
                fail(
                    Check::Unobserved,
                    format!(
                        "{finger} contact {:.2} mm along its normal from the nearest observed point > {:.2} mm: on a surface the view closes over (a recess under a rim)",
                        1e3 * seen.offset,
                        1e3 * MAX_OBSERVED_NORMAL_OFFSET
                    ),
                );
            }
            if seen.patch_empty() {
                fail(
                    Check::Unobserved,
                    format!(
                        "{finger} contact: no observed point within {:.1} mm: the view saw no surface there",
                        1e3 * cfg.patch.radius
                    ),
                );
            } else {
                if !seen.bounded() {
                    fail(
                        Check::Unobserved,
                        format!(
                            "{finger} contact {:.2} mm along its normal from the mean observed point within {:.1} mm > {:.2} mm: off the surface the view saw",
                            1e3 * seen.patch_offset,
                            1e3 * cfg.patch.radius,
                            1e3 * MAX_PATCH_OFFSET
                        ),
                    );
                }
                if !seen.steady(cfg.patch.max_variation) {
                    fail(
                        Check::NormalStability,
                        format!(
                            "{finger} contact: the observed normals within {:.1} mm turn by {:.1}° > {:.1}° from the contact normal (an edge the view rounds off)",
                            1e3 * cfg.patch.radius,
                            seen.spread.to_degrees(),
                            cfg.patch.max_variation.to_degrees()
                        ),
                    );
                }
                if !seen.agrees() {
                    let message = match seen.fine_turn {
                        Some(fine) if seen.turn <= seen.turn_limit => format!(
                            "{finger} contact: its normal is {:.1}° > {:.1}° from the mean of the finer observed normals ({FINE_NORMAL_NEIGHBOURS} neighbours) within {:.1} mm (a rim the estimated normals round off)",
                            fine.to_degrees(),
                            seen.turn_limit.to_degrees(),
                            1e3 * cfg.patch.radius
                        ),
                        _ => format!(
                            "{finger} contact: its normal is {:.1}° > {:.1}° from the mean observed normal within {:.1} mm (the view's surface runs on where the object turns away)",
                            seen.turn.to_degrees(),
                            seen.turn_limit.to_degrees(),
                            1e3 * cfg.patch.radius
                        ),
                    };
                    fail(Check::NormalStability, message);
                }
            }
        }
        if let Some(fitted) = scene.object.cloud_surface() {
            let local = scene.body_to_world.inverse_transform_point(&contact.point);
            let normal = scene
                .body_to_world
                .inverse_transform_vector(&contact.normal);
            let seen = fitted.data_support(&local, &normal, cfg.patch.radius);
            if !seen.on_surface() {
                fail(
                    Check::Unobserved,
                    format!(
                        "{finger} contact {:.2} mm along its normal from the nearest cloud point > {:.2} mm: where the fitted surface rounds an edge off",
                        1e3 * seen.offset,
                        1e3 * MAX_OBSERVED_NORMAL_OFFSET
                    ),
                );
            }
            if !seen.agrees() {
                fail(
                    Check::NormalStability,
                    format!(
                        "{finger} contact: its normal is {:.1}° > {:.1}° from the mean cloud normal within {:.1} mm (where the fitted surface rounds an edge off)",
                        seen.turn.to_degrees(),
                        seen.turn_limit.to_degrees(),
                        1e3 * cfg.patch.radius
                    ),
                );
            }
        }
        tip_centers.push(center);
        contacts.push(contact);
        distances.push(d);
    }

    let exact = scene.exact_object_collider();
    let clearances = scene.collider.evaluate(model, &kin, Some(exact), true);
    let mut min_link_clearance = Real::INFINITY;
    for c in &clearances {
        let shape = &scene.collider.shapes[c.shape];
        if shape.fingertip.is_none() {
            min_link_clearance = min_link_clearance.min(c.distance);
        }
        let pad_floor = match (c.obstacle, shape.pad_of) {
            (Obstacle::Object, Some(t)) => Some(cfg.d_min - model.fingertips[t].radius),
            _ => None,
        };
        match pad_floor {
            Some(floor) if !passes(c.distance, floor - cfg.band_tol) => fail(
                Check::ObjectClearance,
                format!(
                    "{} pad pressed {:.2} mm into the object > {:.2} mm (its sphere's band)",
                    model.fingertips[shape.pad_of.unwrap_or_default()].finger,
                    -1e3 * c.distance,
                    -1e3 * floor
                ),
            ),
            None if !passes(c.distance, -cfg.clearance_tol) => {
                let check = match c.obstacle {
                    Obstacle::Object => Check::ObjectClearance,
                    Obstacle::Table => Check::TableClearance,
                };
                fail(check, clearance_failure(scene, c, cfg.clearance_tol));
            }
            _ => {}
        }
    }

    let mut min_self_clearance = Real::INFINITY;
    let reach = scene.collider.config.margin;
    for c in scene
        .self_collision
        .evaluate(model, &scene.collider, &kin, reach)
    {
        min_self_clearance = min_self_clearance.min(c.distance);
        if !passes(c.distance, -cfg.clearance_tol) {
            fail(
                Check::SelfCollision,
                self_collision_failure(scene, &c, cfg.clearance_tol),
            );
        }
    }

    for (jt, v) in model.joints.iter().zip(&q.joints) {
        if *v < jt.lower - cfg.joint_tol || *v > jt.upper + cfg.joint_tol {
            fail(
                Check::JointLimits,
                format!(
                    "joint {} = {v:.6} rad outside its limits [{:.6}, {:.6}] rad",
                    jt.name, jt.lower, jt.upper
                ),
            );
        }
    }
    for &(j, held) in &model.held_joints {
        let v = q.joints[j];
        if (v - held).abs() > cfg.joint_tol {
            fail(
                Check::JointLimits,
                format!(
                    "held joint {} = {v:.6} rad, must stay at {held:.6} rad",
                    model.joints[j].name
                ),
            );
        }
    }

    let nan = Real::NAN;
    let (wrench_residual, q1) =
        match certify_wrench(&contacts, &scene.com_world, &cfg.wrench, &cfg.wrench_tol) {
            Ok(w) => {
                for f in &w.failures {
                    fail(Check::Wrench, f.clone());
                }
                (w.solution.j, w.q1)
            }
            Err(e) => {
                fail(Check::Wrench, format!("the QP could not be set up: {e}"));
                (nan, nan)
            }
        };

    let mu = cfg.wrench.mu;
    let disturbance = match disturbance_margin(&contacts, &scene.com_world, mu) {
        Ok(m) => {
            if !passes(m.margin, cfg.min_margin) {
                fail(
                    Check::Margin,
                    format!(
                        "disturbance margin {:.3} N/N along {} < {:.3} N/N (μ = {mu}): the grasp resists only {:.2} N there at a {} N grip",
                        m.margin,
                        DIRECTION_LABELS[m.weakest],
                        cfg.min_margin,
                        m.margin * cfg.grip_force,
                        cfg.grip_force
                    ),
                );
            }
            m.margin
        }
        Err(e) => {
            fail(Check::Margin, format!("no disturbance margin: {e}"));
            nan
        }
    };
    let forces = match squeeze_forces(&contacts, &scene.com_world, mu, cfg.grip_force) {
        Ok(sq) => {
            if !sq.feasible {
                fail(
                    Check::Margin,
                    format!(
                        "the balanced squeeze needs |f_t| = {:.2} μ f_n: outside the friction cone μ = {mu}",
                        sq.worst_ratio
                    ),
                );
            }
            Some(sq.forces)
        }
        Err(e) => {
            fail(Check::Margin, format!("no balanced squeeze forces: {e}"));
            None
        }
    };
    let approach = forces.as_ref().map(|f| {
        let (a, failed) = approach(scene, q, &contacts, f, &cfg.approach, cfg.clearance_tol);
        failures.extend(failed);
        a
    });
    let forces = forces.unwrap_or_else(|| vec![Vec3::repeat(nan); contacts.len()]);

    Ok(Certificate {
        certified: failures.is_empty(),
        failures,
        metrics: GraspMetrics {
            wrench_residual,
            force_ratio: force_ratio(&forces),
            torque_ratio: torque_ratio(&contacts, &forces, &scene.com_world),
            tip_signed_distances: distances,
            min_link_clearance,
            min_self_clearance,
            q1,
            disturbance_margin: disturbance,
            normal_variation: variation,
        },
        tip_centers,
        contacts,
        forces,
        approach,
    })
}

/// `x ≥ min`, false for NaN: a clearance that cannot be computed does not pass.
pub(crate) fn passes(x: Real, min: Real) -> bool {
    x >= min
}

/// "link_1 (shape 5) and link_5 (shape 9) overlap by 3.36 mm > 0.50 mm".
pub(crate) fn self_collision_failure(scene: &Scene, c: &PairClearance, tol: Real) -> String {
    let name = |s: usize| &scene.model.links[scene.collider.shapes[s].link].name;
    format!(
        "{} (shape {}) and {} (shape {}) overlap by {:.2} mm > {:.2} mm",
        name(c.a),
        c.a,
        name(c.b),
        c.b,
        -1e3 * c.distance,
        1e3 * tol
    )
}

/// "link link_2 (shape 1) clearance to the object −1.23 mm < −0.50 mm".
pub(crate) fn clearance_failure(scene: &Scene, c: &ShapeClearance, tol: Real) -> String {
    let shape = &scene.collider.shapes[c.shape];
    let link = &scene.model.links[shape.link].name;
    let what = match (shape.planner_tip, shape.fingertip) {
        (Some(t), _) => format!("{} tip", scene.model.fingertips[t].finger),
        (None, Some(t)) => format!("{} fingertip", scene.model.fingertips[t].finger),
        (None, None) => "link".to_string(),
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
