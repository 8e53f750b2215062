//! `gen_dataset`: the certified grasp dataset of paper §3.3.1, generated in parallel,
//! deterministically, resumably and in shards.
//!
//! # Stages
//! For each object and each of its rest poses (most probable first, up to `rest_poses`):
//! 1. **Plan** (every process computes it identically):
//!    - the candidate set ([`sample_candidates`]: `points` surface points, those within
//!      `table_margin` of the table left out);
//!    - the network-input cloud (`cloud_points` points);
//!    - all C(N, 3) triples through the pruning stages 1–4 of [`crate::dataset::triples`];
//!    - the survivors shuffled by a seed derived from (seed, object, rest pose), so that a
//!      cap takes an unbiased sample of them;
//!    - each survivor contributing its in-span assignments (thumb, index, middle) as IK
//!      attempts, the list cut at `max_ik_per_pose` and into units of `unit_attempts`.
//! 2. **Units** (in parallel on a rayon pool; [`crate::dataset::units`]): each attempt is
//!    - projected onto the surface ([`project_placement`]);
//!    - solved by IK over the wrist seeds ([`solve_ik`]);
//!    - if IK reached its targets with the constraints holding, refined by the bilevel step
//!      of Eq. (6) ([`solve_bilevel`]);
//!    - certified from the final configuration alone ([`certify`]), falling back to the IK
//!      configuration when q* does not certify.
//!
//!    Certified grasps are kept as `/grasps` messages.
//! 3. **Assembly**: units in order, at most `max_grasps_per_pose` grasps per pose, into one
//!    MCAP file ([`crate::dataset::units::assemble`]).
//!
//! # Determinism
//! The output is a function of the configuration and the seed only. Sampling seeds are
//! derived from (seed, object name, rest pose), so an object's data do not depend on which
//! other objects are in the run. The unit decomposition is fixed before any work starts,
//! IK and certification are deterministic, units are assembled in key order, and timings
//! stay out of the file (`seconds` is 0 in every grasp). The thread count and the sharding
//! change only the wall time.

use crate::dataset::candidates::{sample_candidates, sample_surface, HandSpan, SurfacePoints};
use crate::dataset::records::{encode_grasp, CloudRecord, DatasetGrasp};
use crate::dataset::triples::{
    enumerate_triples, select_attempts, PruneConfig, PruneCounts, QpStage,
};
use crate::dataset::units::{
    assemble, unit_is_redundant, write_shard, Journal, Plan, PoseOutcome, PosePlan, Shard, UnitKey,
    UnitResult, UnitStats,
};
use crate::dataset::DatasetError;
use crate::geometry::catalogue;
use crate::geometry::object::Object;
use crate::geometry::rest_pose::{stable_rest_poses, RestPoseConfig};
use crate::grasp::certify::{certify, Certificate, CertifyConfig};
use crate::grasp::json::{GraspRecord, ObjectRecord, PoseRecord};
use crate::grasp::Scene;
use crate::hand::{HandConfig, HandModel};
use crate::math::Real;
use crate::optimisation::{project_placement, solve_bilevel, solve_ik, RefineConfig};
use crate::wrench::WrenchConfig;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// Everything the dataset depends on (besides the hand model).
#[derive(Clone, Debug, PartialEq)]
pub struct GenConfig {
    /// Catalogue names (any form [`catalogue::find`] accepts).
    pub objects: Vec<String>,
    /// Folder of real YCB scans; `None`: the built-in shapes.
    pub ycb_dir: Option<PathBuf>,
    /// The seed of every sampler.
    pub seed: u64,
    /// Candidate points sampled per (object, rest pose), before the table margin.
    pub points: usize,
    /// Points of the network-input cloud.
    pub cloud_points: usize,
    /// Candidates lower than this above the table are left out, metres.
    pub table_margin: Real,
    /// Use the `K` most probable rest poses (`None`: all).
    pub rest_poses: Option<usize>,
    /// Keep at most this many grasps per (object, rest pose) (`None`: all).
    pub max_grasps_per_pose: Option<usize>,
    /// Give IK at most this many attempts per (object, rest pose) (`None`: every assignment
    /// that survives stages 1–4).
    pub max_ik_per_pose: Option<usize>,
    /// IK attempts per work unit: the grain of parallelism, resume and sharding.
    pub unit_attempts: usize,
    /// Stages 1–4.
    pub prune: PruneConfig,
    /// Joint samples of the hand-span estimate.
    pub span_samples: usize,
    /// Added to the sampled hand span, metres.
    pub span_slack: Real,
    /// IK and the bilevel step.
    pub refine: RefineConfig,
}

