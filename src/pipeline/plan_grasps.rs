//! `infer --model`: N diverse certified grasps from proposed finger placements (paper Fig. 2).
//!
//! A [`PlacementProposer`] (the CVAE decoder D(P | Ô, z) with z from its prior, or any other source)
//! draws placements in batches. Each placement is projected onto the surface, solved by IK,
//! refined by the bilevel step of Eq. (6) and certified from its final configuration alone; a
//! placement whose IK does not satisfy its constraints is rejected before the bilevel step
//! (the paper's reject-and-resample loop). Certified grasps whose placement lies within
//! [`PlanConfig::min_separation`] of an accepted one are kept aside as spares and only used when
//! the budget ends before N distinct grasps were found.
//!
//! For every accepted grasp the report gives its repeats, counted since the previous accepted
//! grasp: latent samples drawn, IK solves and bilevel solves (the paper's medians are 2 each),
//! and the refinement seconds those samples took.
//!
//! [`plan_sources`] draws from a primary proposer and an optional fallback
//! ([`crate::pipeline::proposers`]); every placement carries its source, and the report
//! counts samples and certified grasps per source.

use crate::geometry::camera::complete_cloud;
use crate::geometry::mesh::Mesh;
use crate::grasp::certify::{
    certify, Certificate, CertifyConfig, CertifyOptions, Check, CheckCounts,
};
use crate::grasp::diversity::{
    cluster_placements, hand_joint_entropy, placement_distance, DEFAULT_CLUSTER_DISTANCE,
};
use crate::grasp::json::{write_grasps_file, GraspRecord, GraspsFile};
use crate::grasp::Scene;
use crate::hand::HandConfig;
use crate::math::{least_aligned_axis, Point3, Real, Vec3};
use crate::model::Proposer;
use crate::optimisation::{project_placement, solve_bilevel, solve_ik, RefineConfig, Violations};
use crate::parallel::ordered_until;
use crate::pipeline::proposers::{MixPolicy, ProposalSource};
use crate::viz::foxglove::write_scene;
use crate::viz::render::{render_grasp_png, RenderOptions};
use crate::viz::scene::GraspFrame;
use std::ops::ControlFlow;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// A source of finger placements (world frame, order thumb, index, middle).
pub trait PlacementProposer {
    /// `count` placements for batch seed `seed`; the same seed gives the same placements.
    fn propose(&mut self, count: usize, seed: u64) -> crate::Result<Vec<[Point3; 3]>>;

    /// Placements drawn so far when the proposer keeps only some of what it draws (a
    /// [`crate::pipeline::proposers::ScreenedProposer`]); `None` when it proposes all it draws.
    fn drawn(&self) -> Option<usize> {
        None
    }

    /// When the run's budget ends: [`plan_sources`] tells each proposer once, before its first
    /// batch. A proposer whose batch can take long returns what it has by then.
    fn set_deadline(&mut self, _deadline: Instant) {}
}

/// The CVAE as a [`PlacementProposer`]: z from the model's prior decoded for one observed cloud.
pub struct CvaeProposer<'a> {
    /// The trained model.
    pub model: &'a Proposer,
    /// The observed cloud, world frame.
    pub points: Vec<Point3>,
    /// Its outward unit normals.
    pub normals: Vec<Vec3>,
}

impl PlacementProposer for CvaeProposer<'_> {
    fn propose(&mut self, count: usize, seed: u64) -> crate::Result<Vec<[Point3; 3]>> {
        Ok(self
            .model
            .sample(&self.points, &self.normals, count, seed)?)
    }
}

/// A proposer and the source it is reported as.
pub struct TaggedProposer<'a> {
    /// What the report calls it.
    pub source: ProposalSource,
    /// The proposer.
    pub proposer: &'a mut dyn PlacementProposer,
}

/// The sources of a run ([`plan_sources`]): a primary proposer and, optionally, a fallback
/// whose placements join each batch as `policy` says.
pub struct Proposers<'a> {
    /// Proposes every placement the fallback does not.
    pub primary: TaggedProposer<'a>,
    /// The fallback and when it joins.
    pub fallback: Option<(TaggedProposer<'a>, MixPolicy)>,
}

