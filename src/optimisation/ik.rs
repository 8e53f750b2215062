//! Step 2 of §3.4: inverse kinematics for the projected placement P′.
//!
//! # Math
//! Find q′ with the tip centres near their targets tᵢ = p′ᵢ + n̂ᵢ·d̄ (d̄ = (d_min + d_max)/2),
//! the band D(Kᵢ(q′)) ∈ [d_min, d_max], every clearance ≥ m and the joint limits:
//!
//! ```text
//!   min_q  Σᵢ w_p² ‖Kᵢ(q) − tᵢ‖²   s.t. the hinges of `constraints` vanish,
//! ```
//!
//! solved in two phases from each wrist seed of [`wrist_seeds`] by the [`FeasibilitySolver`]:
//!
//! 1. *Reach* (cheap: forward kinematics only, no SDF or clearance queries): the tip centres
//!    to tᵢ, plus a weaker pull of each distal link's origin (the knuckle) to tᵢ + n̂ᵢ·ℓᵢ
//!    (ℓᵢ the knuckle-to-tip length) so the distal links point into the surface (the distal
//!    boxes are wider than the tip spheres and collide when the finger is tilted). Joint
//!    limits through the solver's clamping.
//! 2. *Full*: from phase 1, the tangential tip residuals w_p·bₖᵀ(Kᵢ − tᵢ) (bₖ ⊥ n̂ᵢ; the
//!    band governs the normal part) with the band and clearance hinges of `constraints`. If
//!    the hinges cannot all hold, w_p is lowered step by step (warm-started). Phase 2 runs on
//!    the best-scored basins (`PHASE2_SEEDS`) until one succeeds, or with `ik_accept_held`
//!    (the default outside `gen_dataset`) until one has its hinges holding, wherever its tips
//!    end within `ik_abandon_distance`; only if none of them has
//!    the hinges holding is a weak-w_p solve from their raw seeds the fallback, in rank order
//!    until one holds. A continuation whose hinges fail with a tip farther than
//!    `CONTINUATION_GIVE_UP` × `ik_abandon_distance` from its target stops there, before the
//!    weaker weights, which mostly let the tips drift farther. When the best-scored basin's
//!    continuation ends with a tip farther than `ik_abandon_distance` from its target, the
//!    placement is given up there: no other basin and no fallback
//!    ([`IkOutcome::abandoned`]).
//!
//! Each phase stops once an accepted step lowers its cost by less than a fraction of itself
//! (`stall_tests`): on an object seen whole 1e-2 in phase 1 and 1e-3 in phase 2, whose last
//! steps below that took about half of IK's time and certified nothing more; on a single
//! view 1e-3 and the solver's own 1e-6, where they did.
//!
//! Without the band (`ik_band: false`, the paper's "CVAE only" ablation, §4.3) phase 2 is the
//! nearest collision-free IK: the full residuals w_p(Kᵢ − tᵢ) with the clearance hinges only,
//! and the position error is the full distance ‖Kᵢ − tᵢ‖.
//!
//! The position error is maxᵢ of the tangential distance ‖(I − n̂ᵢn̂ᵢᵀ)(Kᵢ − tᵢ)‖. A seed
//! succeeds when the constraints hold and that error is at most `ik_position_tolerance`.
//! Clearances use `constraints::solver_collider`: boxes refined only near the margin, and shapes whose
//! cheap bound (object bounding sphere, table height) clears the margin skipped outright.
//!
//! # Wrist seeds
//! On the Allegro model the fingers extend along +z of the root link and curl towards +x (the
//! palm normal); the thumb sits below the fingers along z. A seed maps root +x to an approach
//! direction a and root +z to the thumb → fingers direction u (orthogonalised against a),
//! optionally rolled about a, with joints at the middle of their ranges, and places the root
//! so that the seed's tip-centre centroid lands on the targets' centroid. First come the
//! Kabsch fit of the mid-range tip triangle to the target triangle and that fit rolled by
//! ±0.3 rad about the triangle normal. Then approach directions,
//! in order: the contact triangle's normal (pointing down), straight down, and the two
//! horizontal directions perpendicular to u; rolls 0 and ±0.4 rad.

use super::constraints::{
    push_constraints, solver_collider, tip_values, tips, values_only, ClearanceMemory, Rows,
    Violations,
};
use super::solver::{
    free_directions, FeasibilitySolver, LevenbergMarquardt, ResidualProblem, Residuals, SolveStats,
};
use super::{project_placement, OptimisationError, RefineConfig, SurfacePoint};
use crate::grasp::Scene;
use crate::hand::collision::HandCollider;
use crate::hand::{HandConfig, HandModel, Kinematics};
use crate::math::{centroid, Iso3, Point3, Real, UnitQuat, Vec3};
use crate::wrench::contact::TipContact;
use nalgebra::{Matrix3, Rotation3, Translation3};

