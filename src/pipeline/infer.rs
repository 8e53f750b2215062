//! `infer`: certified grasps on an object resting on a table, by one of two pipelines.
//!
//! The object is placed by a stable rest pose (most probable first), by a given body → world
//! pose, or, for a point cloud already on the table, as it stands. Then either the CVAE of a
//! model folder, the analytic chain of [`crate::pipeline::proposers`] or both propose
//! placements that [`plan_grasps::plan_sources`] refines, certifies and filters until N
//! distinct grasps (paper Fig. 2), or [`refine_contacts::run`] refines the placements
//! given (paper §3.4). [`run`] prints what a user of the `infer` command reads, writes the
//! grasps file, the Foxglove scene and the pictures, and returns the pipeline's report.

use crate::cli::{describe_hand, describe_object, rest_pose_table};
use crate::geometry::cache::DerivedCache;
use crate::geometry::object::Object;
use crate::geometry::rest_pose::{stable_rest_poses, RestPose, RestPoseConfig, RestPoseError};
use crate::grasp::certify::{CertifyOptions, CheckCounts};
use crate::grasp::Scene;
use crate::hand::HandModel;
use crate::math::{Iso3, Point3};
use crate::model::config::DEFAULT_OBSERVED_POINTS;
use crate::model::{ModelError, Proposer};
use crate::optimisation::RefineConfig;
use crate::pipeline::plan_grasps::{
    self, diversity, observed_cloud, write_outputs, write_views, CvaeProposer, PlacementProposer,
    PlanConfig, PlanOutputs, PlanReport, Proposers, TaggedProposer,
};
use crate::pipeline::proposers::{
    AnalyticConfig, AnalyticProposer, Chain, PlacementScreen, ProposalSource, ProposerChoice,
    ScreenedProposer, MIN_SURVIVORS,
};
use crate::pipeline::refine_contacts::{self, RefineContactsConfig, RefineContactsReport};
use crate::wrench::balance::FrictionFloor;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};

/// The model folder shipped with the source tree (`data/model`), used when none is given.
pub fn default_model_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/data/model"))
}

/// Where the object's body frame is in the world.
#[derive(Clone, Debug)]
pub enum BodyPose {
    /// Stable rest pose `k` of [`stable_rest_poses`] (0: the most probable).
    RestPose(usize),
    /// A given body → world pose, e.g. from a perception system.
    Given(Iso3),
    /// The body frame is the world frame: a point cloud already standing on the table, which
    /// has no rest poses to choose from.
    World,
}

/// What to do with the placed object.
#[derive(Clone, Debug)]
pub enum InferTask {
    /// Print the object's stable rest poses and stop.
    ListRestPoses,
    /// Refine these placements (body frame, each thumb, index, middle) and certify them.
    Refine {
        /// The placements.
        placements: Vec<Vec<Point3>>,
        /// Run the bilevel step (false: the paper's "CVAE + kinematics" ablation).
        bilevel: bool,
        /// Optimiser settings.
        refine: RefineConfig,
    },
    /// Propose placements with the CVAE of `model`, the analytic chain or both until
    /// `plan.grasps` distinct certified grasps or the budget; `plan.seed` also seeds the
    /// observed cloud's sampling and the analytic proposer.
    Plan {
        /// The model folder (`train --out DIR`); not loaded for [`ProposerChoice::Analytic`].
        model: PathBuf,
        /// Which sources propose.
        proposer: ProposerChoice,
        /// The CVAE's draws per placement it proposes, the best by the analytic chain's
        /// tests ([`ScreenedProposer`]); 1: every draw is refined, as in the paper.
        cvae_screen: usize,
        /// Where the CVAE draws z from.
        latent_prior: LatentPriorChoice,
        /// Budget, seed and optimiser settings.
        plan: PlanConfig,
    },
}

/// Where the CVAE draws its latent samples from ([`crate::model::prior`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum LatentPriorChoice {
    /// N(0, I), as in the paper.
    Standard,
    /// The Gaussian `train` fitted to the training set's aggregate posterior, when the model
    /// has one; else N(0, I).
    Fitted,
    /// The aggregate posterior itself: a uniformly drawn training grasp's posterior
    /// `N(μᵢ, diag σᵢ²)`, from the posteriors `train` kept; else N(0, I).
    Posteriors,
}