impl<'a> Proposers<'a> {
    /// `infer --proposer mixed`: the CVAE leads and the analytic chain joins by
    /// [`MixPolicy::default`]; on a single camera view
    /// ([`crate::geometry::object::Object::observed`]) the analytic chain leads and the CVAE
    /// proposes only when the chain runs dry (a policy threshold of 0). On views the CVAE
    /// certified 1 of 1,974 samples over twelve views of three real scans, the analytic chain
    /// 0 to 0.32 of its own: any share given to the CVAE there is spent for nothing.
    pub fn mixed(
        scene: &Scene,
        cvae: &'a mut dyn PlacementProposer,
        analytic: &'a mut dyn PlacementProposer,
    ) -> Self {
        let cvae = TaggedProposer {
            source: ProposalSource::Cvae,
            proposer: cvae,
        };
        let analytic = TaggedProposer {
            source: ProposalSource::Analytic,
            proposer: analytic,
        };
        let (primary, fallback, policy) = if scene.object.observed.is_some() {
            let when_dry = MixPolicy {
                threshold: 0.0,
                ..MixPolicy::default()
            };
            (analytic, cvae, when_dry)
        } else {
            (cvae, analytic, MixPolicy::default())
        };
        Self {
            primary,
            fallback: Some((fallback, policy)),
        }
    }
}

pub use crate::geometry::camera::TABLE_MARGIN;

/// The cloud the network observes, world frame: for a mesh its complete cloud of `n` points
/// ([`complete_cloud`], the dataset's own), for an object given as a cloud its own points
/// with those within [`TABLE_MARGIN`] of the table left out, for a single view
/// ([`crate::geometry::object::Object::observed`]) the observed points alone (not samples of
/// its shadow volume) likewise. Normals are the surface's outward normals.
pub fn observed_cloud(
    scene: &Scene,
    n: usize,
    seed: u64,
) -> crate::Result<(Vec<Point3>, Vec<Vec3>)> {
    let object = scene.object;
    if let Some(view) = &object.observed {
        return Ok(view
            .points
            .iter()
            .zip(&view.normals)
            .map(|(p, n)| (scene.body_to_world * p, scene.body_to_world.rotation * n))
            .filter(|(p, _)| p.z >= TABLE_MARGIN)
            .unzip());
    }
    if !object.mesh.faces.is_empty() {
        return Ok(complete_cloud(object, &scene.body_to_world, n, seed)?);
    }
    Ok(object
        .mesh
        .vertices
        .iter()
        .map(|p| {
            let q = object.sdf.query(p);
            (
                scene.body_to_world * p,
                scene.body_to_world.rotation * q.normal,
            )
        })
        .filter(|(p, _)| p.z >= TABLE_MARGIN)
        .unzip())
}

/// How many grasps to find, with what effort.
#[derive(Clone, Debug)]
pub struct PlanConfig {
    /// N: certified grasps wanted.
    pub grasps: usize,
    /// Placements drawn per proposer call.
    pub batch: usize,
    /// Stop after this many seconds even with fewer than N grasps.
    pub budget_seconds: Real,
    /// Stop after this many placements even with fewer than N grasps.
    pub max_samples: usize,
    /// Seed of the whole run; batch `b` uses a seed derived from it and `b`.
    pub seed: u64,
    /// Run the bilevel step (false: the paper's "CVAE + kinematics" ablation).
    pub bilevel: bool,
    /// Two grasps are distinct when their contact placements differ by more than this, metres
    /// ([`placement_distance`]: the root of the summed squared distances, finger by finger).
    pub min_separation: Real,
    /// Stop once this many certified grasps in a row were within `min_separation` of an
    /// accepted one, and fill up with them: the proposers then keep finding the same few
    /// grasps (a small object admits few distinct ones). 0: never.
    pub max_duplicate_run: usize,
    /// Optimiser settings.
    pub refine: RefineConfig,
}

