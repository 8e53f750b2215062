//! Where `infer` gets its finger placements: the CVAE, the dataset generator's own analytic
//! pruning chain run on the observed cloud, or both (`infer --proposer cvae|analytic|mixed`).
//!
//! - [`AnalyticProposer`]: `points` spread-out candidates are picked from the observed cloud
//!   by farthest-point sampling (seeded start, points within the table margin left out, a
//!   margin lowered to [`lowest_contact_height`] when too few triples pass), those
//!   on an unstable patch dropped ([`stable_candidates`], an edge or a rim) and those where a
//!   tip centred as IK aims it would touch an unstable patch instead ([`tip_fits`]) or, on a
//!   single view, where the certificate's view checks fail ([`Chain::observed_ok`]), then
//!   the triples of `gen_dataset` stages 1–3 ([`enumerate_triples`]: pair distance, friction
//!   cones, hand span; the pair distance relaxed on small objects, [`MIN_SURVIVORS`]) are
//!   enumerated when first asked for (under `mixed` on a mesh the CVAE often needs none of
//!   them; which pair distance stands is settled before, from the first few thousand
//!   triples), shuffled by the seed, and stage 4 ([`select_attempts`]: the wrench
//!   QP about the scene's centre-of-mass estimate) runs lazily, [`QP_CHUNK`] survivors at a
//!   time, only when the placements already selected run out. Each batch of `count` is the best
//!   `count` of the next `screen × count` by IK's reach score
//!   ([`crate::optimisation::reach`], forward kinematics only, as `gen_dataset --screen`), in
//!   their order. Once every survivor is used the candidates double (the same farthest-point
//!   sampling asked for twice as many, whose first ones are those already held, up to
//!   `max_points`) and the triples holding a new candidate join; on a small object, whose
//!   first triples give a few dozen placements, this keeps the chain going. When the cloud has
//!   no more to give, the placements the reach screen passed over follow, best first, and
//!   then the proposer returns empty batches.
//! - [`PlacementScreen`] and [`ScreenedProposer`]: the same chain as a test of placements
//!   made elsewhere. Each batch of `count` is drawn `factor × count` times from another
//!   proposer (the CVAE, under `mixed`); every draw is projected onto the surface and ranked,
//!   and the best `count` go on. Draws that pass every stage come first, in the analytic
//!   chain's tiers (closing at the certificate's friction, then thumb opposing), in draw
//!   order; on a whole object the rest follow by the certificate QP's J, lowest first, so a
//!   batch is never short when few pass; on a single view they are dropped.
//! - [`MixPolicy`]: how `mixed` adds analytic placements to the CVAE's batches when the
//!   CVAE's share of certified samples stays low.
//!
//! Built from points and normals only, the analytic proposer works for a `--cloud` object as
//! for a mesh.

use crate::dataset::candidates::{
    fitting_candidates, keep_candidates, stable_candidates, tip_fits, HandSpan, SurfacePoints,
};
use crate::dataset::triples::{
    assignment_survives, candidate_j, enumerate_new_triples, enumerate_triples,
    enumerate_triples_below, select_attempts, thumb_opposes, PruneConfig, QpStage, Survivor,
};
use crate::geometry::patch::{patch_normal_world, PatchConfig};
use crate::grasp::certify::{CertifyConfig, CertifyOptions};
use crate::grasp::Scene;
use crate::math::{Point3, Real, Vec3};
use crate::optimisation::{best_by, project_placement, reach_placement, RefineConfig};
use crate::pipeline::gen_dataset::config::DEFAULT_PATCH_SLACK;
use crate::pipeline::plan_grasps::PlacementProposer;
use crate::wrench::balance::{friction_floor, FrictionFloor};
use crate::wrench::dense::DenseWrenchQp;
use crate::wrench::margin::disturbance_margin;
use crate::wrench::Contact;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;
use std::time::Instant;

/// Which source proposed a placement.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ProposalSource {
    /// The CVAE decoder, z ~ N(0, I).
    Cvae,
    /// The analytic pruning chain ([`AnalyticProposer`]).
    Analytic,
}

impl ProposerChoice {
    /// The CVAE's draws per proposed placement ([`ScreenedProposer`]) when `infer
    /// --cvae-screen` is not given: [`DEFAULT_CVAE_SCREEN`] under `mixed`, 1 (the paper's
    /// sampling) under `cvae`; the analytic proposer has no CVAE.
    pub fn default_cvae_screen(self) -> usize {
        match self {
            ProposerChoice::Mixed => DEFAULT_CVAE_SCREEN,
            ProposerChoice::Cvae | ProposerChoice::Analytic => 1,
        }
    }

    /// The IK give-up distance of this choice ([`RefineConfig::ik_abandon_distance`]):
    /// [`SCREENED_IK_ABANDON_DISTANCE`] for the screened placements of `mixed` and
    /// `analytic`, never for `cvae`. On raw CVAE draws IK's fallback turns some placements out
    /// of reach into certified grasps elsewhere: on the lying cracker box the paper's pipeline
    /// needed 71 samples for 10 grasps with the give-up and 46 without.
    pub fn ik_abandon_distance(self) -> Real {
        match self {
            ProposerChoice::Mixed | ProposerChoice::Analytic => SCREENED_IK_ABANDON_DISTANCE,
            ProposerChoice::Cvae => 0.0,
        }
    }
}

/// `mixed`'s CVAE draws this many placements for each one it proposes.
pub const DEFAULT_CVAE_SCREEN: usize = 4;

/// IK gives up a screened placement whose best basin ends farther than this from its
/// targets ([`RefineConfig::ik_abandon_distance`]), metres. On 480 screened placements of the
/// six real scans (48 CVAE and 32 analytic each), the certified ones' best basin ended at
/// most 1.7 cm away; on 288 analytic placements (48 a scan) at most 1.79 cm (217 certified).
/// Between 2 and 2.5 cm the other basins and fallbacks ran for nothing: at 2.5 cm the lying
/// cracker box's `mixed` run took 0.86–0.88 s for 10 grasps, at 2 cm 0.68–0.70 s from the
/// same 19 samples.
pub const SCREENED_IK_ABANDON_DISTANCE: Real = 0.02;

