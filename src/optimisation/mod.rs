//! The upper level (§3.4): projection of a finger placement onto the surface, IK, and the
//! bilevel refinement of Eq. (6).
//!
//! # Pipeline
//! For a placement P = (p_thumb, p_index, p_middle) in the world:
//! 1. [`project::project_placement`]: P′ = the closest surface points (§3.4).
//! 2. [`ik::solve_ik`]: q′ with the tip centres Kᵢ(q′) near the targets tᵢ = p′ᵢ + n̂ᵢ·d̄
//!    (d̄ the band's middle, n̂ᵢ the outward normal at p′ᵢ), each tip centre's signed distance
//!    in [d_min, d_max], every clearance ≥ m and the joint limits (§3.2), over several wrist
//!    seeds.
//! 3. [`bilevel::solve_bilevel`]: Eq. (6) from q′: q* with J(q*) ≤ ε_target, the band, the
//!    clearances and the limits, J and ∇_q J from the lower-level QP of Eq. (5).
//!
//! J(q) and ∇_q J, the lower level's value and gradient at a configuration, come from
//! [`hand_j::hand_wrench`].
//!
//! Both steps are feasibility problems solved by a [`solver::FeasibilitySolver`] over the free
//! directions (wrist and non-held joints; held joints never move). Nothing here certifies:
//! [`crate::grasp::certify`] recomputes every constraint from the returned configuration.

pub mod bilevel;
pub(crate) mod constraints;
pub mod hand_j;
pub mod ik;
pub mod project;
pub mod solver;

pub use bilevel::{solve_bilevel, BilevelOutcome};
pub use constraints::Violations;
pub use ik::{
    best_by, best_by_score, reach, reach_from, reach_placement, solve_ik, wrist_seeds, IkOutcome,
    Reach,
};
pub use project::{project_placement, SurfacePoint};
pub use solver::{FeasibilitySolver, LevenbergMarquardt, ResidualProblem, Residuals, SolveStats};

use crate::geometry::cloud::shadow::VIEW_SURFACE_ERROR;
use crate::geometry::cloud::CLOUD_SURFACE_ERROR;
use crate::grasp::certify::CertifyOptions;
use crate::grasp::Scene;
use crate::hand::HandConfig;
use crate::math::{Point3, Real};
use crate::wrench::WrenchError;

/// Errors of the upper level: bad input is reported, never a panic.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum OptimisationError {
    /// The placement has the wrong number of points.
    #[error("a placement needs {expected} contact points, got {got}")]
    ContactCount {
        /// Planner fingers of the hand.
        expected: usize,
        /// Points given.
        got: usize,
    },
    /// A placement point (or its projection) is not finite.
    #[error("placement point {index} is not finite")]
    NonFinitePlacement {
        /// Index in contact order.
        index: usize,
    },
    /// A parameter or configuration is unusable.
    #[error("bad input: {0}")]
    BadInput(String),
    /// The lower-level QP failed.
    #[error(transparent)]
    Wrench(#[from] WrenchError),
}