impl Default for PlanConfig {
    fn default() -> Self {
        Self {
            grasps: 10,
            batch: 16,
            budget_seconds: 60.0,
            max_samples: 2000,
            seed: 0,
            bilevel: true,
            min_separation: 0.01,
            max_duplicate_run: 64,
            refine: RefineConfig::default(),
        }
    }
}

/// One accepted grasp.
#[derive(Clone, Debug)]
pub struct PlannedGrasp {
    /// The grasp as written to `grasps.json` (certified).
    pub record: GraspRecord,
    /// Its configuration q*.
    pub config: HandConfig,
    /// Latent samples drawn since the previous accepted grasp, this one included.
    pub z_samples: usize,
    /// IK solves since the previous accepted grasp.
    pub ik_solves: usize,
    /// Bilevel solves since the previous accepted grasp.
    pub bilevel_solves: usize,
    /// Refinement time of the samples taken since the previous accepted grasp, this one's
    /// included, seconds: each sample's own time on the thread that refined it, so that grasps
    /// taken from one parallel batch do not read as free.
    pub seconds: Real,
    /// Used only to fill up: within `min_separation` of an earlier grasp.
    pub spare: bool,
    /// The proposed placement it was refined from (world frame, thumb, index, middle).
    pub placement: Vec<Point3>,
    /// Which proposer proposed it.
    pub source: ProposalSource,
}

/// Samples taken and certified grasps found from one source.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SourceCounts {
    /// The source.
    pub source: ProposalSource,
    /// Its placements taken (refined or rejected).
    pub samples: usize,
    /// Of those, certified (duplicates included).
    pub certified: usize,
    /// Placements it drew, those its screen passed over and those of its last batch not
    /// taken included; `samples` for a proposer without a screen.
    pub drawn: usize,
}

/// Why a placement was rejected, counted over the run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Rejections {
    /// Projection or IK returned an error (e.g. a non-finite proposal).
    pub errors: usize,
    /// IK ended with a violated band, clearance or limit.
    pub ik: usize,
    /// Certification failed after the last step.
    pub certify: usize,
    /// Certified, but too close to an accepted grasp.
    pub duplicate: usize,
    /// The constraints the rejected samples failed, by [`Check`]: certification failures on
    /// every check, IK failures on the groups IK enforces (`IK_CHECKS`).
    pub by_check: CheckCounts,
}

/// The outcome of a run.
#[derive(Clone, Debug)]
pub struct PlanReport {
    /// Accepted grasps, in the order found (distinct first, then spares used to fill up).
    pub grasps: Vec<PlannedGrasp>,
    /// Placements drawn in all.
    pub z_samples: usize,
    /// Certified grasps found in all (duplicates included).
    pub certified: usize,
    /// Rejection counts.
    pub rejections: Rejections,
    /// The certificate's friction, grip force and margin.
    pub certificate: CertifyOptions,
    /// Wall time of the run, seconds.
    pub seconds: Real,
    /// True when the time or sample budget, or the proposers running out, ended the run
    /// before N grasps.
    pub budget_exhausted: bool,
    /// True when [`PlanConfig::max_duplicate_run`] certified grasps in a row were near
    /// duplicates and ended the run.
    pub saturated: bool,
    /// Samples and certified grasps per source (primary first); they add up to `z_samples`
    /// and `certified`.
    pub sources: Vec<SourceCounts>,
}