impl ProposalSource {
    /// The name written to the report (`"cvae"`, `"analytic"`).
    pub fn name(self) -> &'static str {
        match self {
            ProposalSource::Cvae => "cvae",
            ProposalSource::Analytic => "analytic",
        }
    }
}

/// `infer --proposer`: which sources propose placements.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum ProposerChoice {
    /// The CVAE alone: the paper's pipeline and its ablations.
    Cvae,
    /// The dataset generator's pruning chain (distance, friction, span, wrench QP) on the
    /// observed cloud; needs no model.
    Analytic,
    /// The CVAE first; analytic placements join its batches while its share of certified
    /// samples stays low (see `MixPolicy`).
    #[default]
    Mixed,
}

/// When `mixed` adds analytic placements to a batch, and how many.
///
/// # Method
/// After `warmup_batches` batches from the primary alone, while fewer than `threshold` of the
/// primary's samples have certified, each batch is split between the sources in proportion to
/// their estimated certification rates, `r = (certified + 1)/(samples + 2)` (the posterior mean
/// under a uniform prior, so a source not yet tried counts as ½), with at least `min_share` of
/// the batch from the fallback.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MixPolicy {
    /// Batches drawn from the primary alone before its share is judged.
    pub warmup_batches: u64,
    /// Below this share of certified primary samples (so far), fallback placements join.
    pub threshold: Real,
    /// The least fraction of such a batch that comes from the fallback.
    pub min_share: Real,
}

impl Default for MixPolicy {
    /// 1 warm-up batch, threshold 0.5, at least half of each batch. The first CVAE batch
    /// already tells a poor case; each further batch spent on it lowers the run's certified
    /// share. With the shipped model the CVAE certifies 0.18–0.53 of its samples on the real
    /// scans and the analytic chain 0.25–0.85 (`cargo bench --bench infer`), so below one in
    /// two the analytic placements raise the run's share.
    fn default() -> Self {
        Self {
            warmup_batches: 1,
            threshold: 0.5,
            min_share: 0.5,
        }
    }
}

impl MixPolicy {
    /// How many of the `batch` placements of batch `batch_index` (0-based) come from the
    /// fallback, given each source's `(samples, certified)` so far (taken in order, so the
    /// answer does not depend on the thread count).
    pub fn fallback_count(
        &self,
        batch_index: u64,
        batch: usize,
        primary: (usize, usize),
        fallback: (usize, usize),
    ) -> usize {
        let (ps, pc) = primary;
        if batch_index < self.warmup_batches || pc as Real >= self.threshold * ps as Real {
            return 0;
        }
        let rate = |(s, c): (usize, usize)| (c as Real + 1.0) / (s as Real + 2.0);
        let (rp, rf) = (rate(primary), rate(fallback));
        let share = (rf / (rp + rf)).max(self.min_share).clamp(0.0, 1.0);
        ((share * batch as Real).round() as usize).min(batch)
    }
}

/// Survivors of stages 1–3 given to the wrench QP at a time (~20 ms on 2 cores).
pub const QP_CHUNK: usize = 1024;

/// Settings of [`AnalyticProposer`]: the dataset generator's defaults.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnalyticConfig {
    /// Candidates picked from the cloud (`gen_dataset --points`).
    pub points: usize,
    /// Once every triple is used, the farthest points asked of the cloud double, up to this
    /// many (no more than `points`: never).
    pub max_points: usize,
    /// Cloud points lower than this above the table are no candidates, metres (`gen_dataset`'s
    /// 15 mm). While fewer than [`MIN_SURVIVORS`] triples pass stages 1–3 the candidates are
    /// picked again down to [`lowest_contact_height`], and kept if more triples pass: on a
    /// plate 2 cm thick lying flat every grasp's contacts lie 13–16 mm up its sides.
    pub table_margin: Real,
    /// Joint samples of the hand-span estimate.
    pub span_samples: usize,
    /// Added to the sampled hand span, metres.
    pub span_slack: Real,
    /// Stages 1–4; its `mu` is raised to the certificate's friction when that is higher.
    pub prune: PruneConfig,
    /// Candidates whose contact patch, widened by this, has an unstable normal are dropped
    /// ([`stable_candidates`], as `gen_dataset`), metres.
    pub patch_slack: Real,
    /// Each batch of `count` placements is the best `count` of `screen × count` QP-passing
    /// triples by IK's reach score ([`crate::optimisation::reach`], as `gen_dataset
    /// --screen`); 1: no screening.
    pub screen: usize,
    /// [`AnalyticConfig::screen`] on a single camera view: there IK fails on most
    /// QP-passing triples, because the hand must stay out of the hidden space, so the screen
    /// scores more of them for each placement. On five views of the real scans 16 took
    /// 22–150 samples for 10 grasps where 4 took 73–260, in about the same wall time; 64 spent
    /// the 20 s budget scoring.
    pub view_screen: usize,
    /// The IK settings of the reach screen (`infer` passes its own).
    pub refine: RefineConfig,
}

impl Default for AnalyticConfig {
    fn default() -> Self {
        Self {
            points: 256,
            max_points: 1024,
            table_margin: 0.015,
            span_samples: 20_000,
            span_slack: 0.005,
            prune: PruneConfig::default(),
            patch_slack: DEFAULT_PATCH_SLACK,
            screen: 4,
            view_screen: 16,
            refine: RefineConfig::default(),
        }
    }
}