/// Parameters of IK and the bilevel step. Lengths in metres, J in N².
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct RefineConfig {
    /// Lower end of the tip-centre signed-distance band, as a fraction of the tip radius.
    /// The solvers aim at [0.8 r, 0.9 r] (pressed 1.2–2.4 mm for r = 12 mm), inside the
    /// certificate's [0.6 r, 0.9 r]: in MuJoCo (DexGraspBench protocol) deeper presses eject
    /// round objects as the fingers close (README, "Certification").
    pub band_min_ratio: Real,
    /// Upper end of the band, as a fraction of the tip radius.
    pub band_max_ratio: Real,
    /// The solvers aim this far inside the band at either end, metres.
    pub band_inset: Real,
    /// Every clearance must reach this margin, metres.
    pub clearance_margin: Real,
    /// When set, a planner tip's pad may press into the object at most this much deeper than
    /// its tip sphere, metres (the object then feels the sphere's contact, not the pad's
    /// side). Default `None`: the certificate's pad floor (no deeper than the sphere's band)
    /// holds either way. With the approach of [`crate::grasp::approach`], paired runs (seed 0,
    /// six YCB scans and twelve shapes of our own) held 86 of 86 MuJoCo grasps without it
    /// (together with a 5 mm minimum opening) and 80 of 80 with 0.5 mm, and found grasps
    /// from 10–50 % fewer samples without it. (Before the approach it had helped: 36 of 37
    /// YCB grasps held with it, 36 of 39 without.)
    pub pad_press_slack: Option<Real>,
    /// A hinge counts as satisfied when its violation is at most this, metres.
    pub tolerance: Real,
    /// The bilevel step stops once J ≤ this (N²); certification uses its own ε.
    pub j_target: Real,
    /// IK succeeds once every tip centre is this close to its target in the tangent plane at
    /// p′ᵢ (the band bounds the normal part) and the constraints hold, metres.
    pub ik_position_tolerance: Real,
    /// IK gives a placement up when its best-scored basin ends with a tip farther than this
    /// from its target, metres (0, the default: never); see [`ik`]'s module docs and
    /// [`crate::pipeline::proposers::ProposerChoice::ik_abandon_distance`].
    pub ik_abandon_distance: Real,
    /// IK skips phase 2 from a seed whose phase-1 result agrees with an earlier seed's to this
    /// in every local coordinate (0: only exact repeats; larger is faster but coarser).
    pub ik_basin_tolerance: Real,
    /// Weight of the IK tip-position residuals, 1/m.
    pub ik_position_weight: Real,
    /// Weight of the bilevel step's tip anchor to the IK targets, 1/m (0: none).
    pub bilevel_anchor_weight: Real,
    /// Weight of √J, 1/N.
    pub j_weight: Real,
    /// Weight of the band hinges, 1/m.
    pub band_weight: Real,
    /// Weight of the clearance hinges, 1/m.
    pub clearance_weight: Real,
    /// Stop trying wrist seeds once one succeeds: its constraints hold and its tips are
    /// within `ik_position_tolerance` of their targets (or, with `ik_accept_held`, its
    /// constraints hold).
    pub ik_first_success: bool,
    /// IK's phase 2 accepts the first basin whose constraints hold, however far its tips end
    /// from their targets (within `ik_abandon_distance` when that is set), instead of trying
    /// the other best-scored basins for one within `ik_position_tolerance`. The bilevel step
    /// moves the contacts anyway (by 0.7 cm on average from the proposed placement). Never
    /// with `ik_targets_required`; `infer --contacts` turns it off for the placements it is
    /// given. Measured with `infer --proposer mixed --grasps 10`, seeds
    /// 1–5 on the six real scans: 442 samples for the 300 grasps against 423, and the lying
    /// cracker box's median refinement per grasp 16–24 ms against 30–46 ms.
    pub ik_accept_held: bool,
    /// IK is of use only when it reaches its targets (`gen_dataset` keeps an attempt only
    /// then): a seed's phase 2 stops once its tips are farther than `ik_position_tolerance`
    /// from their targets (a lower position weight only moves them farther), and the
    /// fallback from the raw seed, which trades the targets for feasibility, is skipped.
    pub ik_targets_required: bool,
    /// IK enforces the tip band (false: the nearest collision-free IK to the targets, the
    /// paper's "CVAE only" ablation; the bilevel step always enforces the band).
    pub ik_band: bool,
    /// The nonlinear least-squares solver.
    pub solver: LevenbergMarquardt,
    /// The certificate the refined grasps must pass; its μ is also the bilevel QP's.
    pub certificate: CertifyOptions,
}

impl Default for RefineConfig {
    fn default() -> Self {
        Self {
            band_min_ratio: 0.8,
            band_max_ratio: 0.9,
            band_inset: 2.5e-4,
            clearance_margin: 1e-3,
            pad_press_slack: None,
            tolerance: 2e-4,
            j_target: 1e-9,
            ik_position_tolerance: 2e-3,
            ik_abandon_distance: 0.0,
            ik_basin_tolerance: 0.0,
            ik_position_weight: 300.0,
            bilevel_anchor_weight: 5.0,
            j_weight: 1.0,
            band_weight: 1000.0,
            clearance_weight: 1000.0,
            ik_first_success: true,
            ik_accept_held: true,
            ik_targets_required: false,
            ik_band: true,
            solver: LevenbergMarquardt::default(),
            certificate: CertifyOptions::default(),
        }
    }
}