/// The IK answer over all seeds.
#[derive(Clone, Debug)]
pub struct IkOutcome {
    /// q′: the best seed's result.
    pub config: HandConfig,
    /// The tip-centre targets tᵢ.
    pub targets: Vec<Point3>,
    /// Index of the chosen seed in [`wrist_seeds`].
    pub seed: usize,
    /// Which constraint groups fail at q′ (solver's view; certify separately): why IK
    /// rejects a placement.
    pub violations: Violations,
    /// maxᵢ ‖Kᵢ(q′) − tᵢ‖, metres.
    pub position_error: Real,
    /// One entry per seed tried, in seed order.
    pub attempts: Vec<SolveStats>,
    /// Phase 2 stopped after the best-scored basin, whose tips ended farther than
    /// `ik_abandon_distance` from their targets: the placement is out of the hand's reach.
    pub abandoned: bool,
}

impl IkOutcome {
    /// The band and clearance constraints hold at q′ (solver's view; certify separately).
    pub fn constraints_hold(&self) -> bool {
        self.violations.hold()
    }

    /// Total seconds over all seeds.
    pub fn seconds(&self) -> Real {
        self.attempts.iter().map(|a| a.seconds).sum()
    }

    /// Total solver runs over all seeds (phase 1, phase 2 steps and fallbacks).
    pub fn solves(&self) -> usize {
        self.attempts.iter().map(|a| a.solves).sum()
    }

    /// Total residual evaluations over all seeds.
    pub fn evaluations(&self) -> usize {
        self.attempts.iter().map(|a| a.evaluations).sum()
    }

    /// Total iterations over all seeds.
    pub fn iterations(&self) -> usize {
        self.attempts.iter().map(|a| a.iterations).sum()
    }
}

/// The tip-centre targets tᵢ = p′ᵢ + n̂ᵢ·d̄.
pub fn targets(scene: &Scene, projected: &[SurfacePoint], config: &RefineConfig) -> Vec<Point3> {
    let offset = config.tip_offset(scene);
    projected
        .iter()
        .map(|s| s.point + s.normal * offset)
        .collect()
}

fn seed_joints(model: &HandModel) -> Vec<Real> {
    let mut q: Vec<Real> = model
        .joints
        .iter()
        .map(|j| 0.5 * (j.lower + j.upper))
        .collect();
    for &(j, v) in &model.held_joints {
        q[j] = v;
    }
    q
}

/// A unit vector orthogonal to `a` (unit), as close to `u` as possible.
fn orthogonal(a: &Vec3, u: &Vec3) -> Vec3 {
    let v = u - a * a.dot(u);
    if v.norm() > 1e-6 {
        v.normalize()
    } else {
        crate::math::least_aligned_axis(a).cross(a).normalize()
    }
}

/// The wrist seeds for tip-centre targets `targets` (module docs), deterministic.
pub fn wrist_seeds(model: &HandModel, targets: &[Point3]) -> Vec<HandConfig> {
    let joints = seed_joints(model);
    let rest = HandConfig {
        wrist: Iso3::identity(),
        joints: joints.clone(),
    };
    let kin = Kinematics::new(model, &rest);
    let tips_hand = kin.planner_tip_centers(model);
    let c_hand = centroid(&tips_hand);
    let c_world = centroid(targets);
    let fingers = if targets.len() > 1 {
        centroid(&targets[1..])
    } else {
        c_world
    };
    let u = fingers - targets.first().copied().unwrap_or(c_world);
    let mut approaches: Vec<Vec3> = Vec::new();
    if targets.len() >= 3 {
        let n = (targets[1] - targets[0]).cross(&(targets[2] - targets[0]));
        if n.norm() > 1e-9 {
            let n = n.normalize();
            approaches.push(if n.z > 0.0 { -n } else { n });
        }
    }
    approaches.push(-Vec3::z());
    let side = Vec3::z().cross(&u);
    if side.norm() > 1e-9 {
        approaches.push(side.normalize());
        approaches.push(-side.normalize());
    }
    let mut seeds = Vec::new();
    // The Kabsch fit of the mid-range tip triangle to the target triangle, and the same fit
    // rolled about the targets' normal.
    if let Some(fit) = kabsch(&tips_hand, targets) {
        seeds.push(HandConfig {
            wrist: fit,
            joints: joints.clone(),
        });
        if let Some(n) = approaches.first().copied().filter(|_| targets.len() >= 3) {
            for roll in [0.3, -0.3] {
                let turn = UnitQuat::from_scaled_axis(n * roll);
                let rotation = turn * fit.rotation;
                let p = c_world.coords - rotation * c_hand.coords;
                seeds.push(HandConfig {
                    wrist: Iso3::from_parts(Translation3::from(p), rotation),
                    joints: joints.clone(),
                });
            }
        }
    }
    for (k, a) in approaches.iter().enumerate() {
        if approaches[..k].iter().any(|b| b.dot(a) > 0.99) {
            continue;
        }
        let z = orthogonal(a, &u);
        let y = z.cross(a);
        let base = UnitQuat::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
            Matrix3::from_columns(&[*a, y, z]),
        ));
        for roll in [0.0, 0.4, -0.4] {
            let rotation = UnitQuat::from_scaled_axis(a * roll) * base;
            let p = c_world.coords - rotation * c_hand.coords;
            seeds.push(HandConfig {
                wrist: Iso3::from_parts(Translation3::from(p), rotation),
                joints: joints.clone(),
            });
        }
    }
    seeds
}