impl PlanReport {
    /// The run as `dexgrasp.infer-report/1` JSON: `grasps`, `samples`, `certified`, `seconds`
    /// (wall), `budget_exhausted` and `saturated` (fewer than N distinct grasps, and why),
    /// `rejections` (by kind, by failed constraint in `by_check` and, in `by_check_evaluated`,
    /// on how many rejected samples each was evaluated: IK failures only on `IK_CHECKS`),
    /// `sources` (per proposer:
    /// `samples`, `certified`, and `drawn`: placements drawn, a screen's rejects included) and per grasp its `source`, `seconds` (refinement time of the
    /// samples since the previous accepted grasp, [`PlannedGrasp::seconds`]), `samples` (drawn since then) and `proposal_distance_cm`: the mean
    /// over the fingers of the distance from the proposed position to the final contact.
    pub fn to_json(&self) -> serde_json::Value {
        let r = &self.rejections;
        let by_check: serde_json::Map<String, serde_json::Value> = Check::ALL
            .iter()
            .map(|c| (c.name().to_string(), r.by_check.get(*c).into()))
            .collect();
        let evaluated: serde_json::Map<String, serde_json::Value> = Check::ALL
            .iter()
            .map(|c| (c.name().to_string(), r.by_check.evaluated(*c).into()))
            .collect();
        let per_grasp: Vec<serde_json::Value> = self
            .grasps
            .iter()
            .map(|g| {
                let contacts = contact_points(&g.record);
                let d = g
                    .placement
                    .iter()
                    .zip(&contacts)
                    .map(|(p, c)| (p - c).norm())
                    .sum::<Real>()
                    / contacts.len().max(1) as Real;
                serde_json::json!({
                    "source": g.source.name(),
                    "seconds": g.seconds,
                    "samples": g.z_samples,
                    "spare": g.spare,
                    "proposal_distance_cm": 100.0 * d,
                })
            })
            .collect();
        let sources: serde_json::Map<String, serde_json::Value> = self
            .sources
            .iter()
            .map(|c| {
                (
                    c.source.name().to_string(),
                    serde_json::json!({
                        "samples": c.samples,
                        "certified": c.certified,
                        "drawn": c.drawn,
                    }),
                )
            })
            .collect();
        serde_json::json!({
            "schema": "dexgrasp.infer-report/1",
            "grasps": self.grasps.len(),
            "samples": self.z_samples,
            "certified": self.certified,
            "seconds": self.seconds,
            "budget_exhausted": self.budget_exhausted,
            "saturated": self.saturated,
            "rejections": {
                "errors": r.errors,
                "ik": r.ik,
                "certify": r.certify,
                "duplicate": r.duplicate,
                "by_check": by_check,
                "by_check_evaluated": evaluated,
            },
            "sources": sources,
            "per_grasp": per_grasp,
        })
    }
}

/// The contact points of a grasp record, in contact order.
fn contact_points(record: &GraspRecord) -> Vec<Point3> {
    record
        .contacts
        .iter()
        .map(|c| Point3::new(c.point[0], c.point[1], c.point[2]))
        .collect()
}

/// The certificate's checks that IK's own constraint groups read ([`Violations`]): a sample
/// IK rejects is counted on these alone. Certifying its configuration to read the others cost
/// 6.0 ms a sample on the lying cracker box, against 9.5 ms for its IK.
const IK_CHECKS: [Check; 4] = [
    Check::Band,
    Check::ObjectClearance,
    Check::TableClearance,
    Check::SelfCollision,
];

/// Whether IK's groups `v` fail `check` (one of [`IK_CHECKS`]).
fn ik_fails(v: &Violations, check: Check) -> bool {
    match check {
        Check::Band => v.band,
        Check::ObjectClearance => v.object,
        Check::TableClearance => v.table,
        Check::SelfCollision => v.hand,
        _ => false,
    }
}

/// What refining one placement gave ([`refine_one`]).
enum Refined {
    /// Projection or IK returned an error.
    Error,
    /// IK ended with a constraint violated or its tips out of reach; which of its constraint
    /// groups fail at its configuration.
    IkFailed(Violations),
    /// The bilevel step (or, after it, the certificate's set-up) returned an error.
    BilevelError,
    /// The final configuration and its certificate (certified or not), and the seconds spent.
    Finished {
        q: HandConfig,
        cert: Box<Certificate>,
        seconds: Real,
    },
}

