//! Stages 2 and 3: the units run on a rayon pool, journaled for resume, then assembled into
//! the dataset or written as a shard file.
//!
//! Workers take units in global order from a shared counter, so each pose's early units
//! finish first and a pose that reached its cap skips the rest (single process only: a shard
//! cannot see the other shards' units).

use super::config::{GenConfig, RunOptions};
use super::plan::PoseWork;
use crate::dataset::neighbours::Neighbours;
use crate::dataset::records::{encode_grasp, CloudRecord, DatasetGrasp};
use crate::dataset::triples::{assignment_survives, candidate_j};
use crate::dataset::units::{
    assemble, unit_is_redundant, write_shard, Journal, Plan, PoseOutcome, Shard, UnitKey,
    UnitResult, UnitStats,
};
use crate::dataset::DatasetError;
use crate::grasp::certify::{certify, Certificate, CertifyConfig};
use crate::grasp::json::GraspRecord;
use crate::grasp::Scene;
use crate::hand::HandConfig;
use crate::optimisation::{
    best_by_score, project_placement, reach_from, reach_placement, solve_bilevel, Reach,
    RefineConfig,
};
use crate::wrench::dense::DenseWrenchQp;
use std::collections::BTreeMap;
use std::ops::ControlFlow;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, MutexGuard, PoisonError};
use std::time::Instant;

/// Progress reports of [`super::run`].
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
        /// Grasps it certified (neighbours included).
        certified: u64,
    },
}

/// Fails unless a file can be created beside `out` (before any work starts).
pub(super) fn probe_writable(out: &Path) -> crate::Result<()> {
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

/// The worker pool of `opts.threads` threads.
pub(super) fn pool(opts: &RunOptions) -> crate::Result<rayon::ThreadPool> {
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(t) = opts.threads {
        builder = builder.num_threads(t.max(1));
    }
    builder.build().map_err(|e| {
        DatasetError::Invalid {
            path: opts.out.clone(),
            message: format!("cannot start worker threads: {e}"),
        }
        .into()
    })
}

/// What the workers share, behind one lock.
struct WorkerState {
    /// Finished units: loaded from the journal, then those run here.
    done: BTreeMap<UnitKey, UnitResult>,
    /// Units run by this process.
    run: usize,
    /// Units skipped because their pose already held its cap of grasps.
    skipped: usize,
    /// The first error that concerns every unit (the journal cannot be written); the
    /// workers stop once it is set.
    error: Option<crate::Error>,
    /// Units that panicked: reported, not journaled, the other units go on.
    failed: Vec<(UnitKey, String)>,
}

/// The shared state, also after a worker panicked while holding it: every update under the
/// lock is a single insert or increment, so the state is consistent either way.
fn lock(state: &Mutex<WorkerState>) -> MutexGuard<'_, WorkerState> {
    state.lock().unwrap_or_else(PoisonError::into_inner)
}

/// The text of a panic payload.
fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".into())
}

/// The units of this process after [`run_units`].
pub(super) struct UnitsDone {
    /// The units this process owns, in global order.
    pub owned: Vec<UnitKey>,
    /// Every finished unit.
    pub done: BTreeMap<UnitKey, UnitResult>,
    /// Units run here.
    pub run: usize,
    /// Owned units loaded from the journal.
    pub resumed: usize,
    /// Units skipped (pose cap reached).
    pub skipped: usize,
    /// Units that failed, with why, in key order.
    pub failed: Vec<(UnitKey, String)>,
    /// Wall time of the units, seconds.
    pub seconds: f64,
}