/// Which residuals an [`IkProblem`] stacks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    /// Tip positions only (joint limits through the solver's clamping): cheap, no clearances.
    Reach,
    /// Tip positions with the band and clearance hinges.
    Full,
}

struct IkProblem<'s, 'a> {
    scene: &'s Scene<'a>,
    config: &'s RefineConfig,
    targets: &'s [Point3],
    collider: &'s HandCollider,
    /// Phase 1 only: where each tip link's origin should sit so that the distal link points
    /// straight into the surface, tᵢ + n̂ᵢ·(knuckle-to-tip length) (weighted by [`KNUCKLE_WEIGHT`]).
    knuckles: &'s [Point3],
    /// Outward normals n̂ᵢ at p′ᵢ.
    normals: &'s [Vec3],
    phase: Phase,
    /// The object clearances phase 2 measured, to skip shapes still clear of the hinges.
    memory: ClearanceMemory,
}

/// The link whose origin is the knuckle of planner tip `t`: the tip link's parent (the distal
/// link; the tip link itself when it is the root).
fn knuckle_link(model: &HandModel, t: usize) -> usize {
    let link = model.fingertips[t].link;
    model.links[link].parent.unwrap_or(link)
}

/// Distance from the knuckle to the tip centre of planner tip `t` (constant: the distal
/// joint sits at the knuckle).
fn knuckle_length(model: &HandModel, t: usize) -> Real {
    let tip = &model.fingertips[t];
    let link = &model.links[tip.link];
    if link.parent.is_some() {
        (link.origin * tip.offset).coords.norm()
    } else {
        tip.offset.coords.norm()
    }
}

/// Phase 1 stops once an accepted step lowers its cost by less than this fraction: it only
/// has to find the basin that phase 2 polishes. On an object seen whole, measured against
/// 1e-3 on 40 screened CVAE placements of each of the six YCB scans: 195 certified against
/// 194 in 45 % fewer evaluations; `cargo bench --bench infer -- "seen 0"`: `analytic` 94
/// samples for its 60 grasps against 104, `mixed` the same 84 samples, the soup can's 10
/// grasps in 0.20-0.23 s against 0.32-0.39 s (runs alternating). On single views it lost
/// (945 samples for 71 grasps against 828), so a view keeps
/// [`PHASE1_VIEW_MIN_RELATIVE_DECREASE`].
const PHASE1_MIN_RELATIVE_DECREASE: Real = 1e-2;

/// Phase 1's stall test on a single view.
const PHASE1_VIEW_MIN_RELATIVE_DECREASE: Real = 1e-3;

/// On an object seen whole, phase 2 and the fallback stop once an accepted step lowers their
/// cost by less than this fraction. Measured on 40 screened CVAE placements of each of the six
/// YCB scans: 194 certified against 192 with the solver's own 1e-6, in half of phase 2's time
/// (the lying cracker box 1.55 s against 3.33 s); 1e-2 and 3e-3 certified 186. On single
/// views (ten views of three scans, 160 analytic placements at most each) it lost grasps:
/// 68 in 851 samples against 71 in 828, and 1e-4 lost 3 of 39 on the five views it changed,
/// so a view keeps the solver's own test.
const PHASE2_MIN_RELATIVE_DECREASE: Real = 1e-3;