/// Projects `placement`, solves IK, refines by the bilevel step (with `config.bilevel`) and
/// certifies the result: one sample of [`plan`], independent of every other.
fn refine_one(
    scene: &Scene,
    placement: &[Point3],
    config: &PlanConfig,
    cert_cfg: &CertifyConfig,
) -> Refined {
    let start = Instant::now();
    let Ok(ik) = project_placement(scene, placement)
        .and_then(|projected| solve_ik(scene, &projected, &config.refine))
    else {
        return Refined::Error;
    };
    if !ik.constraints_hold() || ik.abandoned {
        return Refined::IkFailed(ik.violations);
    }
    let q = if config.bilevel {
        match solve_bilevel(scene, &ik.config, &ik.targets, &config.refine) {
            Ok(b) => b.config,
            Err(_) => return Refined::BilevelError,
        }
    } else {
        ik.config
    };
    // One configuration that cannot be certified rejects that sample, not the run; it is
    // counted as an error past the bilevel step, as one thread counted it.
    match certify(scene, &q, cert_cfg) {
        Ok(cert) => Refined::Finished {
            q,
            cert: Box::new(cert),
            seconds: start.elapsed().as_secs_f64(),
        },
        Err(_) if config.bilevel => Refined::BilevelError,
        Err(_) => Refined::Error,
    }
}

/// Draws, refines and certifies placements until `config.grasps` distinct certified grasps or
/// the budget. `progress` gets (accepted, samples drawn) after every placement. The proposer
/// is reported as [`ProposalSource::Cvae`]; [`plan_sources`] takes other or several sources.
///
/// # Example
///
/// Two grasps on the built-in soup can in its most probable rest pose, proposed by the
/// shipped CVAE:
///
/// ```
/// use dexgrasp::geometry::object::Object;
/// use dexgrasp::geometry::rest_pose::{stable_rest_poses, RestPoseConfig};
/// use dexgrasp::grasp::Scene;
/// use dexgrasp::hand::HandModel;
/// use dexgrasp::model::Proposer;
/// use dexgrasp::pipeline::infer::default_model_dir;
/// use dexgrasp::pipeline::plan_grasps::{observed_cloud, plan, CvaeProposer, PlanConfig};
///
/// let hand = HandModel::allegro_right();
/// let can = Object::from_catalogue("005_tomato_soup_can", None)?;
/// let rest = &stable_rest_poses(&can.mesh, &can.com, &RestPoseConfig::default())?[0];
/// let scene = Scene::new(&hand, &can, rest.body_to_world);
/// let model = Proposer::load(&default_model_dir())?;
/// let (points, normals) = observed_cloud(&scene, model.config().observed_points, 0)?;
/// let mut proposer = CvaeProposer { model: &model, points, normals };
/// let config = PlanConfig { grasps: 2, ..PlanConfig::default() };
/// let report = plan(&scene, &mut proposer, &config, |_, _| {})?;
/// assert_eq!(report.grasps.len(), 2);
/// assert!(report.grasps.iter().all(|g| g.record.certified && !g.spare));
/// assert!(report.z_samples >= 2 && !report.budget_exhausted);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn plan(
    scene: &Scene,
    proposer: &mut dyn PlacementProposer,
    config: &PlanConfig,
    progress: impl FnMut(usize, usize),
) -> crate::Result<PlanReport> {
    let proposers = Proposers {
        primary: TaggedProposer {
            source: ProposalSource::Cvae,
            proposer,
        },
        fallback: None,
    };
    plan_sources(scene, proposers, config, progress)
}