impl LatentPriorChoice {
    /// `model` drawing its z as this choice says.
    pub fn apply(self, model: Proposer) -> Proposer {
        match self {
            Self::Standard => model,
            Self::Fitted => model.with_fitted_prior(),
            Self::Posteriors => model.with_posterior_mixture(),
        }
    }
}

/// Everything one `infer` run needs.
#[derive(Debug)]
pub struct InferConfig {
    /// The object, in its body frame.
    pub object: Object,
    /// The hand.
    pub hand: HandModel,
    /// Where the object stands.
    pub pose: BodyPose,
    /// Which pipeline runs.
    pub task: InferTask,
    /// Where the grasps, the scene and the pictures go.
    pub outputs: PlanOutputs,
}

/// What a run found.
#[derive(Clone, Debug)]
pub enum InferReport {
    /// The object's stable rest poses, most probable first.
    RestPoses(Vec<RestPose>),
    /// The outcome of every given placement.
    Refined(RefineContactsReport),
    /// The grasps the model's proposals gave.
    Planned(PlanReport),
}

impl InferReport {
    /// True when the run did what was asked: rest poses listed, at least one placement
    /// certified, or at least one grasp planned.
    pub fn succeeded(&self) -> bool {
        match self {
            InferReport::RestPoses(_) => true,
            InferReport::Refined(r) => r.certified() > 0,
            InferReport::Planned(r) => !r.grasps.is_empty(),
        }
    }
}

/// Why an `infer` run failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum InferError {
    /// A cloud object has no rest poses to list.
    #[error("--list-rest-poses: a --cloud object already stands on the table in the world frame")]
    CloudHasNoRestPoses,
    /// The rest poses could not be computed.
    #[error("rest poses of {object}")]
    RestPoses {
        /// The object.
        object: String,
        /// The cause.
        source: RestPoseError,
    },
    /// The rest pose asked for does not exist.
    #[error(
        "--rest-pose {index}: {object} has {count} rest poses (0..{}); see --list-rest-poses",
        count.saturating_sub(1)
    )]
    NoSuchRestPose {
        /// The index asked for.
        index: usize,
        /// The object.
        object: String,
        /// How many rest poses it has.
        count: usize,
    },
    /// The model folder could not be loaded.
    #[error(
        "loading the model in {} (train one with `train --out DIR` and pass --model DIR, or \
         give --contacts, or use --proposer analytic)",
        dir.display()
    )]
    Model {
        /// The model folder.
        dir: PathBuf,
        /// The cause.
        source: ModelError,
    },
    /// A pipeline stage failed.
    #[error(transparent)]
    Pipeline(#[from] crate::Error),
}

/// Runs `config`: places the object, runs the chosen pipeline, writes the outputs and prints
/// the summary lines of the `infer` command (a progress bar on stderr meanwhile).
///
/// # Example
///
/// The rest poses of the built-in soup can: on its side (most probable) or upright.
///
/// ```
/// use dexgrasp::geometry::object::Object;
/// use dexgrasp::hand::HandModel;
/// use dexgrasp::pipeline::infer::{run, BodyPose, InferConfig, InferReport, InferTask};
///
/// let config = InferConfig {
///     object: Object::from_catalogue("005_tomato_soup_can", None)?,
///     hand: HandModel::allegro_right(),
///     pose: BodyPose::RestPose(0),
///     task: InferTask::ListRestPoses,
///     outputs: Default::default(),
/// };
/// let report = run(&config)?;
/// let InferReport::RestPoses(poses) = &report else { unreachable!() };
/// assert_eq!(poses.len(), 2);
/// assert!(poses[0].probability > 0.8);
/// assert!(report.succeeded());
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn run(config: &InferConfig) -> Result<InferReport, InferError> {
    let object = &config.object;
    println!("{}", describe_object(object));
    println!("{}", describe_hand(&config.hand));
    match &config.task {
        InferTask::ListRestPoses => {
            if let BodyPose::World = config.pose {
                return Err(InferError::CloudHasNoRestPoses);
            }
            let poses = rest_poses(object)?;
            print!("{}", rest_pose_table(&poses));
            Ok(InferReport::RestPoses(poses))
        }
        InferTask::Refine {
            placements,
            bilevel,
            refine,
        } => {
            let body_to_world = body_to_world(config)?;
            let contacts = RefineContactsConfig {
                placements: placements.clone(),
                body_to_world,
                bilevel: *bilevel,
                refine: *refine,
                out: config.outputs.json.clone(),
            };
            let scene = Scene::new(&config.hand, object, body_to_world);
            run_refine(&scene, &contacts, &config.outputs).map(InferReport::Refined)
        }
        InferTask::Plan {
            model,
            proposer,
            cvae_screen,
            latent_prior,
            plan,
        } => {
            let scene = Scene::new(&config.hand, object, body_to_world(config)?);
            let sources = Sources {
                choice: *proposer,
                cvae_screen: *cvae_screen,
                latent_prior: *latent_prior,
            };
            run_plan(&scene, model, sources, plan, &config.outputs).map(InferReport::Planned)
        }
    }
}