/// The tests of the analytic chain for one scene: the pad patch whose normal must be stable,
/// the hand span and stages 1–3, and the wrench QPs of stage 4.
#[derive(Clone, Debug)]
pub struct Chain {
    /// The certificate's patch widened by [`AnalyticConfig::patch_slack`].
    pub patch: PatchConfig,
    /// The certificate's patch itself: on a single view, the observed normals within its
    /// radius must turn at most its `max_variation` from a contact's normal.
    pub contact_patch: PatchConfig,
    /// How far IK centres a tip out along the normal ([`RefineConfig::tip_offset`]), metres:
    /// a contact passes only where a tip so centred touches a stable patch ([`tip_fits`]).
    pub tip_offset: Real,
    /// The certificate's smallest disturbance margin (per newton of normal force).
    pub min_margin: Real,
    /// The hand's span (stage 3).
    pub span: HandSpan,
    /// Stages 1–4; `mu` at least the certificate's friction.
    pub prune: PruneConfig,
    /// Stage 4's QP and the certificate's.
    pub qps: QpStage,
    /// The friction floor of the observed surface a tip can touch
    /// ([`reachable_friction_floor`]), when the chain was built on a cloud
    /// ([`AnalyticProposer::new`]); `None` makes no claim.
    pub friction_floor: Option<FrictionFloor>,
}

impl Chain {
    /// The chain of `gen_dataset` for `scene` with the certificate's friction and patch;
    /// the span estimate is seeded by `seed`.
    pub fn new(
        scene: &Scene,
        certificate: &CertifyOptions,
        config: &AnalyticConfig,
        seed: u64,
    ) -> Self {
        let cert = CertifyConfig::for_scene(scene).with_options(certificate);
        let span = HandSpan::estimate(
            scene.model,
            config.span_samples,
            config.span_slack,
            crate::seed::indexed_seed(seed, 1),
        );
        let prune = PruneConfig {
            mu: config.prune.mu.max(certificate.friction),
            ..config.prune
        };
        let qps = QpStage {
            prune: crate::wrench::WrenchConfig {
                mu: prune.mu,
                ..crate::wrench::WrenchConfig::dataset(scene.object_radius)
            },
            j_max: prune.j_max,
            certificate: cert.wrench,
            certificate_j: cert.wrench_tol.max_j,
        };
        Self {
            patch: PatchConfig {
                radius: cert.patch.radius + config.patch_slack,
                ..cert.patch
            },
            contact_patch: cert.patch,
            tip_offset: config.refine.tip_offset(scene),
            min_margin: cert.min_margin,
            span,
            prune,
            qps,
            friction_floor: None,
        }
    }

    /// The friction floor when it says that no contacts on the surface can balance at the
    /// certificate's friction with its smallest margin, so no placement can certify.
    pub fn excluding_floor(&self) -> Option<FrictionFloor> {
        self.friction_floor
            .filter(|f| f.excludes(self.qps.certificate.mu, self.min_margin))
    }

    /// False when [`Chain::excluding_floor`] rules every placement out.
    pub fn admits_balance(&self) -> bool {
        self.excluding_floor().is_none()
    }

    /// Whether a tip centred [`Chain::tip_offset`] out from `point` (world) touches a stable
    /// patch ([`tip_fits`] with the certificate's patch).
    pub fn tip_fits(&self, scene: &Scene, point: &Point3) -> bool {
        tip_fits(
            &scene.object.sdf,
            &scene.body_to_world,
            point,
            self.tip_offset,
            &self.contact_patch,
        )
    }

    /// Whether the certificate's disturbance margin ([`disturbance_margin`], at its friction)
    /// reaches [`Chain::min_margin`] on `placement` (world) projected onto the surface as
    /// `refine_one` projects it, with the certificate's patch normals there. The certificate
    /// tests the same at the final contacts, which IK puts within millimetres of these.
    pub fn margin_holds(&self, scene: &Scene, placement: &[Point3]) -> bool {
        let Ok(projected) = project_placement(scene, placement) else {
            return false;
        };
        let contacts: Option<Vec<Contact>> = projected
            .iter()
            .map(|s| {
                patch_normal_world(
                    &scene.object.sdf,
                    &scene.body_to_world,
                    &s.point,
                    self.contact_patch.radius,
                )
                .ok()
                .map(|n| Contact {
                    point: s.point,
                    normal: n.normal,
                })
            })
            .collect();
        contacts.is_some_and(|c| {
            disturbance_margin(&c, &scene.com_world, self.qps.certificate.mu)
                .is_ok_and(|m| m.margin >= self.min_margin)
        })
    }

    /// On a single view ([`crate::geometry::object::Object::observed`]), the certificate's
    /// five view checks at a contact (world frame,
    /// [`crate::geometry::cloud::shadow::ViewContact::holds`]); on a complete cloud
    /// ([`crate::geometry::object::Object::cloud_surface`]) its two checks against the cloud's
    /// points ([`crate::geometry::cloud::CloudSurface::data_support`]); always true for a
    /// mesh.
    pub fn observed_ok(&self, scene: &Scene, point: &Point3, normal: &Vec3) -> bool {
        let local = scene.body_to_world.inverse_transform_point(point);
        let n = scene.body_to_world.inverse_transform_vector(normal);
        if let Some(view) = &scene.object.observed {
            return view
                .measure(&local, &n, self.contact_patch.radius)
                .holds(view.tolerance, self.contact_patch.max_variation);
        }
        scene.object.cloud_surface().is_none_or(|fitted| {
            let seen = fitted.data_support(&local, &n, self.contact_patch.radius);
            seen.on_surface() && seen.agrees()
        })
    }
}

/// The analytic proposer relaxes its pair distance while fewer triples than this pass
/// stages 1–3.
pub const MIN_SURVIVORS: usize = 5000;

/// Each relaxation multiplies the pair distance by this.
const PAIR_DISTANCE_STEP: Real = 0.75;