/// `solver` stopping once an accepted step lowers the cost by less than `stall` of itself
/// (or by its own test, when looser).
fn with_stall(solver: &LevenbergMarquardt, stall: Real) -> LevenbergMarquardt {
    LevenbergMarquardt {
        min_relative_decrease: solver.min_relative_decrease.max(stall),
        ..*solver
    }
}

/// The stall tests of phases 1 and 2 for `scene`: looser on an object seen whole, where the
/// last small steps certified nothing more, than on a single view, where they did.
fn stall_tests(scene: &Scene) -> (Real, Real) {
    match scene.object.observed {
        Some(_) => (PHASE1_VIEW_MIN_RELATIVE_DECREASE, 0.0),
        None => (PHASE1_MIN_RELATIVE_DECREASE, PHASE2_MIN_RELATIVE_DECREASE),
    }
}

/// Relative weight of the phase-1 knuckle residuals.
const KNUCKLE_WEIGHT: Real = 0.3;

impl ResidualProblem for IkProblem<'_, '_> {
    fn evaluate(&mut self, q: &HandConfig) -> Result<Residuals, OptimisationError> {
        let model = self.scene.model;
        let kin = Kinematics::new(model, q);
        let w = self.config.ik_position_weight;
        let tol = self.config.ik_position_tolerance;
        if self.phase == Phase::Reach {
            let mut rows = Rows::default();
            for ((&t, target), knuckle) in model
                .planner_fingers
                .iter()
                .zip(self.targets)
                .zip(self.knuckles)
            {
                let link = model.fingertips[t].link;
                let c = kin.fingertip_center(model, t);
                let jac = kin.point_jacobian(model, link, &c);
                rows.push_point(w, &c, target, &jac);
                let distal = knuckle_link(model, t);
                let o = Point3::from(kin.link_pose(distal).translation.vector);
                let jac_o = kin.point_jacobian(model, distal, &o);
                rows.push_point(KNUCKLE_WEIGHT * w, &o, knuckle, &jac_o);
            }
            // No stopping test: phase 1 runs until it stalls (it is cheap).
            return Ok(rows.into_residuals(model.dof(), false));
        }
        let (tcs, jacs) = tips(self.scene, &kin);
        let mut rows = Rows::default();
        let band = self.config.ik_band;
        for (((tc, jac), t), n) in tcs.iter().zip(&jacs).zip(self.targets).zip(self.normals) {
            if band {
                push_tangential(&mut rows, w, &tc.tip_center, t, n, jac);
            } else {
                rows.push_point(w, &tc.tip_center, t, jac);
            }
        }
        let ok = push_constraints(
            self.scene,
            self.collider,
            self.config,
            &kin,
            &tcs,
            &jacs,
            band,
            &mut rows,
            Some(&mut self.memory),
        )
        .hold();
        let close = position_error(&tcs, self.targets, self.normals, band) <= tol;
        Ok(rows.into_residuals(model.dof(), ok && close))
    }
}

/// Adds w·bₖᵀ(x − t) for the two tangent directions bₖ ⊥ n̂ (the band governs the normal part).
fn push_tangential(
    rows: &mut Rows,
    w: Real,
    x: &Point3,
    t: &Point3,
    n: &Vec3,
    jac: &nalgebra::Matrix3xX<Real>,
) {
    let b1 = crate::math::least_aligned_axis(n).cross(n).normalize();
    let b2 = n.cross(&b1);
    for b in [b1, b2] {
        rows.push(w * b.dot(&(x - t)), w * jac.tr_mul(&b));
    }
}

/// maxᵢ of the tip centre's distance from its target, in the tangent plane at p′ᵢ when
/// `tangential` (the band governs the normal part), else in full, metres.
fn position_error(
    tips: &[TipContact],
    targets: &[Point3],
    normals: &[Vec3],
    tangential: bool,
) -> Real {
    tips.iter()
        .zip(targets)
        .zip(normals)
        .map(|((tc, t), n)| {
            let e = tc.tip_center - t;
            if tangential {
                (e - n * n.dot(&e)).norm()
            } else {
                e.norm()
            }
        })
        .fold(0.0, Real::max)
}

/// Phase-2 position weights, as factors of `ik_position_weight`, tried in turn until the
/// constraints hold.
const PHASE2_WEIGHT_FACTORS: [Real; 4] = [1.0, 0.3, 0.1, 0.03];