/// Where [`InferConfig::pose`] puts the object's body frame in the world.
fn body_to_world(config: &InferConfig) -> Result<Iso3, InferError> {
    Ok(match config.pose {
        BodyPose::World => Iso3::identity(),
        BodyPose::Given(pose) => pose,
        BodyPose::RestPose(index) => {
            let poses = rest_poses(&config.object)?;
            let pose = poses.get(index).ok_or_else(|| InferError::NoSuchRestPose {
                index,
                object: config.object.name.clone(),
                count: poses.len(),
            })?;
            pose.body_to_world
        }
    })
}

/// The object's stable rest poses on the table, most probable first.
fn rest_poses(object: &Object) -> Result<Vec<RestPose>, InferError> {
    stable_rest_poses(&object.mesh, &object.com, &RestPoseConfig::default()).map_err(|source| {
        InferError::RestPoses {
            object: object.name.clone(),
            source,
        }
    })
}

/// The contacts pipeline: refines the given placements, prints each outcome.
fn run_refine(
    scene: &Scene,
    config: &RefineContactsConfig,
    outputs: &PlanOutputs,
) -> Result<RefineContactsReport, InferError> {
    let bar = ProgressBar::new(config.placements.len() as u64).with_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} placements  {per_sec}  ETA {eta}")
            .expect("valid template"),
    );
    let report = refine_contacts::run(scene, config, |done, _| bar.set_position(done as u64))?;
    bar.finish_and_clear();
    for a in &report.attempts {
        let times = format!(
            "IK {:.1} ms ({} solves, {} evaluations), bilevel {:.1} ms ({} solves, {} \
             evaluations), certify {:.1} ms",
            1e3 * a.ik_seconds,
            a.ik_solves,
            a.ik_evaluations,
            1e3 * a.bilevel_seconds,
            a.bilevel_solves,
            a.bilevel_evaluations,
            1e3 * a.certify_seconds
        );
        if a.certified {
            println!("placement {}: certified ({times})", a.index);
        } else {
            println!(
                "placement {}: NOT certified ({times}): {}",
                a.index,
                a.failures.join("; ")
            );
        }
    }
    println!(
        "{} of {} placements certified; {} grasps written to {}",
        report.certified(),
        report.attempts.len(),
        report.records.len(),
        config.out.display()
    );
    print_checks(&report.rejections, true);
    if outputs.mcap.is_some() || outputs.png.is_some() {
        let pictures = write_views(scene, &report.records, outputs)?;
        print_views(outputs, report.records.len(), pictures.len());
    }
    Ok(report)
}

/// What the set-up line says of the store: whether the grid and the samples were read back
/// from it, stored in it, or could not be stored.
fn cache_phrase(cache: &DerivedCache) -> String {
    let stats = cache.stats();
    let dir = cache.dir().display();
    if stats.write_failures > 0 {
        format!("; not stored in {dir} (see the warning; --no-cache builds without it)")
    } else if stats.misses > 0 {
        format!("; stored in {dir} for the next run on this mesh (--no-cache: keep nothing)")
    } else {
        format!("; grid and surface samples read back from {dir}")
    }
}