/// [`plan`] with several sources: each batch takes [`MixPolicy::fallback_count`] placements
/// from the fallback (judged on the primary's outcomes so far, in order) and the rest from
/// the primary, primary first; when the primary returns fewer than asked, the fallback is
/// asked for the rest. A fallback that returns fewer than asked is not asked again; the run
/// ends (as out of budget) when a batch comes back empty.
pub fn plan_sources(
    scene: &Scene,
    mut proposers: Proposers,
    config: &PlanConfig,
    mut progress: impl FnMut(usize, usize),
) -> crate::Result<PlanReport> {
    config.refine.validate()?;
    let mut sources = vec![SourceCounts {
        source: proposers.primary.source,
        samples: 0,
        certified: 0,
        drawn: 0,
    }];
    if let Some((f, _)) = &proposers.fallback {
        sources.push(SourceCounts {
            source: f.source,
            samples: 0,
            certified: 0,
            drawn: 0,
        });
    }
    let mut fallback_done = false;
    let cert_cfg = CertifyConfig::for_scene(scene).with_options(&config.refine.certificate);
    let start = Instant::now();
    // The budget's end, once: none for a budget no clock reaches (∞, NaN, past `Instant`'s range).
    let deadline = if config.budget_seconds <= 0.0 {
        Some(start)
    } else {
        Duration::try_from_secs_f64(config.budget_seconds)
            .ok()
            .and_then(|d| start.checked_add(d))
    };
    if let Some(deadline) = deadline {
        proposers.primary.proposer.set_deadline(deadline);
        if let Some((f, _)) = proposers.fallback.as_mut() {
            f.proposer.set_deadline(deadline);
        }
    }
    let mut grasps: Vec<PlannedGrasp> = Vec::new();
    let mut spares: Vec<PlannedGrasp> = Vec::new();
    let mut rejections = Rejections::default();
    let (mut z_samples, mut certified) = (0usize, 0usize);
    // Repeats since the last accepted grasp.
    let (mut z_run, mut ik_run, mut bl_run) = (0usize, 0usize, 0usize);
    let mut effort_run: Real = 0.0;
    let mut batch_index = 0u64;
    let (mut duplicate_run, mut saturated) = (0usize, false);
    let out_of_budget =
        |z: usize| z >= config.max_samples || deadline.is_some_and(|d| Instant::now() >= d);
    while grasps.len() < config.grasps && !out_of_budget(z_samples) {
        let seed = crate::seed::indexed_seed(config.seed, batch_index);
        let n = config.batch.max(1);
        let mut extra = Vec::new();
        if let Some((f, policy)) = proposers.fallback.as_mut() {
            let tally = |s: &SourceCounts| (s.samples, s.certified);
            let k = policy.fallback_count(batch_index, n, tally(&sources[0]), tally(&sources[1]));
            extra = from_fallback(f, k, crate::seed::indexed_seed(seed, 1), &mut fallback_done)?;
        }
        batch_index += 1;
        let mut batch: Vec<([Point3; 3], usize)> = Vec::with_capacity(n);
        if n > extra.len() {
            let want = n - extra.len();
            let main = proposers.primary.proposer.propose(want, seed)?;
            let short = want.saturating_sub(main.len());
            batch.extend(main.into_iter().map(|p| (p, 0)));
            // A primary that runs dry: the fallback covers the rest of the batch.
            if let Some((f, _)) = proposers.fallback.as_mut() {
                let seed = crate::seed::indexed_seed(seed, 2);
                extra.extend(from_fallback(f, short, seed, &mut fallback_done)?);
            }
        }
        batch.extend(extra.into_iter().map(|p| (p, 1)));
        if batch.is_empty() {
            break;
        }
        batch.truncate(config.max_samples - z_samples);
        // Each placement is refined and certified on its own, so a batch runs in parallel;
        // the outcomes are taken in proposal order, as one thread would, so the result does
        // not depend on the thread count, and the placements left once the run has what it
        // needs are not refined ([`ordered_until`]).
        let refine = |(placement, _): &([Point3; 3], usize)| {
            let t = Instant::now();
            let r = refine_one(scene, placement, config, &cert_cfg);
            (r, t.elapsed().as_secs_f64())
        };
        let flow = ordered_until(&batch, refine, |k, (outcome, sample_seconds)| {
            let (placement, from) = &batch[k];
            if out_of_budget(z_samples) {
                return ControlFlow::Break(());
            }
            z_samples += 1;
            effort_run += sample_seconds;
            sources[*from].samples += 1;
            z_run += 1;
            ik_run += 1;
            let (q, cert, seconds) = match outcome {
                Refined::Error => {
                    rejections.errors += 1;
                    progress(grasps.len(), z_samples);
                    return ControlFlow::Continue(());
                }
                Refined::IkFailed(violations) => {
                    rejections.ik += 1;
                    rejections
                        .by_check
                        .add_checks(&IK_CHECKS, |c| ik_fails(&violations, c));
                    progress(grasps.len(), z_samples);
                    return ControlFlow::Continue(());
                }
                Refined::BilevelError => {
                    bl_run += 1;
                    rejections.errors += 1;
                    progress(grasps.len(), z_samples);
                    return ControlFlow::Continue(());
                }
                Refined::Finished { q, cert, seconds } => {
                    bl_run += usize::from(config.bilevel);
                    (q, *cert, seconds)
                }
            };
            if !cert.certified {
                rejections.certify += 1;
                rejections.by_check.add(&cert);
                tracing::debug!("sample {z_samples} rejected: {}", cert.failure_summary());
                progress(grasps.len(), z_samples);
                return ControlFlow::Continue(());
            }
            certified += 1;
            sources[*from].certified += 1;
            let record = GraspRecord::from_certificate(scene, &q, &cert, seconds);
            let points = contact_points(&record);
            let duplicate = grasps.iter().any(|g| {
                placement_distance(&contact_points(&g.record), &points) <= config.min_separation
            });
            let planned = PlannedGrasp {
                record,
                config: q,
                z_samples: z_run,
                ik_solves: ik_run,
                bilevel_solves: bl_run,
                seconds: effort_run,
                spare: duplicate,
                placement: placement.to_vec(),
                source: sources[*from].source,
            };
            if duplicate {
                rejections.duplicate += 1;
                spares.push(planned);
                duplicate_run += 1;
                if config.max_duplicate_run > 0 && duplicate_run >= config.max_duplicate_run {
                    saturated = true;
                    progress(grasps.len(), z_samples);
                    return ControlFlow::Break(());
                }
            } else {
                duplicate_run = 0;
                grasps.push(planned);
                (z_run, ik_run, bl_run) = (0, 0, 0);
                effort_run = 0.0;
            }
            progress(grasps.len(), z_samples);
            if grasps.len() >= config.grasps {
                return ControlFlow::Break(());
            }
            ControlFlow::Continue(())
        });
        if flow.is_break() {
            break;
        }
    }
    let drawn = [
        Some(proposers.primary.proposer.drawn()),
        proposers.fallback.as_ref().map(|(f, _)| f.proposer.drawn()),
    ];
    for (counts, drawn) in sources.iter_mut().zip(drawn.into_iter().flatten()) {
        counts.drawn = drawn.unwrap_or(counts.samples);
    }
    let budget_exhausted = grasps.len() < config.grasps;
    let missing = config.grasps.saturating_sub(grasps.len());
    grasps.extend(spares.into_iter().take(missing));
    Ok(PlanReport {
        grasps,
        z_samples,
        certified,
        rejections,
        certificate: config.refine.certificate,
        seconds: start.elapsed().as_secs_f64(),
        budget_exhausted,
        saturated,
        sources,
    })
}