/// Stages 1–3 over `cands`. While fewer than [`MIN_SURVIVORS`] triples pass, the pair
/// distance of stage 1 (`gen_dataset`'s 3 cm) is lowered by [`PAIR_DISTANCE_STEP`], down to
/// the smallest planner tip radius: on an object a few centimetres across, no three contacts
/// are 3 cm apart, yet grasps certify with contacts 1.4–2.8 cm apart (a 3.2 × 4.4 cm cone).
/// `chain.prune` keeps the distance used, for a [`PlacementScreen`] of the same scene.
/// The survivors at that distance when fewer than [`MIN_SURVIVORS`] pass, else
/// [`Survivors::Many`]: not enumerated, only known to be that many.
fn relaxed_triples(scene: &Scene, cands: &SurfacePoints, chain: &mut Chain) -> Survivors {
    let floor = scene.model.smallest_planner_tip_radius();
    loop {
        let Some(survivors) =
            enumerate_triples_below(cands, &chain.span, &chain.prune, MIN_SURVIVORS)
        else {
            return Survivors::Many;
        };
        let next = chain.prune.min_pair_distance * PAIR_DISTANCE_STEP;
        if next < floor || next.is_nan() {
            return Survivors::Few(survivors);
        }
        tracing::debug!(
            "{} triples past stages 1-3 at a pair distance of {:.1} mm; trying {:.1} mm",
            survivors.len(),
            1e3 * chain.prune.min_pair_distance,
            1e3 * next
        );
        chain.prune.min_pair_distance = next;
    }
}

/// The triples past stages 1–3 of [`relaxed_triples`].
enum Survivors {
    /// Fewer than [`MIN_SURVIVORS`], all of them in order.
    Few(Vec<Survivor>),
    /// At least [`MIN_SURVIVORS`], enumerated when first asked for.
    Many,
}

impl Survivors {
    /// How many triples passed, in an order that ranks `Many` above every `Few`.
    fn rank(&self) -> usize {
        match self {
            Survivors::Few(s) => s.len(),
            Survivors::Many => usize::MAX,
        }
    }
}

/// The lowest a candidate may lie above the table, metres: a planner tip touching a wall there
/// (centred on the wall's normal, which is level) clears the table by IK's clearance margin,
/// `r + m` for the largest planner tip radius r. Lower, the tip sphere is in the table.
pub fn lowest_contact_height(scene: &Scene, refine: &RefineConfig) -> Real {
    let model = scene.model;
    model
        .planner_fingers
        .iter()
        .map(|&t| model.fingertips[t].radius)
        .fold(0.0, Real::max)
        + refine.clearance_margin
}

/// The friction floor ([`friction_floor`]) of the observed points (world frame, outward
/// normals) that a planner tip could touch in a certified grasp. The certificate puts the tip
/// centre D out along the normal, D in its band [d_min, d_max], and the tip sphere (radius r,
/// the smallest planner tip's) at most `clearance_tol` into the table; so a point at height h
/// with normal n is kept only when h + D·n_z ≥ r − `clearance_tol` for some such D, less
/// [`REACH_SLACK`]·r for normals that differ a little from the sampled ones. The points dropped
/// (the face the object stands on, a rim or a lower front at the table) are out of every
/// tip's reach; what stays holds the reachable surface, and a floor above μ means no grasp.
/// `None` when no point is left or the floor cannot be computed.
pub fn reachable_friction_floor(
    scene: &Scene,
    points: &[Point3],
    normals: &[Vec3],
) -> Option<FrictionFloor> {
    let r = scene.model.smallest_planner_tip_radius();
    if !r.is_finite() {
        return None;
    }
    let cert = CertifyConfig::for_scene(scene);
    let table = scene.collider.config.table_height;
    let (d_lo, d_hi) = (cert.d_min - cert.band_tol, cert.d_max + cert.band_tol);
    let lowest_centre = r - cert.clearance_tol - REACH_SLACK * r;
    let reachable: Vec<Vec3> = points
        .iter()
        .zip(normals)
        .filter_map(|(p, n)| {
            let n = n.try_normalize(1e-12)?;
            let d = if n.z >= 0.0 { d_hi } else { d_lo };
            (p.z - table + d * n.z >= lowest_centre).then_some(n)
        })
        .collect();
    if reachable.is_empty() {
        return None;
    }
    friction_floor(&reachable).ok()
}

/// [`reachable_friction_floor`] keeps points whose tip centre would sit up to this fraction
/// of the tip radius too low.
pub const REACH_SLACK: Real = 0.1;

/// Placements from the pruning chain of `gen_dataset`, run on an observed cloud (module docs).
pub struct AnalyticProposer<'s, 'a> {
    scene: &'s Scene<'a>,
    chain: Chain,
    screen: usize,
    refine: RefineConfig,
    screened: usize,
    /// The observed cloud, for more candidates.
    cloud: SurfacePoints,
    /// Farthest points asked of the cloud for `candidates`, and at most.
    picked: usize,
    max_points: usize,
    table_margin: Real,
    seed: u64,
    candidates: SurfacePoints,
    /// Shuffled; empty until [`AnalyticProposer::enumerate`] when `pending`.
    survivors: Vec<Survivor>,
    /// Stages 1–3 are still to be enumerated over `candidates` at `chain.prune`.
    pending: bool,
    next_survivor: usize,
    queue: VecDeque<[u32; 3]>,
    /// Placements the reach screen passed over, with their keys ([`screen_key`]), in the
    /// order scored.
    reserve: Vec<((bool, Real), [u32; 3])>,
    /// Triples that passed the wrench QP since the candidates last doubled.
    qp_passed: usize,
    /// The run's end ([`PlacementProposer::set_deadline`]): no QP chunk or doubling starts
    /// after it.
    deadline: Option<Instant>,
}