/// Which proposers a planning run uses.
#[derive(Clone, Copy, Debug)]
struct Sources {
    choice: ProposerChoice,
    cvae_screen: usize,
    latent_prior: LatentPriorChoice,
}

/// The model pipeline: proposes with the chosen sources, keeps N distinct certified grasps,
/// prints the repeats per grasp, the rejections, the samples and certified grasps per source,
/// the time per grasp and the diversity.
fn run_plan(
    scene: &Scene,
    dir: &Path,
    sources: Sources,
    config: &PlanConfig,
    outputs: &PlanOutputs,
) -> Result<PlanReport, InferError> {
    let choice = sources.choice;
    // The solvers' collider (for a mesh with its signed-distance grid) and the certificate's
    // are built once, on first use; built here, their time is reported apart from the
    // planning's, as `cargo bench --bench infer` reports it.
    let setup = std::time::Instant::now();
    scene.prepare();
    println!(
        "scene set-up (the solvers' and the certificate's colliders of the object, with the signed-distance grid for a mesh): {:.2} s{}",
        setup.elapsed().as_secs_f64(),
        scene.object.derived_cache().map_or_else(String::new, cache_phrase)
    );
    let model = match choice {
        ProposerChoice::Analytic => None,
        ProposerChoice::Cvae | ProposerChoice::Mixed => {
            let model = Proposer::load(dir).map_err(|source| InferError::Model {
                dir: dir.to_path_buf(),
                source,
            })?;
            Some(sources.latent_prior.apply(model))
        }
    };
    let observed = model
        .as_ref()
        .map_or(DEFAULT_OBSERVED_POINTS, |m| m.config().observed_points);
    let (points, normals) = observed_cloud(scene, observed, config.seed)?;
    match &model {
        Some(_) => println!(
            "model {}: observed cloud of {} points",
            dir.display(),
            points.len()
        ),
        None => println!("observed cloud of {} points", points.len()),
    }
    let mut analytic = match choice {
        ProposerChoice::Cvae => None,
        ProposerChoice::Analytic | ProposerChoice::Mixed => {
            let a = AnalyticProposer::new(
                scene,
                &points,
                &normals,
                &config.refine.certificate,
                &AnalyticConfig {
                    refine: config.refine,
                    ..AnalyticConfig::default()
                },
                config.seed,
            )?;
            println!(
                "analytic proposer: {} candidates, {} triples past distance ({:.1} mm), friction and span",
                a.candidates().len(),
                a.survivors().map_or_else(
                    || format!("at least {MIN_SURVIVORS} (enumerated when first needed)"),
                    |n| n.to_string()
                ),
                1e3 * a.chain().prune.min_pair_distance
            );
            if let Some(f) = a.chain().excluding_floor() {
                println!("{}", no_balance(&f, &config.refine.certificate));
            }
            Some(a)
        }
    };
    // The screen's chain is the analytic proposer's when there is one (the same span
    // estimate), else built here.
    let chain = (sources.cvae_screen > 1 && model.is_some()).then(|| match &analytic {
        Some(a) => a.chain().clone(),
        None => Chain::new(
            scene,
            &config.refine.certificate,
            &AnalyticConfig {
                refine: config.refine,
                ..AnalyticConfig::default()
            },
            config.seed,
        ),
    });
    let mut cvae = model.as_ref().map(|model| CvaeProposer {
        model,
        points,
        normals,
    });
    let mut screened = None;
    let cvae: Option<&mut dyn PlacementProposer> = match (cvae.as_mut(), chain) {
        (Some(c), Some(chain)) => {
            println!(
                "CVAE screen: the best of {} draws per placement by the analytic chain's tests",
                sources.cvae_screen
            );
            let s = screened.insert(ScreenedProposer::new(
                c,
                PlacementScreen::new(scene, chain),
                sources.cvae_screen,
            ));
            Some(s)
        }
        (Some(c), None) => Some(c),
        (None, _) => None,
    };
    let tag = |source, proposer| TaggedProposer { source, proposer };
    let proposers = match (cvae, analytic.as_mut()) {
        (Some(c), None) => Proposers {
            primary: tag(ProposalSource::Cvae, c),
            fallback: None,
        },
        (Some(c), Some(a)) => Proposers::mixed(scene, c, a),
        (None, Some(a)) => Proposers {
            primary: tag(ProposalSource::Analytic, a),
            fallback: None,
        },
        (None, None) => unreachable!("every choice builds a proposer"),
    };
    let bar = ProgressBar::new(config.grasps as u64).with_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} grasps  {msg}  {elapsed}")
            .expect("valid template"),
    );
    let report = plan_grasps::plan_sources(scene, proposers, config, |done, drawn| {
        bar.set_position(done as u64);
        bar.set_message(format!("{drawn} z samples"));
    })?;
    bar.finish_and_clear();
    let pictures = write_outputs(scene, &report, outputs)?;
    for (i, g) in report.grasps.iter().enumerate() {
        println!(
            "grasp {i}: {:.1} ms of refinement, {} z samples, {} IK solves, {} bilevel solves{}",
            1e3 * g.seconds,
            g.z_samples,
            g.ik_solves,
            g.bilevel_solves,
            if g.spare {
                " (near an earlier grasp)"
            } else {
                ""
            }
        );
    }
    let r = &report.rejections;
    println!(
        "{} certified grasps from {} z samples in {:.2} s ({:.2} certified per z sample); \
         rejected: {} by IK, {} by certification, {} errors, {} near-duplicates",
        report.grasps.len(),
        report.z_samples,
        report.seconds,
        report.certified as f64 / report.z_samples.max(1) as f64,
        r.ik,
        r.certify,
        r.errors,
        r.duplicate
    );
    let per_source: Vec<String> = report
        .sources
        .iter()
        .map(|c| {
            format!(
                "{}: {} samples, {} certified ({:.3} per sample){}",
                c.source.name(),
                c.samples,
                c.certified,
                c.certified as f64 / c.samples.max(1) as f64,
                if c.drawn != c.samples {
                    format!(", {} drawn", c.drawn)
                } else {
                    String::new()
                }
            )
        })
        .collect();
    println!("by source: {}", per_source.join("; "));
    print_checks(&r.by_check, report.budget_exhausted);
    if !report.grasps.is_empty() {
        let mut t: Vec<f64> = report.grasps.iter().map(|g| g.seconds).collect();
        t.sort_by(f64::total_cmp);
        let d = diversity(scene, &report.grasps)?;
        println!(
            "refinement per grasp (its rejected samples included): median {:.1} ms, p90 {:.1} ms; diversity: H_mean {:.3} nats, {} placement clusters",
            1e3 * t[t.len() / 2],
            1e3 * t[(t.len() * 9 / 10).min(t.len() - 1)],
            d.h_mean,
            d.clusters
        );
    }
    let ran_out = report.z_samples < config.max_samples && report.seconds < config.budget_seconds;
    if report.budget_exhausted && report.saturated {
        println!(
            "{} certified grasps in a row were near an earlier one, so the run stopped with {} \
             (the object admits few distinct grasps here; --max-duplicate-run 0 keeps looking)",
            config.max_duplicate_run,
            ended_with(&report, config.grasps)
        );
    } else if report.budget_exhausted && ran_out {
        let floor = analytic.as_ref().and_then(|a| a.chain().excluding_floor());
        let hint = if let Some(f) = floor {
            let m = config.refine.certificate.min_margin;
            format!(
                "on this surface a grasp needs μ ≥ {:.3} for a margin of {m}; raise --friction \
                 or lower --min-margin",
                f.least_friction(m)
            )
        } else if scene.object.observed.is_some() {
            format!(
                "on one camera view the contacts must lie on what was seen, and too few of them \
                 oppose each other within the friction cone (μ = {}); a view that shows the \
                 object's outline on two opposite sides, more --friction, or a cloud or mesh of \
                 the whole object may admit grasps",
                config.refine.certificate.friction
            )
        } else if matches!(choice, ProposerChoice::Mixed) {
            "try another --seed".to_string()
        } else {
            "try --proposer mixed or another --seed".to_string()
        };
        println!(
            "the proposers ran out of placements with {} ({hint})",
            ended_with(&report, config.grasps)
        );
    } else if report.budget_exhausted {
        println!(
            "budget ended the run with {} (raise --budget-seconds or --max-samples)",
            ended_with(&report, config.grasps)
        );
    }
    println!("wrote {}", outputs.json.display());
    print_views(outputs, report.grasps.len(), pictures.len());
    Ok(report)
}