/// A phase-2 continuation whose hinges fail with a tip farther than this many times
/// `ik_abandon_distance` from its target is not tried at the weaker position weights. Measured
/// on the lying cracker box (`infer --grasps 10`, phase-2 evaluations counted): at 1.5,
/// `mixed` over seeds 0–19 took 61,162 evaluations for 463 samples against 64,486 for 459
/// without the rule, and `--proposer analytic` over seeds 0–9 52,663 for 363 against 56,619
/// for 365. At 1 (the give-up distance itself) `mixed` took 57,195 for 469, but `analytic`
/// 401 samples: its basins at rank 1 and later do come back within 2 cm at a weaker weight.
/// At 2, `analytic` 55,912 for 365.
const CONTINUATION_GIVE_UP: Real = 1.5;

/// Position-weight factor of the fallback solve from the raw seed.
const FALLBACK_WEIGHT_FACTOR: Real = 0.03;

/// Whether two phase-1 results agree to `tolerance` in every local coordinate (metres for
/// the wrist translation, radians otherwise).
fn same_basin(a: &HandConfig, b: &HandConfig, tolerance: Real) -> bool {
    a.local_difference(b).iter().all(|d| d.abs() <= tolerance)
}

/// The rigid motion (R, t) minimising Σᵢ ‖R aᵢ + t − bᵢ‖² (Kabsch), `None` when degenerate.
fn kabsch(a: &[Point3], b: &[Point3]) -> Option<Iso3> {
    if a.len() != b.len() || a.len() < 3 {
        return None;
    }
    let (ca, cb) = (centroid(a), centroid(b));
    let mut h = Matrix3::zeros();
    for (x, y) in a.iter().zip(b) {
        h += (y - cb) * (x - ca).transpose();
    }
    let svd = h.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let d = (u * v_t).determinant().signum();
    let r = u * Matrix3::from_diagonal(&Vec3::new(1.0, 1.0, d)) * v_t;
    if !r.iter().all(|x| x.is_finite()) {
        return None;
    }
    let rotation = UnitQuat::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let p = cb.coords - rotation * ca.coords;
    Some(Iso3::from_parts(Translation3::from(p), rotation))
}

/// Seeds (distinct phase-1 basins, best score first) that get phase 2 and, when none of
/// them has the constraints holding, the fallback. Before, each seed's fallback ran as soon as
/// its own continuation failed, and more seeds followed while none held: on 384 screened
/// placements of the six real scans those fallbacks certified no grasp that the deferred
/// ones miss, and took a third of phase 2's time on the lying cracker box.
const PHASE2_SEEDS: usize = 5;

/// Spacing of the box-edge probes in the basin scores' clearances ([`violation`]), metres:
/// coarser than the solvers' 3 mm. Phase 1 ignores collisions, so its results mostly leave
/// links deep in the object, whose deepest probe is a box corner (every edge's ends are
/// probed at any spacing); the score only ranks the basins. On the lying cracker box
/// (`infer --seed 0` … `3`) 38 of 40 grasps came out the same as with 3 mm; over seeds 0–7
/// the same 173 samples, and the refinement took 11 % less CPU (2978 against 3364 ms).
const RANK_PROBE_SPACING: Real = 0.01;

/// The band and clearance hinges at `q` without a memory: their rows, which groups fail, and
/// the tips' contacts; `scorer` is a [`values_only`] collider. [`violation`] and [`assess`]
/// read them.
fn hinges(
    scene: &Scene,
    scorer: &HandCollider,
    config: &RefineConfig,
    q: &HandConfig,
) -> (Rows, Violations, Vec<TipContact>) {
    let kin = Kinematics::new(scene.model, q);
    let (tcs, jacs) = tip_values(scene, &kin);
    let mut rows = Rows::default();
    let violated = push_constraints(
        scene,
        scorer,
        config,
        &kin,
        &tcs,
        &jacs,
        config.ik_band,
        &mut rows,
        None,
    );
    (rows, violated, tcs)
}

/// Σ of the squared band and clearance hinges at `q` (0 when they all hold); `scorer` is a
/// [`values_only`] collider.
fn violation(scene: &Scene, scorer: &HandCollider, config: &RefineConfig, q: &HandConfig) -> Real {
    let (rows, _, _) = hinges(scene, scorer, config, q);
    rows.values.iter().map(|v| v * v).sum()
}

/// Which groups of the band and clearance constraints fail at `q`, and the tip position
/// error; `scorer` is a [`values_only`] collider.
fn assess(
    scene: &Scene,
    scorer: &HandCollider,
    config: &RefineConfig,
    q: &HandConfig,
    targets: &[Point3],
    normals: &[Vec3],
) -> (Violations, Real) {
    let (_, violated, tcs) = hinges(scene, scorer, config, q);
    (
        violated,
        position_error(&tcs, targets, normals, config.ik_band),
    )
}