impl<'s, 'a> AnalyticProposer<'s, 'a> {
    /// Picks the candidates from `points`/`normals` (world frame, outward unit normals, the
    /// observed cloud of `scene`), enumerates and shuffles the triples; deterministic in
    /// `seed`. `certificate` gives stage 4's certificate QP and the friction floor.
    pub fn new(
        scene: &'s Scene<'a>,
        points: &[Point3],
        normals: &[Vec3],
        certificate: &CertifyOptions,
        config: &AnalyticConfig,
        seed: u64,
    ) -> crate::Result<Self> {
        let n = points.len().min(normals.len());
        let cloud = SurfacePoints {
            points: points[..n].to_vec(),
            normals: normals[..n].to_vec(),
        };
        let mut fresh = Chain::new(scene, certificate, config, seed);
        fresh.friction_floor = reachable_friction_floor(scene, &cloud.points, &cloud.normals);
        let pick = |table_margin: Real| {
            let mut chain = fresh.clone();
            let candidates =
                stable_farthest(scene, &cloud, config.points, table_margin, seed, &chain);
            let survivors = relaxed_triples(scene, &candidates, &mut chain);
            (chain, candidates, survivors, table_margin)
        };
        let (mut chain, mut candidates, mut survivors, mut table_margin) =
            pick(config.table_margin);
        let floor = lowest_contact_height(scene, &config.refine);
        if let (Survivors::Few(few), true) = (&survivors, floor < table_margin) {
            let low = pick(floor);
            tracing::debug!(
                "{} triples past stages 1-3 with candidates {:.1} mm above the table, {} from {:.1} mm",
                few.len(),
                1e3 * table_margin,
                match &low.2 {
                    Survivors::Few(s) => s.len().to_string(),
                    Survivors::Many => format!("at least {MIN_SURVIVORS}"),
                },
                1e3 * floor
            );
            if low.2.rank() > few.len() {
                (chain, candidates, survivors, table_margin) = low;
            }
        }
        let (survivors, pending) = match survivors {
            Survivors::Few(s) => (s, false),
            Survivors::Many => (Vec::new(), true),
        };
        let mut proposer = Self {
            scene,
            chain,
            screen: if scene.object.observed.is_some() {
                config.view_screen
            } else {
                config.screen
            }
            .max(1),
            refine: config.refine,
            screened: 0,
            cloud,
            picked: config.points,
            max_points: config.max_points,
            table_margin,
            seed,
            candidates,
            survivors,
            pending,
            next_survivor: 0,
            queue: VecDeque::new(),
            reserve: Vec::new(),
            qp_passed: 0,
            deadline: None,
        };
        if !pending {
            proposer.shuffle_survivors();
        }
        Ok(proposer)
    }

    /// Enumerates stages 1–3 when they are still pending (a no-op after the first call): the
    /// survivors [`AnalyticProposer::new`] would have held, in the same shuffled order.
    pub fn enumerate(&mut self) {
        if std::mem::take(&mut self.pending) {
            self.survivors =
                enumerate_triples(&self.candidates, &self.chain.span, &self.chain.prune).0;
            self.shuffle_survivors();
        }
    }

    fn shuffle_survivors(&mut self) {
        self.survivors
            .shuffle(&mut ChaCha8Rng::seed_from_u64(crate::seed::indexed_seed(
                self.seed, 2,
            )));
    }

    /// Once every survivor is used: twice the farthest points of the cloud (up to
    /// [`AnalyticConfig::max_points`]), whose first ones are the candidates already held (farthest-point
    /// sampling from the same start is greedy, and the stability filter keeps order), and the
    /// survivors of stages 1–3 among the triples holding a new candidate, shuffled, at the
    /// pair distance already chosen. False when the cloud has no more points to give, or
    /// when no triple of the candidates held passed the wrench QP: finer samples of the same
    /// surface seldom do better (a box seen from one side), and their QPs would spend the
    /// budget.
    fn densify(&mut self) -> bool {
        let asked = (2 * self.picked).min(self.max_points);
        if asked <= self.picked || self.picked >= self.cloud.len() || self.qp_passed == 0 {
            return false;
        }
        self.qp_passed = 0;
        self.picked = asked;
        let denser = stable_farthest(
            self.scene,
            &self.cloud,
            asked,
            self.table_margin,
            self.seed,
            &self.chain,
        );
        let old = self.candidates.len();
        debug_assert!(denser.len() >= old && denser.points[..old] == self.candidates.points[..]);
        let (mut fresh, _) =
            enumerate_new_triples(&denser, &self.chain.span, &self.chain.prune, old);
        fresh.shuffle(&mut ChaCha8Rng::seed_from_u64(crate::seed::indexed_seed(
            crate::seed::indexed_seed(self.seed, 3),
            asked as u64,
        )));
        tracing::debug!(
            "analytic proposer: {} candidates, {} more triples past stages 1-3",
            denser.len(),
            fresh.len()
        );
        self.candidates = denser;
        self.survivors.extend(fresh);
        true
    }

    /// The chain's tests and settings, for a [`PlacementScreen`] of the same scene.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// The candidates picked from the cloud.
    pub fn candidates(&self) -> &SurfacePoints {
        &self.candidates
    }

    /// Triples that passed stages 1–3, not all of them QP-tested yet; `None` before
    /// [`AnalyticProposer::enumerate`] when there are at least [`MIN_SURVIVORS`].
    pub fn survivors(&self) -> Option<usize> {
        (!self.pending).then_some(self.survivors.len())
    }

    /// QP-passing placements scored by the reach screen so far (those proposed among them
    /// included).
    pub fn screened(&self) -> usize {
        self.screened
    }

    /// The candidates of triple `a`, world frame.
    fn placement(&self, a: &[u32; 3]) -> [Point3; 3] {
        a.map(|m| self.candidates.points[m as usize])
    }

    /// IK's reach score of placement `a` ([`Reach::score`]; infinite when it cannot be
    /// projected or solved).
    fn reach_score(&self, a: &[u32; 3]) -> Real {
        reach_placement(self.scene, &self.placement(a), &self.refine)
            .map_or(Real::INFINITY, |r| r.score())
    }
}

