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
//! solved as one stacked least-squares problem by the [`FeasibilitySolver`] from each wrist
//! seed of [`wrist_seeds`]; the stopping test is "constraints hold and maxᵢ ‖Kᵢ − tᵢ‖ ≤
//! `ik_position_tolerance`".
//!
//! # Wrist seeds
//! On the Allegro model the fingers extend along +z of the root link and curl towards +x (the
//! palm normal); the thumb sits below the fingers along z. A seed maps root +x to an approach
//! direction a and root +z to the thumb → fingers direction u (orthogonalised against a),
//! optionally rolled about a, with joints at the middle of their ranges, and places the root
//! so that the seed's tip-centre centroid lands on the targets' centroid. Approach directions,
//! in order: the contact triangle's normal (pointing down), straight down, and the two
//! horizontal directions perpendicular to u; rolls 0 and ±0.4 rad.

use super::constraints::{position_error, push_constraints, tips, Rows};
use super::solver::{free_directions, FeasibilitySolver, ResidualProblem, Residuals, SolveStats};
use super::{OptimisationError, RefineConfig, SurfacePoint};
use crate::grasp::Scene;
use crate::hand::{HandConfig, HandModel, Kinematics};
use crate::math::{Iso3, Point3, Real, UnitQuat, Vec3};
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
    /// The band and clearance constraints hold at q′ (solver's view; certify separately).
    pub constraints_hold: bool,
    /// maxᵢ ‖Kᵢ(q′) − tᵢ‖, metres.
    pub position_error: Real,
    /// One entry per seed tried, in seed order.
    pub attempts: Vec<SolveStats>,
}

impl IkOutcome {
    /// Total seconds over all seeds.
    pub fn seconds(&self) -> Real {
        self.attempts.iter().map(|a| a.seconds).sum()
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
    let (lo, hi) = config.band(scene);
    projected
        .iter()
        .map(|s| s.point + s.normal * (0.5 * (lo + hi)))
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

fn centroid(points: &[Point3]) -> Point3 {
    let sum = points.iter().fold(Vec3::zeros(), |s, p| s + p.coords);
    Point3::from(sum / points.len().max(1) as Real)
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

struct IkProblem<'s, 'a> {
    scene: &'s Scene<'a>,
    config: &'s RefineConfig,
    targets: &'s [Point3],
}

impl ResidualProblem for IkProblem<'_, '_> {
    fn evaluate(&mut self, q: &HandConfig) -> Result<Residuals, OptimisationError> {
        let model = self.scene.model;
        let kin = Kinematics::new(model, q);
        let (tcs, jacs) = tips(self.scene, &kin);
        let mut rows = Rows::default();
        for ((tc, jac), t) in tcs.iter().zip(&jacs).zip(self.targets) {
            rows.push_point(self.config.ik_position_weight, &tc.tip_center, t, jac);
        }
        let ok = push_constraints(self.scene, self.config, &kin, &tcs, &jacs, &mut rows);
        let close = position_error(&tcs, self.targets) <= self.config.ik_position_tolerance;
        Ok(rows.into_residuals(model.dof(), ok && close))
    }
}

/// Whether the band and clearance constraints hold at `q`, and the tip position error.
fn assess(
    scene: &Scene,
    config: &RefineConfig,
    q: &HandConfig,
    targets: &[Point3],
) -> (bool, Real) {
    let kin = Kinematics::new(scene.model, q);
    let (tcs, jacs) = tips(scene, &kin);
    let mut rows = Rows::default();
    let ok = push_constraints(scene, config, &kin, &tcs, &jacs, &mut rows);
    (ok, position_error(&tcs, targets))
}

/// IK over the seeds of [`wrist_seeds`]. The best result is the first whose constraints hold
/// (with `ik_first_success`), else the one whose constraints hold with the smallest
/// position error, else the one with the smallest final cost.
pub fn solve_ik(
    scene: &Scene,
    projected: &[SurfacePoint],
    config: &RefineConfig,
) -> Result<IkOutcome, OptimisationError> {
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
    let free = free_directions(model);
    let mut attempts = Vec::new();
    let mut best: Option<(HandConfig, usize, bool, Real, Real)> = None;
    for (k, seed) in wrist_seeds(model, &targets).into_iter().enumerate() {
        let mut problem = IkProblem {
            scene,
            config,
            targets: &targets,
        };
        let (q, stats) = config.solver.solve(model, &mut problem, &seed, &free)?;
        attempts.push(stats);
        let (ok, err) = assess(scene, config, &q, &targets);
        let better = match &best {
            None => true,
            Some((_, _, bok, berr, bcost)) => match (ok, *bok) {
                (true, false) => true,
                (false, true) => false,
                (true, true) => err < *berr,
                (false, false) => stats.cost < *bcost,
            },
        };
        if better {
            best = Some((q, k, ok, err, stats.cost));
        }
        if ok && config.ik_first_success {
            break;
        }
    }
    let (config_q, seed, constraints_hold, position_error, _) =
        best.ok_or_else(|| OptimisationError::BadInput("no wrist seed for this placement".into()))?;
    Ok(IkOutcome {
        config: config_q,
        targets,
        seed,
        constraints_hold,
        position_error,
        attempts,
    })
}