/// Runs the units of `plan` that `shard` owns and the journal lacks (stage 2).
#[allow(clippy::too_many_arguments)]
pub(super) fn run_units(
    config: &GenConfig,
    work: &[PoseWork],
    plan: &Plan,
    journal: &Journal,
    journaled: Vec<UnitResult>,
    shard: Option<Shard>,
    pool: &rayon::ThreadPool,
    progress: &(dyn Fn(Progress) + Sync),
    fail_unit: Option<usize>,
) -> crate::Result<UnitsDone> {
    let owned: Vec<UnitKey> = plan
        .unit_keys()
        .into_iter()
        .enumerate()
        .filter(|(g, _)| shard.is_none_or(|s| s.owns(*g)))
        .map(|(_, k)| k)
        .collect();
    let mut done: BTreeMap<UnitKey, UnitResult> = BTreeMap::new();
    for mut r in journaled {
        let known = plan
            .poses
            .get(r.cloud_id as usize)
            .is_some_and(|p| r.unit < p.units);
        if !known {
            return Err(DatasetError::Invalid {
                path: journal.dir().to_path_buf(),
                message: format!(
                    "journal holds unit {} of cloud {}, which the plan lacks; delete {} to start afresh",
                    r.unit,
                    r.cloud_id,
                    journal.dir().display()
                ),
            }
            .into());
        }
        r.spill(journal);
        done.insert(r.key(), r);
    }
    let unit_len = |k: &UnitKey| -> u64 {
        let w = &work[k.0 as usize];
        let lo = k.1 as usize * config.unit_span();
        (w.attempts.len().min(lo + config.unit_span()) - lo) as u64
    };
    let (resumed, todo): (Vec<UnitKey>, Vec<UnitKey>) =
        owned.iter().copied().partition(|k| done.contains_key(k));
    progress(Progress::Start {
        total: owned.iter().map(unit_len).sum(),
        resumed: resumed.iter().map(unit_len).sum(),
    });

    // Units left per pose and per object: a pose's scene, then its object's solver grid,
    // are dropped after their last unit, so that memory follows the poses in flight rather
    // than the whole plan. An object's poses are consecutive; it is counted under its first
    // pose's index. Nothing needs dropping up front: planning holds no scene and builds no
    // grid.
    let mut object_of: Vec<usize> = Vec::with_capacity(work.len());
    for (c, w) in work.iter().enumerate() {
        let same = c > 0 && std::ptr::eq(work[c - 1].object, w.object);
        object_of.push(if same { object_of[c - 1] } else { c });
    }
    let pose_left: Vec<AtomicUsize> = work.iter().map(|_| AtomicUsize::new(0)).collect();
    let object_left: Vec<AtomicUsize> = work.iter().map(|_| AtomicUsize::new(0)).collect();
    for k in &todo {
        let c = k.0 as usize;
        pose_left[c].fetch_add(1, Ordering::Relaxed);
        object_left[object_of[c]].fetch_add(1, Ordering::Relaxed);
    }
    let unit_over = |key: UnitKey| {
        let c = key.0 as usize;
        if pose_left[c].fetch_sub(1, Ordering::AcqRel) == 1 {
            work[c].release_scene();
        }
        if object_left[object_of[c]].fetch_sub(1, Ordering::AcqRel) == 1 {
            work[c].object.release_solver_grid();
        }
    };

    let start = Instant::now();
    let next = AtomicUsize::new(0);
    let state = Mutex::new(WorkerState {
        done,
        run: 0,
        skipped: 0,
        error: None,
        failed: Vec::new(),
    });
    let fail_key = fail_unit.and_then(|g| plan.unit_keys().get(g).copied());
    let skip_allowed = shard.is_none();
    let threads = pool.current_num_threads();
    pool.scope(|s| {
        for _ in 0..threads {
            s.spawn(|_| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(&key) = todo.get(i) else { break };
                {
                    let mut st = lock(&state);
                    if st.error.is_some() {
                        break;
                    }
                    if skip_allowed && unit_is_redundant(plan, &st.done, key) {
                        st.skipped += 1;
                        drop(st);
                        unit_over(key);
                        progress(Progress::Unit {
                            attempts: unit_len(&key),
                            certified: 0,
                        });
                        continue;
                    }
                }
                let ran = catch_unwind(AssertUnwindSafe(|| {
                    if fail_key == Some(key) {
                        panic!("injected fault (test hook)");
                    }
                    run_unit(&work[key.0 as usize], key.1, config)
                }));
                let mut r = match ran {
                    Ok(r) => r,
                    Err(payload) => {
                        let why = panic_message(payload.as_ref());
                        let w = &work[key.0 as usize];
                        tracing::error!(
                            "unit {} of {} rest pose {} (cloud {}) failed: {why}; the other units go on",
                            key.1,
                            w.plan.object,
                            w.plan.rest_pose,
                            key.0
                        );
                        lock(&state).failed.push((key, why));
                        unit_over(key);
                        progress(Progress::Unit {
                            attempts: unit_len(&key),
                            certified: 0,
                        });
                        continue;
                    }
                };
                let recorded = journal.record(&r);
                if recorded.is_ok() {
                    r.spill(journal);
                }
                let mut st = lock(&state);
                if let Err(e) = recorded {
                    st.error.get_or_insert(e.into());
                    break;
                }
                progress(Progress::Unit {
                    attempts: r.stats.screened,
                    certified: r.grasp_count() as u64,
                });
                st.run += 1;
                st.done.insert(key, r);
                drop(st);
                unit_over(key);
            });
        }
    });
    let mut state = state.into_inner().unwrap_or_else(PoisonError::into_inner);
    if let Some(e) = state.error {
        return Err(e);
    }
    state.failed.sort_by_key(|f| f.0);
    Ok(UnitsDone {
        owned,
        done: state.done,
        run: state.run,
        resumed: resumed.len(),
        skipped: state.skipped,
        failed: state.failed,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// Writes the output (stage 3): the assembled dataset, or with `shard` the shard file of the
/// owned units. Returns the per-pose outcomes (for a shard: over all its owned units).
pub(super) fn write_output(
    out: &Path,
    shard: Option<Shard>,
    plan: &Plan,
    work: &[PoseWork],
    units: &UnitsDone,
) -> crate::Result<Vec<PoseOutcome>> {
    let clouds: Vec<&CloudRecord> = work
        .iter()
        .flat_map(|w| std::iter::once(&w.cloud).chain(&w.views))
        .collect();
    let Some(shard) = shard else {
        return Ok(assemble(plan, &clouds, &units.done, out)?);
    };
    let mine: Vec<&UnitResult> = units
        .owned
        .iter()
        .filter_map(|k| units.done.get(k))
        .collect();
    write_shard(out, plan, shard, &clouds, &mine)?;
    Ok(plan
        .poses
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
        .collect())
}

/// The full IK of one screened attempt, the bilevel step and the certificate (module docs
/// of [`super`], stage 2): the certificate and its configuration, or `Ok(None)` when it did
/// not certify.
fn run_attempt(
    scene: &Scene,
    a: [u32; 3],
    reach: Reach,
    refine: &RefineConfig,
    cert_cfg: &CertifyConfig,
    stats: &mut UnitStats,
) -> crate::Result<Option<(Certificate, HandConfig)>> {
    let ik = reach.finish(scene, refine)?;
    if !(ik.constraints_hold() && ik.position_error <= refine.ik_position_tolerance) {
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
        why.push(cert.failure_summary());
    }
    tracing::debug!(
        "attempt {a:?} not certified: q*: {}; q': {}",
        why[0],
        why[1]
    );
    Ok(None)
}

/// Runs one unit of `work`: its `screen × unit_attempts` planned attempts screened by
/// [`crate::optimisation::reach_placement`], the best `unit_attempts` by reach score
/// ([`best_by_score`]: ties by plan order) given the full IK, in plan order. Each that
/// certifies is followed by its flood of up to `config.neighbours` neighbours
/// ([`Neighbours::flood`]), each warm-started from the configuration it was reached from
/// ([`reach_from`]).
fn run_unit(work: &PoseWork, unit: u32, config: &GenConfig) -> UnitResult {
    let start = Instant::now();
    let n = config.unit_span();
    let lo = unit as usize * n;
    let hi = (lo + n).min(work.attempts.len());
    let scene = &*work.scene();
    let cert_cfg = CertifyConfig::for_scene(scene).with_options(&config.refine.certificate);
    let mut stats = UnitStats::default();
    let placement = |a: [u32; 3]| -> Vec<_> {
        a.iter()
            .map(|&i| work.candidates.points[i as usize])
            .collect()
    };
    let mut screened = Vec::new();
    for (index, &a) in work.attempts.iter().enumerate().take(hi).skip(lo) {
        stats.screened += 1;
        match reach_placement(scene, &placement(a), &config.refine) {
            Ok(r) => screened.push((index, a, r)),
            Err(e) => {
                tracing::debug!("attempt {a:?} on cloud {}: {e}", work.plan.cloud_id);
                stats.errors += 1;
            }
        }
    }
    let scores: Vec<_> = screened.iter().map(|(_, _, r)| r.score()).collect();
    let keep = best_by_score(&scores, config.unit_attempts);
    let mut grasps = Vec::new();
    // Appends the record to `grasps`; returns how many the unit holds.
    let keep_grasp = |a: [u32; 3],
                      cert: &Certificate,
                      q: &HandConfig,
                      stats: &mut UnitStats,
                      grasps: &mut Vec<String>| {
        let g = DatasetGrasp {
            cloud_id: work.plan.cloud_id,
            view_clouds: work.plan.view_clouds.clone(),
            object: work.plan.object.clone(),
            rest_pose: work.plan.rest_pose,
            assignment: a.map(|i| i as usize),
            friction: cert_cfg.wrench.mu,
            grasp: GraspRecord::from_certificate(scene, q, cert, 0.0),
        };
        match encode_grasp(&g, &work.plan.object_block) {
            Ok(bytes) => grasps.push(String::from_utf8(bytes).expect("JSON is UTF-8")),
            Err(e) => {
                tracing::warn!("certified grasp not encodable: {e}");
                stats.errors += 1;
            }
        }
        grasps.len()
    };
    // With neighbours, a unit stops once it holds the pose's cap: assembly takes a pose's
    // grasps in unit order up to the cap, so none after that could be written.
    let capped =
        |n: usize| config.neighbours > 0 && config.max_grasps_per_pose.is_some_and(|m| n >= m);
    // Built at the first certified attempt: most units of a hard pose certify none.
    let mut neighbours: Option<(Neighbours, DenseWrenchQp)> = None;
    for (_, (index, a, reach)) in screened
        .into_iter()
        .enumerate()
        .filter(|(k, _)| keep.binary_search(k).is_ok())
    {
        stats.attempts += 1;
        let q = match run_attempt(scene, a, reach, &config.refine, &cert_cfg, &mut stats) {
            Ok(Some((cert, q))) => {
                if capped(keep_grasp(a, &cert, &q, &mut stats, &mut grasps)) {
                    break;
                }
                q
            }
            Ok(None) => continue,
            Err(e) => {
                tracing::debug!("attempt {a:?} on cloud {}: {e}", work.plan.cloud_id);
                stats.errors += 1;
                continue;
            }
        };
        if config.neighbours == 0 {
            continue;
        }
        let (index_of, qp) = match &mut neighbours {
            Some(n) => n,
            None => match DenseWrenchQp::new(3, work.qps.prune) {
                Ok(qp) => {
                    neighbours.insert((Neighbours::new(&work.candidates, &work.attempts), qp))
                }
                Err(e) => {
                    tracing::warn!("neighbours of cloud {}: {e}", work.plan.cloud_id);
                    stats.errors += 1;
                    continue;
                }
            },
        };
        // Stages 1–4, as for a planned attempt.
        let admit = |n: [u32; 3]| {
            assignment_survives(&work.candidates, &work.span, &config.prune, n)
                && candidate_j(qp, &work.candidates, n, &scene.com_world) <= work.qps.j_max
        };
        index_of.flood(index, q, config.neighbours, admit, |nb, from| {
            stats.neighbours += 1;
            let mut scratch = UnitStats::default();
            let outcome = project_placement(scene, &placement(nb))
                .and_then(|p| reach_from(scene, &p, &config.refine, from))
                .map_err(crate::Error::from)
                .and_then(|r| run_attempt(scene, nb, r, &config.refine, &cert_cfg, &mut scratch));
            match outcome {
                Ok(Some((cert, qn))) => {
                    stats.neighbours_certified += 1;
                    if capped(keep_grasp(nb, &cert, &qn, &mut stats, &mut grasps)) {
                        return ControlFlow::Break(());
                    }
                    ControlFlow::Continue(Some(qn))
                }
                Ok(None) => ControlFlow::Continue(None),
                Err(e) => {
                    tracing::debug!("neighbour {nb:?} on cloud {}: {e}", work.plan.cloud_id);
                    stats.errors += 1;
                    ControlFlow::Continue(None)
                }
            }
        });
        if capped(grasps.len()) {
            break;
        }
    }
    UnitResult {
        cloud_id: work.plan.cloud_id,
        unit,
        stats,
        seconds: start.elapsed().as_secs_f64(),
        grasps,
        spilled: None,
    }
}