/// The analytic proposer's screen key of a placement: (margin falls short, reach score).
/// Measured on 320 screened placements of four real scans, those whose margin at the
/// projected contacts fell short of the certificate's certified 12 % (5 of 42), the others
/// 78 %.
fn screen_key(margin_holds: bool, score: Real) -> (bool, Real) {
    (!margin_holds, score)
}

/// Lower keys first: margins that hold, then the better reach score.
fn key_order(a: (bool, Real), b: (bool, Real)) -> std::cmp::Ordering {
    a.0.cmp(&b.0).then(a.1.total_cmp(&b.1))
}

impl PlacementProposer for AnalyticProposer<'_, '_> {
    /// The next `count` placements (the batch seed is not used: the order was fixed by the
    /// construction seed): of the next `screen × count` QP-passing triples, the `count` with
    /// the best key (those whose disturbance margin holds, by reach score, then the others),
    /// in their order; fewer, down to none, once every survivor is used.
    fn propose(&mut self, count: usize, _seed: u64) -> crate::Result<Vec<[Point3; 3]>> {
        if !self.chain.admits_balance() {
            return Ok(Vec::new());
        }
        self.enumerate();
        let want = count.saturating_mul(self.screen);
        let late = |deadline: Option<Instant>| deadline.is_some_and(|d| Instant::now() >= d);
        loop {
            while self.queue.len() < want
                && self.next_survivor < self.survivors.len()
                && !late(self.deadline)
            {
                let end = (self.next_survivor + QP_CHUNK).min(self.survivors.len());
                let (attempts, _) = select_attempts(
                    &self.survivors[self.next_survivor..end],
                    &self.candidates,
                    &self.scene.com_world,
                    &self.chain.qps,
                    None,
                )?;
                self.next_survivor = end;
                self.qp_passed += attempts.len();
                self.queue.extend(attempts);
            }
            if self.queue.len() >= want || late(self.deadline) || !self.densify() {
                break;
            }
        }
        let n = want.min(self.queue.len());
        let drawn: Vec<[u32; 3]> = self.queue.drain(..n).collect();
        let mut out = if self.screen > 1 && drawn.len() > count {
            // Keyed in parallel, ranked by (key, order): the same for any thread count.
            use rayon::prelude::*;
            let keys: Vec<(bool, Real)> = drawn
                .par_iter()
                .map(|a| {
                    let placement = self.placement(a);
                    screen_key(
                        self.chain.margin_holds(self.scene, &placement),
                        self.reach_score(a),
                    )
                })
                .collect();
            self.screened += drawn.len();
            let order = best_by(&keys, count, |a, b| key_order(*a, *b));
            let mut passed_over = vec![true; drawn.len()];
            for &k in &order {
                passed_over[k] = false;
            }
            self.reserve.extend(
                (0..drawn.len())
                    .filter(|&k| passed_over[k] && keys[k].1.is_finite())
                    .map(|k| (keys[k], drawn[k])),
            );
            order.into_iter().map(|k| drawn[k]).collect()
        } else {
            drawn
        };
        if out.len() < count && !self.reserve.is_empty() {
            // Every triple is used: the screen's passed-over placements, best key first
            // (a stable sort, so ties keep the order scored).
            self.reserve.sort_by(|a, b| key_order(a.0, b.0));
            let take = (count - out.len()).min(self.reserve.len());
            out.extend(self.reserve.drain(..take).map(|(_, a)| a));
        }
        Ok(out
            .into_iter()
            .map(|a| a.map(|m| self.candidates.points[m as usize]))
            .collect())
    }

    fn set_deadline(&mut self, deadline: Instant) {
        self.deadline = Some(deadline);
    }
}

/// Where a placement made elsewhere stands in the analytic chain (`PlacementScreen::rank`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScreenRank {
    /// 0–3 when every stage passes: 2·(not closing at the certificate's friction) + (thumb
    /// not opposing), as [`select_attempts`] orders its tiers; 4 when a stage fails.
    pub tier: u8,
    /// The certificate QP's J at the projected contacts (Eq. 5), N²; infinite when the
    /// placement cannot be projected or the QP fails.
    pub j: Real,
}

impl ScreenRank {
    /// Whether every stage passed.
    pub fn passed(&self) -> bool {
        self.tier < 4
    }
}

/// The analytic chain as a test of placements proposed elsewhere (module docs).
pub struct PlacementScreen<'s, 'a> {
    scene: &'s Scene<'a>,
    chain: Chain,
}

impl<'s, 'a> PlacementScreen<'s, 'a> {
    /// The screen of `scene` with `chain`'s tests ([`Chain::new`]).
    pub fn new(scene: &'s Scene<'a>, chain: Chain) -> Self {
        Self { scene, chain }
    }

    /// [`Chain::margin_holds`] for this screen's scene.
    pub fn margin_holds(&self, placement: &[Point3; 3]) -> bool {
        self.chain.margin_holds(self.scene, placement)
    }

    /// The stage-4 QPs (loose, certificate), one pair per thread.
    fn qps(&self) -> crate::Result<(DenseWrenchQp, DenseWrenchQp)> {
        Ok((
            DenseWrenchQp::new(3, self.chain.qps.prune)?,
            DenseWrenchQp::new(3, self.chain.qps.certificate)?,
        ))
    }