/// Up to `k` placements from the fallback `f`, none once it has run dry; a fallback that
/// returns fewer than asked has run dry.
fn from_fallback(
    f: &mut TaggedProposer,
    k: usize,
    seed: u64,
    dry: &mut bool,
) -> crate::Result<Vec<[Point3; 3]>> {
    if k == 0 || *dry {
        return Ok(Vec::new());
    }
    let mut got = f.proposer.propose(k, seed)?;
    got.truncate(k);
    *dry = got.len() < k;
    Ok(got)
}

/// How diverse a set of grasps is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Diversity {
    /// H_mean: the joint-angle entropy of DexGraspNet, nats (100 bins per joint over its
    /// limits, averaged over the joints that move).
    pub h_mean: Real,
    /// Placement clusters of diameter ≤ [`DEFAULT_CLUSTER_DISTANCE`].
    pub clusters: usize,
}

/// H_mean and the cluster count of `grasps` for the hand of `scene`.
pub fn diversity(scene: &Scene, grasps: &[PlannedGrasp]) -> crate::Result<Diversity> {
    let configs: Vec<HandConfig> = grasps.iter().map(|g| g.config.clone()).collect();
    let placements: Vec<Vec<Point3>> = grasps.iter().map(|g| contact_points(&g.record)).collect();
    Ok(Diversity {
        h_mean: hand_joint_entropy(scene.model, &configs)?,
        clusters: cluster_placements(&placements, DEFAULT_CLUSTER_DISTANCE)?.count,
    })
}