/// The presets of `--preset`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Preset {
    /// A few minutes on 2 cores on the built-in shapes: all six objects, their two most
    /// probable rest poses, 256 candidates, 16 IK attempts and 8 grasps per pose at most.
    Default,
    /// The paper's scale: all triples of 256 points, all rest poses, all six objects, no caps.
    Paper,
}

impl GenConfig {
    /// The configuration of `preset`.
    pub fn preset(preset: Preset) -> Self {
        let base = Self {
            objects: catalogue::catalogue()
                .iter()
                .map(|e| e.name.to_string())
                .collect(),
            ycb_dir: None,
            seed: 0,
            points: 256,
            cloud_points: 2048,
            table_margin: 0.015,
            rest_poses: Some(2),
            max_grasps_per_pose: Some(8),
            max_ik_per_pose: Some(16),
            unit_attempts: 4,
            prune: PruneConfig::default(),
            span_samples: 20_000,
            span_slack: 0.005,
            refine: RefineConfig::default(),
        };
        match preset {
            Preset::Default => base,
            Preset::Paper => Self {
                rest_poses: None,
                max_grasps_per_pose: None,
                max_ik_per_pose: None,
                unit_attempts: 16,
                ..base
            },
        }
    }

    /// Checks every parameter; the message names the option and the fix.
    pub fn validate(&self) -> Result<(), String> {
        if self.objects.is_empty() {
            return Err("--objects: no objects; give `all` or catalogue names".into());
        }
        if self.points < 3 {
            return Err(format!(
                "--points {}: need at least 3 candidates",
                self.points
            ));
        }
        if self.points > u32::MAX as usize {
            return Err(format!("--points {}: too many", self.points));
        }
        if self.cloud_points == 0 {
            return Err("--cloud-points 0: the cloud needs at least one point".into());
        }
        if self.unit_attempts == 0 {
            return Err("--unit-attempts 0: a unit needs at least one attempt".into());
        }
        if self.rest_poses == Some(0) {
            return Err("--rest-poses 0: use at least one rest pose".into());
        }
        if self.max_ik_per_pose == Some(0) {
            return Err("--max-ik-per-pose 0: allow at least one attempt".into());
        }
        if self.max_grasps_per_pose == Some(0) {
            return Err("--max-grasps-per-pose 0: keep at least one grasp".into());
        }
        let finite = [
            ("table margin", self.table_margin),
            ("minimum pair distance", self.prune.min_pair_distance),
            ("prune friction", self.prune.mu),
            ("prune J", self.prune.j_max),
            ("tip depth", self.prune.tip_depth),
            ("span slack", self.span_slack),
        ];
        if let Some((name, v)) = finite.iter().find(|(_, v)| !(v.is_finite() && *v >= 0.0)) {
            return Err(format!(
                "{name} = {v}: must be a finite, non-negative number"
            ));
        }
        self.refine.validate().map_err(|e| e.to_string())
    }

    /// The record of the configuration stored in `/meta` and the journal: every value the
    /// output depends on, with the canonical object names and the hand's source.
    pub fn record(&self, objects: &[&str], hand: &HandModel) -> serde_json::Value {
        serde_json::json!({
            "objects": objects,
            "ycb_dir": self.ycb_dir.as_ref().map(|d| d.display().to_string()),
            "hand": {"name": hand.name, "urdf": hand.urdf_source},
            "seed": self.seed,
            "points": self.points,
            "cloud_points": self.cloud_points,
            "table_margin": self.table_margin,
            "rest_poses": self.rest_poses,
            "max_grasps_per_pose": self.max_grasps_per_pose,
            "max_ik_per_pose": self.max_ik_per_pose,
            "unit_attempts": self.unit_attempts,
            "prune": self.prune,
            "span_samples": self.span_samples,
            "span_slack": self.span_slack,
            "refine": format!("{:?}", self.refine),
        })
    }
}