    /// `placement` (world frame, thumb, index, middle) projected onto the surface and tested
    /// as `gen_dataset` tests a candidate triple: every pad's patch normal stable, every tip
    /// fitting ([`Chain::tip_fits`]; on a single
    /// view also every contact observed, [`Chain::observed_ok`]), pair
    /// distance, friction cones and span for this assignment (stages 1–3), and the wrench QP
    /// at the patch normals (stage 4).
    fn rank(
        &self,
        (loose, tight): &mut (DenseWrenchQp, DenseWrenchQp),
        placement: &[Point3; 3],
    ) -> ScreenRank {
        let failed = ScreenRank {
            tier: 4,
            j: Real::INFINITY,
        };
        let Ok(projected) = project_placement(self.scene, placement) else {
            return failed;
        };
        let surface = SurfacePoints {
            points: projected.iter().map(|s| s.point).collect(),
            normals: projected.iter().map(|s| s.normal).collect(),
        };
        let (stable, dropped) = stable_candidates(
            &surface,
            &self.scene.object.sdf,
            &self.scene.body_to_world,
            &self.chain.patch,
            0.0,
        );
        // The patch normals where they are defined: the normals the certificate's QP uses.
        let cands = if dropped == 0 { stable } else { surface };
        let com = self.scene.com_world;
        let j = candidate_j(tight, &cands, [0, 1, 2], &com);
        let seen = (0..3).all(|k| {
            self.chain
                .observed_ok(self.scene, &cands.points[k], &cands.normals[k])
        });
        // The tip's fit last, the dearest test (three patch normals); from the placement
        // itself, as `refine_one` projects it and IK aims the tip.
        let passed = dropped == 0
            && seen
            && assignment_survives(&cands, &self.chain.span, &self.chain.prune, [0, 1, 2])
            && candidate_j(loose, &cands, [0, 1, 2], &com) <= self.chain.qps.j_max
            && placement.iter().all(|p| self.chain.tip_fits(self.scene, p));
        if !passed {
            return ScreenRank { tier: 4, j };
        }
        let closing = j <= self.chain.qps.certificate_j;
        let normals = [cands.normals[0], cands.normals[1], cands.normals[2]];
        ScreenRank {
            tier: 2 * u8::from(!closing) + u8::from(!thumb_opposes(&normals)),
            j,
        }
    }

    /// The rank of every placement, computed in parallel (the same for any thread count).
    pub fn ranks(&self, placements: &[[Point3; 3]]) -> crate::Result<Vec<ScreenRank>> {
        use rayon::prelude::*;
        self.qps()?;
        Ok(placements
            .par_iter()
            .map_init(
                || self.qps().expect("validated above"),
                |qps, p| self.rank(qps, p),
            )
            .collect())
    }
}

/// The indices of the best `count` of `ranks`, best first: the passing ones by (tier, index),
/// then the others by (J, index).
pub fn screen_order(ranks: &[ScreenRank], count: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..ranks.len()).collect();
    let key = |k: usize| {
        let r = ranks[k];
        let j = if r.passed() { 0.0 } else { r.j };
        (r.tier, j, k)
    };
    order.sort_by(|&a, &b| {
        let (ta, ja, ka) = key(a);
        let (tb, jb, kb) = key(b);
        ta.cmp(&tb).then(ja.total_cmp(&jb)).then(ka.cmp(&kb))
    });
    order.truncate(count);
    order
}

/// A proposer whose every batch is the best of `factor` times as many placements of
/// `inner`, by a [`PlacementScreen`] (module docs).
pub struct ScreenedProposer<'p, 's, 'a> {
    inner: &'p mut dyn PlacementProposer,
    screen: PlacementScreen<'s, 'a>,
    factor: usize,
    drawn: usize,
    passed: usize,
}

impl<'p, 's, 'a> ScreenedProposer<'p, 's, 'a> {
    /// Draws `factor` (at least 1) placements of `inner` for each one proposed.
    pub fn new(
        inner: &'p mut dyn PlacementProposer,
        screen: PlacementScreen<'s, 'a>,
        factor: usize,
    ) -> Self {
        Self {
            inner,
            screen,
            factor: factor.max(1),
            drawn: 0,
            passed: 0,
        }
    }

    /// Placements drawn from `inner` that passed every stage.
    pub fn passed(&self) -> usize {
        self.passed
    }
}

impl PlacementProposer for ScreenedProposer<'_, '_, '_> {
    /// `factor × count` placements of `inner` for batch seed `seed`, the best `count` by
    /// [`screen_order`], best first, except that a passing draw whose disturbance margin
    /// falls short ([`Chain::margin_holds`]) goes after every passing draw whose margin holds.
    /// On a single view only draws that pass every stage, so the batch may be short or empty.
    /// Margins are computed in screen order, `count` at a time in parallel, only until
    /// `count` draws hold: the same for any thread count.
    fn propose(&mut self, count: usize, seed: u64) -> crate::Result<Vec<[Point3; 3]>> {
        use rayon::prelude::*;
        // Nothing the model draws could certify: the batch is empty, so the run ends.
        if !self.screen.chain.admits_balance() {
            return Ok(Vec::new());
        }
        let raw = self
            .inner
            .propose(count.saturating_mul(self.factor), seed)?;
        self.drawn += raw.len();
        let ranks = self.screen.ranks(&raw)?;
        self.passed += ranks.iter().filter(|r| r.passed()).count();
        let order = screen_order(&ranks, raw.len());
        let passing = order.iter().take_while(|&&k| ranks[k].passed()).count();
        let (mut held, mut short) = (Vec::with_capacity(count), Vec::new());
        for chunk in order[..passing].chunks(count.max(1)) {
            if held.len() >= count {
                break;
            }
            let holds: Vec<bool> = chunk
                .par_iter()
                .map(|&k| self.screen.margin_holds(&raw[k]))
                .collect();
            for (&k, h) in chunk.iter().zip(holds) {
                if h {
                    held.push(k);
                } else {
                    short.push(k);
                }
            }
        }
        // On a single view a draw the chain rejects is not refined: there the CVAE certified
        // none of 3,137 samples (`cargo bench --bench infer -- view`), and a batch cut short
        // tells `mixed` that the model has run dry.
        let failing: &[usize] = match self.screen.scene.object.observed {
            Some(_) => &[],
            None => &order[passing..],
        };
        let rest = order[..passing]
            .iter()
            .skip(held.len() + short.len())
            .chain(failing);
        Ok(held
            .iter()
            .chain(&short)
            .chain(rest)
            .take(count)
            .map(|&k| raw[k])
            .collect())
    }

    fn drawn(&self) -> Option<usize> {
        Some(self.drawn)
    }

    fn set_deadline(&mut self, deadline: Instant) {
        self.inner.set_deadline(deadline);
    }
}