/// Why nothing is planned when the surface's friction floor rules out the certificate's μ
/// and margin.
fn no_balance(floor: &FrictionFloor, cert: &CertifyOptions) -> String {
    let (mu, m) = (cert.friction, cert.min_margin);
    format!(
        "no grasp at μ = {mu} with --min-margin {m}: every inward normal of the surface the \
         fingertips can reach lies within {:.1}° of one direction, so their forces cancel only \
         from μ = {:.3} and resist {m} N per newton along every axis only from μ = {:.3}; \
         nothing is proposed (raise --friction or lower --min-margin)",
        floor.support.clamp(-1.0, 1.0).acos().to_degrees(),
        floor.mu,
        floor.least_friction(m)
    )
}

/// "4 of 10 grasps", or "5 distinct grasps of 10, filled up with 5 near an earlier one" when
/// spares made up the count: a run cut short says how many distinct grasps it found.
fn ended_with(report: &PlanReport, wanted: usize) -> String {
    let spares = report.grasps.iter().filter(|g| g.spare).count();
    count_phrase(report.grasps.len() - spares, spares, wanted)
}

/// [`ended_with`]'s words for `distinct` grasps and `spares` of `wanted`.
fn count_phrase(distinct: usize, spares: usize, wanted: usize) -> String {
    if spares == 0 {
        format!("{distinct} of {wanted} grasps")
    } else {
        format!(
            "{distinct} distinct grasps of {wanted}, filled up with {spares} near an earlier one"
        )
    }
}