/// Where and how to run.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// The output: the dataset, or this shard's file with `shard`.
    pub out: PathBuf,
    /// Worker threads (`None`: rayon's default, all cores).
    pub threads: Option<usize>,
    /// Run one shard and write its shard file (merge them with [`merge`]).
    pub shard: Option<Shard>,
}

/// Progress reports of [`run`].
#[derive(Clone, Copy, Debug)]
pub enum Progress {
    /// The plan of one pose is done.
    Planned {
        /// Poses planned so far.
        done: usize,
        /// Poses in all.
        total: usize,
    },
    /// The units are about to run: `total` IK attempts in this process, `resumed` of them
    /// already in the journal.
    Start {
        /// Attempts this process owns.
        total: u64,
        /// Attempts loaded from the journal.
        resumed: u64,
    },
    /// A unit finished (or was skipped because its pose already holds its cap of grasps).
    Unit {
        /// Attempts of the unit.
        attempts: u64,
        /// Grasps it certified.
        certified: u64,
    },
}

/// Per-object figures of a run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ObjectSummary {
    /// Catalogue name.
    pub name: String,
    /// Rest poses used.
    pub poses: usize,
    /// Stage 1–4 counts over the poses.
    pub prune: PruneCounts,
    /// IK counts over the units the output uses (all owned units for a shard).
    pub ik: UnitStats,
    /// Grasps written.
    pub grasps: u64,
    /// Wall time: planning plus the units run by this process, seconds.
    pub seconds: Real,
}

/// The summary of [`run`] or [`merge`].
#[derive(Clone, Debug, Default)]
pub struct GenReport {
    /// Per object.
    pub objects: Vec<ObjectSummary>,
    /// The file written.
    pub out: PathBuf,
    /// Units in the plan (all shards).
    pub units_planned: usize,
    /// Units run by this process.
    pub units_run: usize,
    /// Units loaded from the journal.
    pub units_resumed: usize,
    /// Units skipped because their pose already held its cap of grasps.
    pub units_skipped: usize,
    /// Wall time of planning, seconds.
    pub plan_seconds: Real,
    /// Wall time of the units, seconds.
    pub unit_seconds: Real,
    /// Wall time in all, seconds.
    pub seconds: Real,
}

/// A pose's plan with what the workers need.
struct PoseWork<'a> {
    plan: PosePlan,
    scene: Scene<'a>,
    candidates: SurfacePoints,
    cloud: CloudRecord,
    attempts: Vec<[u32; 3]>,
    seconds: Real,
}

/// The seed of stream (`tag`, object `name`, rest pose `pose`) of a run: see [`crate::seed`].
pub fn derive_seed(seed: u64, tag: &str, name: &str, pose: usize) -> u64 {
    crate::seed::named_seed(seed, tag, name, pose)
}

fn invalid(path: &Path, message: String) -> crate::Error {
    DatasetError::Invalid {
        path: path.to_path_buf(),
        message,
    }
    .into()
}

/// Fails unless a file can be created beside `out` (before any work starts).
fn probe_writable(out: &Path) -> crate::Result<()> {
    let tmp = crate::dataset::mcap_io::temp_path_beside(out);
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&tmp)
        .map_err(|source| DatasetError::Io {
            path: out.to_path_buf(),
            source,
        })?;
    let _ = std::fs::remove_file(&tmp);
    Ok(())
}

/// Canonical names of `config.objects`, each once, in the catalogue's order of first mention.
fn canonical_objects(config: &GenConfig) -> crate::Result<Vec<&'static str>> {
    let mut names = Vec::new();
    for n in &config.objects {
        let e = catalogue::find(n)?;
        if !names.contains(&e.name) {
            names.push(e.name);
        }
    }
    Ok(names)
}