/// Where a run's results go.
#[derive(Clone, Debug, Default)]
pub struct PlanOutputs {
    /// `dexgrasp.grasps/1` JSON (written atomically).
    pub json: PathBuf,
    /// A Foxglove scene, one frame per grasp.
    pub mcap: Option<PathBuf>,
    /// A folder for one two-view picture per grasp.
    pub png: Option<PathBuf>,
    /// The machine-readable run report ([`PlanReport::to_json`], written atomically).
    pub report: Option<PathBuf>,
}

/// Writes the accepted grasps of `report` to `outputs`; returns the picture paths.
pub fn write_outputs(
    scene: &Scene,
    report: &PlanReport,
    outputs: &PlanOutputs,
) -> crate::Result<Vec<PathBuf>> {
    let options = &report.certificate;
    let records: Vec<GraspRecord> = report.grasps.iter().map(|g| g.record.clone()).collect();
    let mut file = GraspsFile::new(scene, options.friction, records.clone());
    file.grip_force = Some(options.grip_force);
    write_grasps_file(scene, &outputs.json, file)?;
    if let Some(path) = &outputs.report {
        let bytes = serde_json::to_vec_pretty(&report.to_json()).expect("a JSON value serialises");
        crate::atomic_file::write_atomic(path, &bytes).map_err(|source| {
            crate::grasp::json::GraspsFileError::Io {
                path: path.clone(),
                source,
            }
        })?;
    }
    write_views(scene, &records, outputs)
}

/// Writes the Foxglove scene and the pictures of `outputs` (if asked for) for `records` in
/// `scene`; returns the picture paths. Nothing is written for no records.
pub fn write_views(
    scene: &Scene,
    records: &[GraspRecord],
    outputs: &PlanOutputs,
) -> crate::Result<Vec<PathBuf>> {
    if records.is_empty() || (outputs.mcap.is_none() && outputs.png.is_none()) {
        return Ok(Vec::new());
    }
    // A cloud object has no faces: its pictures show a splat per point instead.
    let splats;
    let mesh = if scene.object.mesh.faces.is_empty() {
        splats = cloud_splats(scene);
        &splats
    } else {
        &scene.object.mesh
    };
    let frames = records
        .iter()
        .enumerate()
        .map(|(i, r)| {
            GraspFrame::from_record(
                &format!("grasps[{i}]"),
                scene.model,
                mesh,
                scene.body_to_world,
                r,
            )
        })
        .collect::<Result<Vec<_>, _>>()?;
    if let Some(path) = &outputs.mcap {
        write_scene(path, &frames)?;
    }
    let mut pictures = Vec::new();
    if let Some(dir) = &outputs.png {
        let options = RenderOptions::default();
        for (i, frame) in frames.iter().enumerate() {
            pictures.push(render_grasp_png(dir, i, frame, &options)?);
        }
    }
    Ok(pictures)
}

/// Side of the triangle drawn for each point of a cloud object, metres.
const SPLAT_SIZE: Real = 0.003;

/// A triangle in the tangent plane at each point of a cloud object (body frame), so a surface
/// known only by its points can be drawn.
fn cloud_splats(scene: &Scene) -> Mesh {
    let mut vertices = Vec::new();
    let mut faces = Vec::new();
    for p in &scene.object.mesh.vertices {
        let n = scene.object.sdf.query(p).normal;
        let a = n.cross(&least_aligned_axis(&n)).normalize();
        let b = n.cross(&a);
        let k = vertices.len() as u32;
        for t in [0.0, 2.0943951023931953, 4.1887902047863905] {
            vertices.push(p + SPLAT_SIZE * 0.58 * (a * Real::cos(t) + b * Real::sin(t)));
        }
        faces.push([k, k + 1, k + 2]);
    }
    Mesh::new(
        format!("{} (splats)", scene.object.mesh.source),
        vertices,
        faces,
    )
}