impl RefineConfig {
    /// [d_min, d_max] for the hand of `scene` (the smallest planner tip radius), both lowered
    /// by [`VIEW_SURFACE_ERROR`] for a single camera view
    /// ([`crate::geometry::object::Object::observed`]): its front may lie that far outside
    /// the true surface, so the tips press that much deeper into it; for a complete cloud,
    /// both moved in by [`CLOUD_SURFACE_ERROR`], its surface's error either side.
    pub fn band(&self, scene: &Scene) -> (Real, Real) {
        let r = scene.model.smallest_planner_tip_radius();
        let (lo, hi) = (self.band_min_ratio * r, self.band_max_ratio * r);
        if scene.object.observed.is_some() {
            (lo - VIEW_SURFACE_ERROR, hi - VIEW_SURFACE_ERROR)
        } else if scene.object.cloud_surface().is_some() {
            (lo + CLOUD_SURFACE_ERROR, hi - CLOUD_SURFACE_ERROR)
        } else {
            (lo, hi)
        }
    }

    /// The band the solvers aim for: [d_min + inset, d_max − inset].
    pub fn inset_band(&self, scene: &Scene) -> (Real, Real) {
        let (lo, hi) = self.band(scene);
        (lo + self.band_inset, hi - self.band_inset)
    }

    /// d̄ = (d_min + d_max)/2: how far out along the normal IK centres each tip
    /// ([`ik::targets`]).
    pub fn tip_offset(&self, scene: &Scene) -> Real {
        let (lo, hi) = self.band(scene);
        0.5 * (lo + hi)
    }

    /// Checks that every parameter is finite and sensible.
    pub fn validate(&self) -> Result<(), OptimisationError> {
        let nonneg = [
            ("band_inset", self.band_inset),
            ("clearance_margin", self.clearance_margin),
            ("pad_press_slack", self.pad_press_slack.unwrap_or(0.0)),
            ("tolerance", self.tolerance),
            ("j_target", self.j_target),
            ("ik_position_tolerance", self.ik_position_tolerance),
            ("ik_abandon_distance", self.ik_abandon_distance),
            ("ik_basin_tolerance", self.ik_basin_tolerance),
            ("bilevel_anchor_weight", self.bilevel_anchor_weight),
        ];
        let positive = [
            ("band_min_ratio", self.band_min_ratio),
            ("ik_position_weight", self.ik_position_weight),
            ("j_weight", self.j_weight),
            ("band_weight", self.band_weight),
            ("clearance_weight", self.clearance_weight),
        ];
        for (name, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return Err(OptimisationError::BadInput(format!("{name} = {v}")));
            }
        }
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(OptimisationError::BadInput(format!("{name} = {v}")));
            }
        }
        self.certificate
            .validate()
            .map_err(OptimisationError::BadInput)?;
        let gap = self.band_max_ratio - self.band_min_ratio;
        if !(gap.is_finite() && gap > 0.0) {
            return Err(OptimisationError::BadInput(
                "band_max_ratio must exceed band_min_ratio".into(),
            ));
        }
        Ok(())
    }
}

/// Projection, IK and the bilevel step for one placement.
#[derive(Clone, Debug)]
pub struct RefineOutcome {
    /// P′.
    pub projected: Vec<SurfacePoint>,
    /// Step 2.
    pub ik: IkOutcome,
    /// Step 3 (`None` when skipped).
    pub bilevel: Option<BilevelOutcome>,
}

impl RefineOutcome {
    /// The final configuration: q* when the bilevel step ran, else q′.
    pub fn config(&self) -> &HandConfig {
        self.bilevel.as_ref().map_or(&self.ik.config, |b| &b.config)
    }
}

/// Runs steps 1–3 for a placement given in the world frame (contact order); `bilevel: false`
/// stops after IK (the paper's "CVAE + kinematics" ablation).
pub fn refine(
    scene: &Scene,
    placement: &[Point3],
    config: &RefineConfig,
    bilevel: bool,
) -> Result<RefineOutcome, OptimisationError> {
    config.validate()?;
    let projected = project_placement(scene, placement)?;
    let ik = solve_ik(scene, &projected, config)?;
    let bilevel = if bilevel {
        Some(solve_bilevel(scene, &ik.config, &ik.targets, config)?)
    } else {
        None
    };
    Ok(RefineOutcome {
        projected,
        ik,
        bilevel,
    })
}