/// One IK attempt (module docs, stage 2): the certificate and its configuration, or
/// `Ok(None)` when it did not certify.
fn run_attempt(
    scene: &Scene,
    cands: &SurfacePoints,
    a: [u32; 3],
    refine: &RefineConfig,
    cert_cfg: &CertifyConfig,
    stats: &mut UnitStats,
) -> crate::Result<Option<(Certificate, HandConfig)>> {
    let placement: Vec<_> = a.iter().map(|&i| cands.points[i as usize]).collect();
    let projected = project_placement(scene, &placement)?;
    let ik = solve_ik(scene, &projected, refine)?;
    if !(ik.constraints_hold && ik.position_error <= refine.ik_position_tolerance) {
        tracing::debug!("attempt {a:?}: IK failed");
        return Ok(None);
    }
    stats.ik_passed += 1;
    let b = solve_bilevel(scene, &ik.config, &ik.targets, refine)?;
    let mut why = Vec::new();
    for q in [b.config, ik.config] {
        let cert = certify(scene, &q, cert_cfg)?;
        if cert.certified {
            tracing::debug!("attempt {a:?}: certified");
            stats.certified += 1;
            return Ok(Some((cert, q)));
        }
        why.push(cert.failures.join("; "));
    }
    tracing::debug!(
        "attempt {a:?} not certified: q*: {}; q': {}",
        why[0],
        why[1]
    );
    Ok(None)
}

/// Runs one unit of `work`.
fn run_unit(work: &PoseWork, unit: u32, config: &GenConfig) -> UnitResult {
    let start = Instant::now();
    let n = config.unit_attempts;
    let lo = unit as usize * n;
    let hi = (lo + n).min(work.attempts.len());
    let scene = &work.scene;
    let cert_cfg = CertifyConfig::for_scene(scene);
    let mut stats = UnitStats::default();
    let mut grasps = Vec::new();
    for &a in &work.attempts[lo..hi] {
        stats.attempts += 1;
        match run_attempt(
            scene,
            &work.candidates,
            a,
            &config.refine,
            &cert_cfg,
            &mut stats,
        ) {
            Ok(Some((cert, q))) => {
                let g = DatasetGrasp {
                    cloud_id: work.plan.cloud_id,
                    object: work.plan.object.clone(),
                    rest_pose: work.plan.rest_pose,
                    assignment: a.map(|i| i as usize),
                    friction: cert_cfg.wrench.mu,
                    grasp: GraspRecord::from_certificate(scene, &q, &cert, 0.0),
                };
                match encode_grasp(&g, &work.plan.object_block) {
                    Ok(bytes) => grasps.push(String::from_utf8(bytes).expect("JSON is UTF-8")),
                    Err(e) => {
                        tracing::warn!("certified grasp not encodable: {e}");
                        stats.errors += 1;
                    }
                }
            }
            Ok(None) => {}
            Err(e) => {
                tracing::debug!("attempt {a:?} on cloud {}: {e}", work.plan.cloud_id);
                stats.errors += 1;
            }
        }
    }
    UnitResult {
        cloud_id: work.plan.cloud_id,
        unit,
        stats,
        seconds: start.elapsed().as_secs_f64(),
        grasps,
    }
}