/// Phase 1 of [`solve_ik`] for one placement: every wrist seed solved for reach (forward
/// kinematics only), the distinct basins scored. Cheap (a few ms); [`Reach::score`] ranks
/// placements by how likely phase 2 is to succeed before paying for it
/// ([`Reach::finish`]).
#[derive(Clone, Debug)]
pub struct Reach {
    targets: Vec<Point3>,
    normals: Vec<Vec3>,
    knuckles: Vec<Point3>,
    seeds: Vec<HandConfig>,
    /// (score, seed index, phase-1 result) per distinct basin, best score first.
    basins: Vec<(Real, usize, HandConfig)>,
    attempts: Vec<SolveStats>,
    /// The solvers' collider and free directions, shared by both phases.
    collider: HandCollider,
    /// The collider without gradients, for [`violation`] and [`assess`].
    scorer: HandCollider,
    free: Vec<usize>,
}

/// Phase 1 of [`solve_ik`] (module docs): the placement checked, every wrist seed solved
/// for reach, the distinct basins scored.
pub fn reach(
    scene: &Scene,
    projected: &[SurfacePoint],
    config: &RefineConfig,
) -> Result<Reach, OptimisationError> {
    reach_seeded(scene, projected, config, None)
}

/// [`reach`] from one given configuration instead of [`wrist_seeds`]: the warm start of a
/// placement near one already solved (`gen_dataset --neighbours`). Phase 1 is skipped: `seed`
/// is the one basin, so [`Reach::finish`] starts from the old grasp itself.
pub fn reach_from(
    scene: &Scene,
    projected: &[SurfacePoint],
    config: &RefineConfig,
    seed: &HandConfig,
) -> Result<Reach, OptimisationError> {
    if seed.joints.len() != scene.model.joints.len() {
        return Err(OptimisationError::BadInput(format!(
            "warm start has {} joints, the hand {}",
            seed.joints.len(),
            scene.model.joints.len()
        )));
    }
    reach_seeded(scene, projected, config, Some(seed))
}

/// [`reach`] from `seed`, or from [`wrist_seeds`] when `None`.
fn reach_seeded(
    scene: &Scene,
    projected: &[SurfacePoint],
    config: &RefineConfig,
    seed: Option<&HandConfig>,
) -> Result<Reach, OptimisationError> {
    config.validate()?;
    let model = scene.model;
    if projected.len() != model.planner_fingers.len() {
        return Err(OptimisationError::ContactCount {
            expected: model.planner_fingers.len(),
            got: projected.len(),
        });
    }
    if let Some(index) = projected
        .iter()
        .position(|s| !(s.point.coords.iter().chain(s.normal.iter())).all(|x| x.is_finite()))
    {
        return Err(OptimisationError::NonFinitePlacement { index });
    }
    let targets = targets(scene, projected, config);
    let normals: Vec<Vec3> = projected.iter().map(|s| s.normal.normalize()).collect();
    let knuckles: Vec<Point3> = model
        .planner_fingers
        .iter()
        .zip(&targets)
        .zip(projected)
        .map(|((&t, c), s)| c + s.normal.normalize() * knuckle_length(model, t))
        .collect();
    let free = free_directions(model);
    let collider = solver_collider(scene, config);
    let scorer = values_only(&collider);
    let mut ranker = scorer.clone();
    ranker.config.probe_spacing = ranker.config.probe_spacing.max(RANK_PROBE_SPACING);
    let warm = seed.is_some();
    let seeds = match seed {
        Some(q) => vec![q.clone()],
        None => wrist_seeds(model, &targets),
    };
    let mut attempts = Vec::with_capacity(seeds.len());
    // Each distinct basin is scored once by its phase-1 cost plus the squared hinge
    // violations at its phase-1 result.
    let mut reached: Vec<HandConfig> = Vec::new();
    let mut basins: Vec<(Real, usize, HandConfig)> = Vec::new();
    let phase1 = with_stall(&config.solver, stall_tests(scene).0);
    for (k, seed) in seeds.iter().enumerate() {
        let mut problem = IkProblem {
            scene,
            config,
            targets: &targets,
            collider: &collider,
            knuckles: &knuckles,
            normals: &normals,
            phase: Phase::Reach,
            memory: ClearanceMemory::default(),
        };
        let (q1, s1) = if warm {
            // A warm start already holds every constraint next to the new targets; phase 1
            // would pull the moved tip straight at its target, through whatever is in the
            // way, for phase 2 to undo. From the seed itself, phase 2 takes fewer steps and
            // certifies more (six scans: 0.76 of neighbours against 0.73).
            let r = problem.evaluate(seed)?;
            let stats = SolveStats {
                converged: r.satisfied,
                evaluations: 1,
                cost: 0.5 * r.values.norm_squared(),
                ..Default::default()
            };
            (seed.clone(), stats)
        } else {
            phase1.solve(model, &mut problem, seed, &free)?
        };
        // Seeds often fall into the same phase-1 basin; phase 2 from a repeat is skipped.
        if !reached
            .iter()
            .any(|r: &HandConfig| same_basin(&q1, r, config.ik_basin_tolerance))
        {
            reached.push(q1.clone());
            let score = s1.cost + violation(scene, &ranker, config, &q1);
            basins.push((score, k, q1));
        }
        attempts.push(s1);
    }
    basins.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    Ok(Reach {
        targets,
        normals,
        knuckles,
        seeds,
        basins,
        attempts,
        collider,
        scorer,
        free,
    })
}