/// Prints how many rejected samples failed each constraint and, for a run that ended `short`
/// of its grasps, the constraints no rejected sample met (what to relax).
fn print_checks(counts: &CheckCounts, short: bool) {
    if counts.samples == 0 {
        return;
    }
    println!("rejected samples by failed constraint: {counts}");
    let never = counts.never_met();
    if short && !never.is_empty() {
        let names: Vec<&str> = never.iter().map(|c| c.name()).collect();
        // Near the friction at which an object first admits a grasp the disturbance margin
        // is small for every grasp (a regular tetrahedron: 2√2/3·μ − 1/3, under 0.01 up to
        // μ ≈ 0.364), so the margin's own threshold is the setting to name.
        let hint = if names.contains(&"margin") {
            "raise --friction, lower --min-margin, or try another rest pose; near the friction \
             at which grasps begin, every grasp's disturbance margin is small"
        } else {
            "raise --friction, or try another rest pose"
        };
        println!("no rejected sample met: {} (e.g. {hint})", names.join(", "));
    }
}

/// Says where the scene and pictures went.
fn print_views(outputs: &PlanOutputs, grasps: usize, pictures: usize) {
    if let Some(m) = &outputs.mcap {
        if grasps > 0 {
            println!("wrote {} ({grasps} frames)", m.display());
        } else {
            println!("no grasps, so no scene written to {}", m.display());
        }
    }
    if let Some(d) = &outputs.png {
        println!("wrote {pictures} pictures to {}", d.display());
    }
}

#[cfg(test)]
mod tests {
    use super::count_phrase;

    #[test]
    fn a_short_run_counts_its_distinct_grasps_apart_from_the_spares() {
        assert_eq!(count_phrase(4, 0, 10), "4 of 10 grasps");
        assert_eq!(
            count_phrase(5, 5, 10),
            "5 distinct grasps of 10, filled up with 5 near an earlier one"
        );
    }
}