/// Plans one pose (module docs, stage 1).
#[allow(clippy::too_many_arguments)]
fn plan_pose<'a>(
    config: &GenConfig,
    hand: &'a HandModel,
    object: &'a Object,
    pose_index: usize,
    pose: &crate::geometry::rest_pose::RestPose,
    cloud_id: u32,
    span: &HandSpan,
) -> crate::Result<PoseWork<'a>> {
    let start = Instant::now();
    let name = object.name.as_str();
    let scene = Scene::new(hand, object, pose.body_to_world);
    let sample_err = |e: crate::geometry::sample::SampleError| {
        crate::Error::Dataset(DatasetError::Invalid {
            path: PathBuf::from(&object.mesh.source),
            message: format!("sampling {name}: {e}"),
        })
    };
    let candidates = sample_candidates(
        object,
        &pose.body_to_world,
        config.points,
        config.table_margin,
        derive_seed(config.seed, "candidates", name, pose_index),
    )
    .map_err(sample_err)?;
    let cloud_points = sample_surface(
        object,
        &pose.body_to_world,
        config.cloud_points,
        derive_seed(config.seed, "cloud", name, pose_index),
    )
    .map_err(sample_err)?;
    let cloud = CloudRecord {
        cloud_id,
        object: name.to_string(),
        rest_pose: pose_index,
        points: cloud_points.points,
        normals: cloud_points.normals,
    };
    let (mut survivors, mut prune) = enumerate_triples(&candidates, span, &config.prune);
    let mut rng = ChaCha8Rng::seed_from_u64(derive_seed(config.seed, "order", name, pose_index));
    survivors.shuffle(&mut rng);
    let cert = CertifyConfig::for_scene(&scene);
    let qps = QpStage {
        prune: WrenchConfig {
            mu: config.prune.mu,
            ..WrenchConfig::dataset(scene.object_radius)
        },
        j_max: config.prune.j_max,
        certificate: cert.wrench,
        certificate_j: cert.wrench_tol.max_j,
    };
    let (attempts, qp_counts) = select_attempts(
        &survivors,
        &candidates,
        &scene.com_world,
        &qps,
        config.max_ik_per_pose,
    )?;
    drop(survivors);
    prune.add(&qp_counts);
    let units = attempts.len().div_ceil(config.unit_attempts) as u32;
    let plan = PosePlan {
        cloud_id,
        object: name.to_string(),
        rest_pose: pose_index,
        probability: pose.probability,
        object_block: ObjectRecord {
            name: name.to_string(),
            mesh: object.mesh.source.clone(),
            mesh_to_object: PoseRecord::from_iso(&object.mesh_to_body),
            pose: PoseRecord::from_iso(&pose.body_to_world),
        },
        candidates: candidates.len(),
        prune,
        attempts: attempts.len() as u64,
        units,
    };
    Ok(PoseWork {
        plan,
        scene,
        candidates,
        cloud,
        attempts,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// Generates the dataset (or one shard of it) to `opts.out`; see the module docs. Finished
/// units are journaled in `OUT.partial/`, so a rerun of a killed run resumes.
pub fn run(
    config: &GenConfig,
    hand: &HandModel,
    opts: &RunOptions,
    progress: &(dyn Fn(Progress) + Sync),
) -> crate::Result<GenReport> {
    let t0 = Instant::now();
    config.validate().map_err(|m| invalid(&opts.out, m))?;
    let names = canonical_objects(config)?;
    let record = config.record(&names, hand);
    probe_writable(&opts.out)?;
    let header = serde_json::json!({"config": record, "shard": opts.shard});
    let (journal, done) = Journal::open(&opts.out, &header)?;

    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(t) = opts.threads {
        builder = builder.num_threads(t.max(1));
    }
    let pool = builder
        .build()
        .map_err(|e| invalid(&opts.out, format!("cannot start worker threads: {e}")))?;
    let threads = pool.current_num_threads();

    let objects: Vec<Object> = pool.install(|| {
        use rayon::prelude::*;
        names
            .par_iter()
            .map(|n| Object::from_catalogue(n, config.ycb_dir.as_deref()))
            .collect::<Result<_, _>>()
    })?;
    let span = HandSpan::estimate(
        hand,
        config.span_samples,
        config.span_slack,
        derive_seed(config.seed, "span", &hand.name, 0),
    );
    let mut poses = Vec::new();
    for o in &objects {
        let rest = stable_rest_poses(&o.mesh, &o.com, &RestPoseConfig::default()).map_err(|e| {
            invalid(
                Path::new(&o.mesh.source),
                format!("rest poses of {}: {e}", o.name),
            )
        })?;
        let k = config.rest_poses.unwrap_or(usize::MAX).min(rest.len());
        for (i, p) in rest.into_iter().take(k).enumerate() {
            poses.push((o, i, p));
        }
    }
    let total_poses = poses.len();
    let mut work: Vec<PoseWork> = Vec::with_capacity(total_poses);
    for (cloud_id, (o, i, p)) in poses.iter().enumerate() {
        let w = pool.install(|| plan_pose(config, hand, o, *i, p, cloud_id as u32, &span))?;
        work.push(w);
        progress(Progress::Planned {
            done: cloud_id + 1,
            total: total_poses,
        });
    }
    let plan = Plan {
        config: record,
        seed: config.seed,
        max_grasps_per_pose: config.max_grasps_per_pose,
        poses: work.iter().map(|w| w.plan.clone()).collect(),
    };
    let plan_seconds = t0.elapsed().as_secs_f64();

    let keys = plan.unit_keys();
    let owned: Vec<UnitKey> = keys
        .iter()
        .enumerate()
        .filter(|(g, _)| opts.shard.is_none_or(|s| s.owns(*g)))
        .map(|(_, k)| *k)
        .collect();
    let mut have: BTreeMap<UnitKey, UnitResult> = BTreeMap::new();
    for r in done {
        let known = plan
            .poses
            .get(r.cloud_id as usize)
            .is_some_and(|p| r.unit < p.units);
        if !known {
            return Err(invalid(
                journal.dir(),
                format!(
                    "journal holds unit {} of cloud {}, which the plan lacks; delete {} to start afresh",
                    r.unit,
                    r.cloud_id,
                    journal.dir().display()
                ),
            ));
        }
        have.insert(r.key(), r);
    }
    let unit_len = |k: &UnitKey| -> u64 {
        let w = &work[k.0 as usize];
        let lo = k.1 as usize * config.unit_attempts;
        (w.attempts.len().min(lo + config.unit_attempts) - lo) as u64
    };
    let resumed: Vec<UnitKey> = owned
        .iter()
        .filter(|k| have.contains_key(k))
        .copied()
        .collect();
    let todo: Vec<UnitKey> = owned
        .iter()
        .filter(|k| !have.contains_key(k))
        .copied()
        .collect();
    progress(Progress::Start {
        total: owned.iter().map(unit_len).sum(),
        resumed: resumed.iter().map(unit_len).sum(),
    });

    // Workers take units in global order from a shared counter, so each pose's early units
    // finish first and a pose that reached its cap skips the rest (single process only: a
    // shard cannot see the other shards' units).
    let t_units = Instant::now();
    let next = AtomicUsize::new(0);
    let state = Mutex::new((have, 0usize, 0usize, None::<crate::Error>));
    let skip_allowed = opts.shard.is_none();
    pool.scope(|s| {
        for _ in 0..threads {
            s.spawn(|_| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(&key) = todo.get(i) else { break };
                {
                    let mut st = state.lock().expect("no worker panics holding the lock");
                    if st.3.is_some() {
                        break;
                    }
                    if skip_allowed && unit_is_redundant(&plan, &st.0, key) {
                        st.2 += 1;
                        drop(st);
                        progress(Progress::Unit {
                            attempts: unit_len(&key),
                            certified: 0,
                        });
                        continue;
                    }
                }
                let r = run_unit(&work[key.0 as usize], key.1, config);
                let recorded = journal.record(&r);
                let mut st = state.lock().expect("no worker panics holding the lock");
                if let Err(e) = recorded {
                    st.3.get_or_insert(e.into());
                    break;
                }
                progress(Progress::Unit {
                    attempts: r.stats.attempts,
                    certified: r.stats.certified,
                });
                st.1 += 1;
                st.0.insert(key, r);
            });
        }
    });
    let (have, units_run, units_skipped, error) = state
        .into_inner()
        .expect("no worker panics holding the lock");
    if let Some(e) = error {
        return Err(e);
    }
    let unit_seconds = t_units.elapsed().as_secs_f64();

    let clouds: Vec<CloudRecord> = work.iter().map(|w| w.cloud.clone()).collect();
    let outcomes: Vec<PoseOutcome> = match opts.shard {
        Some(shard) => {
            let mine: Vec<&UnitResult> = owned.iter().filter_map(|k| have.get(k)).collect();
            write_shard(&opts.out, &plan, shard, &clouds, &mine)?;
            plan.poses
                .iter()
                .map(|p| {
                    let mut stats = UnitStats::default();
                    let mut grasps = 0;
                    for r in mine.iter().filter(|r| r.cloud_id == p.cloud_id) {
                        stats.add(&r.stats);
                        grasps += r.grasps.len() as u64;
                    }
                    PoseOutcome {
                        cloud_id: p.cloud_id,
                        units_used: 0,
                        stats,
                        grasps,
                    }
                })
                .collect()
        }
        None => assemble(&plan, &clouds, &have, &opts.out)?,
    };
    journal.remove()?;

    let pose_seconds: Vec<Real> = work
        .iter()
        .map(|w| {
            w.seconds
                + have
                    .values()
                    .filter(|r| r.cloud_id == w.plan.cloud_id)
                    .map(|r| r.seconds)
                    .sum::<Real>()
        })
        .collect();
    Ok(GenReport {
        objects: summarise(&plan, &outcomes, &pose_seconds),
        out: opts.out.clone(),
        units_planned: keys.len(),
        units_run,
        units_resumed: resumed.len(),
        units_skipped,
        plan_seconds,
        unit_seconds,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

fn summarise(plan: &Plan, outcomes: &[PoseOutcome], pose_seconds: &[Real]) -> Vec<ObjectSummary> {
    let mut out: Vec<ObjectSummary> = Vec::new();
    for ((p, o), s) in plan.poses.iter().zip(outcomes).zip(pose_seconds) {
        let i = match out.iter().position(|x| x.name == p.object) {
            Some(i) => i,
            None => {
                out.push(ObjectSummary {
                    name: p.object.clone(),
                    ..Default::default()
                });
                out.len() - 1
            }
        };
        let e = &mut out[i];
        e.poses += 1;
        e.prune.add(&p.prune);
        e.ik.add(&o.stats);
        e.grasps += o.grasps;
        e.seconds += s;
    }
    out
}

/// Merges shard files into the dataset `out`, identical to a single-process run.
pub fn merge(shards: &[PathBuf], out: &Path) -> crate::Result<GenReport> {
    let t0 = Instant::now();
    probe_writable(out)?;
    let (plan, outcomes, units) = crate::dataset::units::merge_shards(shards, out)?;
    let pose_seconds: Vec<Real> = plan
        .poses
        .iter()
        .map(|p| {
            units
                .iter()
                .filter(|r| r.cloud_id == p.cloud_id)
                .map(|r| r.seconds)
                .sum()
        })
        .collect();
    Ok(GenReport {
        objects: summarise(&plan, &outcomes, &pose_seconds),
        out: out.to_path_buf(),
        units_planned: plan.unit_keys().len(),
        units_resumed: units.len(),
        seconds: t0.elapsed().as_secs_f64(),
        ..Default::default()
    })
}

/// The per-object table of a report: triples at each stage, IK, certified, grasps, time.
pub fn summary_table(report: &GenReport) -> String {
    let mut s = String::from(
        "object                 poses     triples    distance    friction        span   qp_tested     qp_pass     closing   ik_tried  ik_passed  certified  grasps    time_s\n",
    );
    let mut total = ObjectSummary {
        name: "total".into(),
        ..Default::default()
    };
    for o in &report.objects {
        s.push_str(&row(o));
        total.poses += o.poses;
        total.prune.add(&o.prune);
        total.ik.add(&o.ik);
        total.grasps += o.grasps;
        total.seconds += o.seconds;
    }
    s.push_str(&row(&total));
    s
}

fn row(o: &ObjectSummary) -> String {
    format!(
        "{:<22} {:>5} {:>11} {:>11} {:>11} {:>11} {:>11} {:>11} {:>11} {:>10} {:>10} {:>10} {:>7} {:>9.1}\n",
        o.name,
        o.poses,
        o.prune.enumerated,
        o.prune.distance,
        o.prune.friction,
        o.prune.span,
        o.prune.qp_tested,
        o.prune.qp,
        o.prune.closing,
        o.ik.attempts,
        o.ik.ik_passed,
        o.ik.certified,
        o.grasps,
        o.seconds
    )
}