/// [`project_placement`] then [`reach`]: a raw placement (world frame, planner-finger
/// order) screened by IK's first phase.
pub fn reach_placement(
    scene: &Scene,
    placement: &[Point3],
    config: &RefineConfig,
) -> Result<Reach, OptimisationError> {
    reach(scene, &project_placement(scene, placement)?, config)
}

/// The indices of the `keep` lowest `scores` (ties by index), in index order: the screen of
/// `gen_dataset --screen` ([`best_by`] with `total_cmp`).
pub fn best_by_score(scores: &[Real], keep: usize) -> Vec<usize> {
    best_by(scores, keep, Real::total_cmp)
}

/// The indices of the `keep` lowest `keys` by `cmp` (ties by index), in index order: the
/// screens of `gen_dataset` and of the analytic proposer.
pub fn best_by<K>(
    keys: &[K],
    keep: usize,
    cmp: impl Fn(&K, &K) -> std::cmp::Ordering,
) -> Vec<usize> {
    let mut order: Vec<usize> = (0..keys.len()).collect();
    order.sort_by(|&a, &b| cmp(&keys[a], &keys[b]).then(a.cmp(&b)));
    order.truncate(keep);
    order.sort_unstable();
    order
}

/// IK over the seeds of [`wrist_seeds`], two phases per seed (module docs): [`reach`], then
/// [`Reach::finish`].
pub fn solve_ik(
    scene: &Scene,
    projected: &[SurfacePoint],
    config: &RefineConfig,
) -> Result<IkOutcome, OptimisationError> {
    reach(scene, projected, config)?.finish(scene, config)
}

impl Reach {
    /// The best basin's score: its phase-1 cost ½‖r‖² (tip and knuckle residuals) plus the
    /// squared band and clearance hinge violations at its phase-1 result. Lower is better;
    /// measured on the six YCB scans (40 QP-passing triples each, phase 1 then stopping at a
    /// 1e-3 stall), placements whose score is below 100 passed IK 96 % of the time (77 of
    /// 80), those above 1000 8 % (7 of 87).
    pub fn score(&self) -> Real {
        self.basins.first().map_or(Real::INFINITY, |b| b.0)
    }