/// The analytic proposer's candidates: the [`farthest_points`] of `cloud` (start seeded by
/// `seed`) whose widened patch is stable ([`stable_candidates`]: as in gen_dataset, no
/// candidate where a pad would sit on an edge or a rim), where a tip centred as IK aims
/// it touches a stable patch ([`Chain::tip_fits`]: not a rim beside a recessed lid) and, on
/// a single view, where a contact with the patch normal passes the view checks
/// ([`Chain::observed_ok`]), in their order.
fn stable_farthest(
    scene: &Scene,
    cloud: &SurfacePoints,
    n: usize,
    table_margin: Real,
    seed: u64,
    chain: &Chain,
) -> SurfacePoints {
    let picked = farthest_points(
        &cloud.points,
        &cloud.normals,
        n,
        table_margin,
        crate::seed::indexed_seed(seed, 0),
    );
    let (sdf, pose) = (&scene.object.sdf, &scene.body_to_world);
    let (stable, _) = stable_candidates(&picked, sdf, pose, &chain.patch, 0.0);
    let fitting = fitting_candidates(&stable, sdf, pose, chain.tip_offset, &chain.contact_patch).0;
    if scene.object.observed.is_none() && scene.object.cloud_surface().is_none() {
        return fitting;
    }
    // On a single view, only where the certificate's view checks hold at the patch normal:
    // a point of the cloud itself can still sit where the observed normals spread or turn
    // from the shadow's (its outline), and there the certificate rejects the grasp after IK.
    // On a complete cloud likewise where the fitted surface rounds an edge off.
    keep_candidates(&fitting, |p, n| {
        chain.observed_ok(scene, p, n).then_some(*n)
    })
    .0
}

/// Up to `n` points of `points` at least `table_margin` above the table, picked by farthest
/// point sampling from a seeded start: each next point is the one farthest from those
/// picked, so the set covers the surface evenly.
pub fn farthest_points(
    points: &[Point3],
    normals: &[Vec3],
    n: usize,
    table_margin: Real,
    seed: u64,
) -> SurfacePoints {
    let pool: Vec<usize> = (0..points.len().min(normals.len()))
        .filter(|&i| points[i].z >= table_margin && points[i].coords.iter().all(|c| c.is_finite()))
        .collect();
    let mut picked = SurfacePoints {
        points: Vec::new(),
        normals: Vec::new(),
    };
    if pool.is_empty() || n == 0 {
        return picked;
    }
    let mut dist = vec![Real::INFINITY; pool.len()];
    let mut next = ChaCha8Rng::seed_from_u64(seed).random_range(0..pool.len());
    for _ in 0..n.min(pool.len()) {
        let p = points[pool[next]];
        picked.points.push(p);
        picked.normals.push(normals[pool[next]]);
        let mut best = (0, -1.0);
        for (k, d) in dist.iter_mut().enumerate() {
            *d = d.min((points[pool[k]] - p).norm_squared());
            if *d > best.1 {
                best = (k, *d);
            }
        }
        next = best.0;
    }
    picked
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fallback_joins_after_the_warmup_only_below_the_threshold() {
        let p = MixPolicy::default();
        assert_eq!(p.fallback_count(0, 16, (0, 0), (0, 0)), 0, "warm-up");
        assert_eq!(p.fallback_count(1, 16, (16, 8), (0, 0)), 0, "8/16 = 0.5");
        // 7/16 is below: rates 8/18 and 1/2, so 0.53 of the batch: 8 of 16.
        assert_eq!(p.fallback_count(1, 16, (16, 7), (0, 0)), 8);
        // 0/16: rates 1/18 and 1/2 (untried), so 0.9 of the batch: 14 of 16.
        assert_eq!(p.fallback_count(1, 16, (16, 0), (0, 0)), 14);
        // 2/16 primary (rate 1/6) against 10/16 fallback (11/18): 0.786 of 16 = 12.6.
        assert_eq!(p.fallback_count(2, 16, (16, 2), (16, 10)), 13);
        // A poor fallback still gets the least share.
        assert_eq!(p.fallback_count(2, 16, (16, 1), (16, 0)), 8);
        assert_eq!(p.fallback_count(5, 16, (80, 40), (0, 0)), 0);
    }

    #[test]
    fn farthest_points_spread_out_and_skip_the_table_band() {
        let pts: Vec<Point3> = (0..100)
            .map(|i| Point3::new(i as Real * 0.001, 0.0, 0.01 + i as Real * 0.001))
            .collect();
        let nrm = vec![Vec3::z(); 100];
        let s = farthest_points(&pts, &nrm, 3, 0.0155, 7);
        assert_eq!(s.len(), 3);
        assert!(s.points.iter().all(|p| p.z >= 0.0155));
        // The second point is the end farthest from the start, and the three spread over the
        // segment (9.3 cm of height): no two within a third of it.
        let zs: Vec<Real> = s.points.iter().map(|p| p.z).collect();
        assert!(
            (zs[1] - 0.016).abs() < 1e-9 || (zs[1] - 0.109).abs() < 1e-9,
            "{zs:?}"
        );
        for a in 0..3 {
            for b in a + 1..3 {
                assert!((zs[a] - zs[b]).abs() >= 0.093 / 3.0, "{zs:?}");
            }
        }
        assert_eq!(s, farthest_points(&pts, &nrm, 3, 0.0155, 7));
    }
}