    /// Phase 2 of [`solve_ik`] from the basins of phase 1, best score first. A seed succeeds
    /// when the constraints hold *and* every tip is within `ik_position_tolerance` of its
    /// target; the loop stops at the first success (with `ik_first_success`). The result is
    /// ranked by (success, constraints hold, smaller position error). `config` must be the
    /// one [`reach`] ran with.
    pub fn finish(
        self,
        scene: &Scene,
        config: &RefineConfig,
    ) -> Result<IkOutcome, OptimisationError> {
        let model = scene.model;
        let Reach {
            targets,
            normals,
            knuckles,
            seeds,
            basins,
            mut attempts,
            collider,
            scorer,
            free,
        } = self;
        let mut best: Option<(HandConfig, usize, Violations, Real)> = None;
        let tol = config.ik_position_tolerance;
        let reach = IkProblem {
            scene,
            config,
            targets: &targets,
            collider: &collider,
            knuckles: &knuckles,
            normals: &normals,
            phase: Phase::Reach,
            memory: ClearanceMemory::default(),
        };
        let phase2 = with_stall(&config.solver, stall_tests(scene).1);
        // The full problem (hinges included) at a scaled position weight, solved from `from`.
        let solve_full = |factor: Real, from: &HandConfig| {
            let scaled = RefineConfig {
                ik_position_weight: config.ik_position_weight * factor,
                ..*config
            };
            let mut full = IkProblem {
                config: &scaled,
                phase: Phase::Full,
                memory: ClearanceMemory::default(),
                ..reach
            };
            phase2.solve(model, &mut full, from, &free)
        };
        // Fallback: the hinges from a raw seed under the weakest position weight, which finds
        // a feasible configuration farther from the targets; seeds in rank order until one
        // holds (it becomes the best: nothing before it held).
        let fallback = |seeds_in_rank: &[usize],
                        attempts: &mut Vec<SolveStats>,
                        best: &mut Option<(HandConfig, usize, Violations, Real)>|
         -> Result<(), OptimisationError> {
            for &k in seeds_in_rank {
                let (q3, s3) = solve_full(FALLBACK_WEIGHT_FACTOR, &seeds[k])?;
                attempts[k] = attempts[k].then(&s3);
                let (violated, err) = assess(scene, &scorer, config, &q3, &targets, &normals);
                if violated.hold() {
                    *best = Some((q3, k, violated, err));
                    break;
                }
            }
            Ok(())
        };
        let holds = |best: &Option<(HandConfig, usize, Violations, Real)>| {
            best.as_ref().is_some_and(|b| b.2.hold())
        };
        let use_fallback = !config.ik_targets_required;
        // Seeds whose continuation ran, in rank order; those before `fallen` had their fallback.
        let mut tried = Vec::with_capacity(PHASE2_SEEDS);
        let mut fallen = 0;
        let mut abandoned = false;
        for (rank, (_, k, q1)) in basins.into_iter().enumerate() {
            // After the best-scored few, the fallbacks, then more basins only while nothing holds.
            if rank >= PHASE2_SEEDS {
                if use_fallback && !holds(&best) {
                    fallback(&tried[fallen..], &mut attempts, &mut best)?;
                    fallen = tried.len();
                }
                if holds(&best) {
                    break;
                }
            }
            tried.push(k);
            // Phase 2: the band and clearance hinges join; where they conflict with the targets
            // the position weight is lowered step by step (warm-started), so the first success
            // is the closest the continuation finds.
            let mut q = q1;
            let mut stats = attempts[k];
            // (constraints hold, position error) of `q`, kept in step with it; the loop below
            // runs at least once (the factor list is a non-empty constant).
            let mut verdict = (Violations::default(), Real::INFINITY);
            for factor in PHASE2_WEIGHT_FACTORS {
                let (q2, s2) = solve_full(factor, &q)?;
                q = q2;
                stats = stats.then(&s2);
                verdict = assess(scene, &scorer, config, &q, &targets, &normals);
                if verdict.0.hold() || (config.ik_targets_required && verdict.1 > tol) {
                    break;
                }
                // The hinges fail with a tip well beyond the give-up distance: a weaker pull
                // lets the tips drift farther still.
                if config.ik_abandon_distance > 0.0
                    && verdict.1 > CONTINUATION_GIVE_UP * config.ik_abandon_distance
                {
                    break;
                }
            }
            attempts[k] = stats;
            let (violated, err) = verdict;
            let ok = violated.hold();
            let success = ok && err <= tol;
            let within_abandon =
                config.ik_abandon_distance <= 0.0 || err <= config.ik_abandon_distance;
            let accepted = success
                || (ok && within_abandon && config.ik_accept_held && !config.ik_targets_required);
            let better = match &best {
                None => true,
                Some((_, _, bviolated, berr)) => {
                    let bok = bviolated.hold();
                    let bsuccess = bok && *berr <= tol;
                    (success, ok, -err) > (bsuccess, bok, -*berr)
                }
            };
            if better {
                best = Some((q, k, violated, err));
            }
            if accepted && config.ik_first_success {
                break;
            }
            if rank == 0 && config.ik_abandon_distance > 0.0 && err > config.ik_abandon_distance {
                abandoned = true;
                break;
            }
        }
        if use_fallback && !holds(&best) && !abandoned {
            fallback(&tried[fallen..], &mut attempts, &mut best)?;
        }
        let (config_q, seed, violations, position_error) = best.ok_or_else(|| {
            OptimisationError::BadInput("no wrist seed for this placement".into())
        })?;
        Ok(IkOutcome {
            config: config_q,
            targets,
            seed,
            violations,
            position_error,
            attempts,
            abandoned,
        })
    }
}
