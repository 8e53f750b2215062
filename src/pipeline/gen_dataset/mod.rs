//! `gen_dataset`: the certified grasp dataset of paper §3.3.1, generated in parallel,
//! deterministically, resumably and in shards.
//!
//! # Stages
//! For each object and each of its rest poses (most probable first, up to `rest_poses`):
//! 1. **Plan** (every process computes it identically):
//!    - the candidate set
//!      ([`sample_candidates`](crate::dataset::candidates::sample_candidates): `points`
//!      surface points, those within `table_margin` of the table left out, and those whose
//!      contact patch widened by `patch_slack` has an unstable normal, an edge or a rim
//!      ([`stable_candidates`](crate::dataset::candidates::stable_candidates));
//!    - the network-input clouds: the complete cloud
//!      ([`complete_cloud`](crate::geometry::camera::complete_cloud), `cloud_points` points,
//!      the face on the table left out, as `infer` observes a mesh) and `views` camera views
//!      ([`render`](crate::geometry::camera::render), at most `cloud_points` points each);
//!      complete clouds take ids 0, 1, … by pose, views the ids after all of them;
//!    - all C(N, 3) triples through the pruning stages 1–4 of [`crate::dataset::triples`];
//!    - the survivors shuffled by a seed derived from (seed, object, rest pose), so that a
//!      cap takes an unbiased sample of them;
//!    - each survivor contributing its in-span assignments (thumb, index, middle) as IK
//!      attempts, the list cut at `screen × max_ik_per_pose` and into units of
//!      `screen × unit_attempts`.
//! 2. **Units** (in parallel on a rayon pool; [`crate::dataset::units`]): each planned attempt
//!    is projected onto the surface
//!    ([`project_placement`](crate::optimisation::project_placement)) and screened by IK's
//!    reach phase ([`reach`](crate::optimisation::reach)); the `unit_attempts` with the best
//!    reach score, in plan order, are
//!    - solved by IK's second phase over the wrist seeds' basins
//!      ([`Reach::finish`](crate::optimisation::Reach::finish));
//!    - if IK reached its targets with the constraints holding, refined by the bilevel step
//!      of Eq. (6) ([`solve_bilevel`](crate::optimisation::solve_bilevel));
//!    - certified from the final configuration alone
//!      ([`certify`](crate::grasp::certify::certify)), falling back to the IK configuration
//!      when q* does not certify;
//!    - if certified, followed by a flood of up to `neighbours` neighbouring assignments
//!      (one finger of a certified assignment moved to a nearby candidate, passing stages
//!      1–4; [`crate::dataset::neighbours`]), each solved by IK from the configuration it
//!      was reached from ([`reach_from`](crate::optimisation::reach_from)), then refined and
//!      certified in the same way. A neighbour belongs to one planned attempt (the nearest)
//!      and is never planned itself, so no assignment is tried twice, in any unit or shard.
//!      With neighbours, a unit stops once it holds `max_grasps_per_pose` grasps.
//!
//!    Certified grasps are kept as `/grasps` messages, each neighbour after the grasp it
//!    was reached from.
//! 3. **Assembly**: units in order, at most `max_grasps_per_pose` grasps per pose, into one
//!    MCAP file ([`crate::dataset::units::assemble`]).
//!
//! # Objects
//! [`ObjectSource`]s: catalogue objects, seeded procedural shapes
//! ([`crate::geometry::procedural`], `procedural:N`, their meshes also written as OBJ files
//! into [`meshes_dir`], by a run and by [`merge`]) and the mesh files of `mesh_dir`, loaded and checked as
//! `infer --mesh` loads a mesh. Names must be unique: they seed the samplers.
//!
//! # Determinism
//! The output is a function of the configuration and the seed only. Sampling seeds are
//! derived from (seed, object name, rest pose) by [`crate::seed::named_seed`], so an
//! object's data do not depend on which other objects are in the run. The unit
//! decomposition is fixed before any work starts, IK and certification are deterministic,
//! units are assembled in key order, and timings stay out of the file (`seconds` is 0 in
//! every grasp). The thread count and the sharding change only the wall time.
//!
//! # Memory
//! What a run holds is the plan, every pose's clouds (written at the end), and the scenes of
//! the poses in flight: a pose's scene is dropped after its last unit, its object's solver
//! grid after the object's last unit, and each unit's grasps once journaled.
//!
//! # Files
//! [`config`] holds the configuration and its checks, `plan` stage 1, `schedule` stages 2
//! and 3 (the pool, the journal, shards and the writer), [`report`] the summary.

pub mod config;
mod plan;
pub mod report;
mod schedule;

pub use config::{GenConfig, ObjectSource, Preset, RunOptions};
pub use report::{summary_table, GenReport, ObjectSummary, UnitFailure};
pub use schedule::Progress;

/// The most camera views per rest pose `gen_dataset` renders.
pub const MAX_VIEWS: usize = 256;

use crate::dataset::units::Journal;
use crate::dataset::DatasetError;
use crate::geometry::mesh_io::save_obj;
use crate::geometry::procedural::{procedural_shape, ProceduralShape};
use crate::hand::HandModel;
use crate::math::Real;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Generates the dataset (or one shard of it) to `opts.out`; see the module docs. Finished
/// units are journaled in `OUT.partial/`, so a rerun of a killed run resumes.
///
/// A unit that panics does not stop the others: it is logged and listed in
/// [`GenReport::units_failed`], the other units finish and are journaled, and no output is
/// written (the journal stays, so rerunning the same call runs only the missing units).
pub fn run(
    config: &GenConfig,
    hand: &HandModel,
    opts: &RunOptions,
    progress: &(dyn Fn(Progress) + Sync),
) -> crate::Result<GenReport> {
    run_inner(config, hand, opts, progress, None)
}

/// [`run`] with the unit of global index `fail_unit` (in plan order) made to panic: the test
/// hook for a failing unit.
#[doc(hidden)]
pub fn run_with_failing_unit(
    config: &GenConfig,
    hand: &HandModel,
    opts: &RunOptions,
    progress: &(dyn Fn(Progress) + Sync),
    fail_unit: usize,
) -> crate::Result<GenReport> {
    run_inner(config, hand, opts, progress, Some(fail_unit))
}

fn run_inner(
    config: &GenConfig,
    hand: &HandModel,
    opts: &RunOptions,
    progress: &(dyn Fn(Progress) + Sync),
    fail_unit: Option<usize>,
) -> crate::Result<GenReport> {
    let t0 = Instant::now();
    config.validate().map_err(|error| DatasetError::Config {
        path: opts.out.clone(),
        error,
    })?;
    let sources = config.object_sources(&opts.out)?;
    let record = config.record(&sources, hand);
    schedule::probe_writable(&opts.out)?;
    let header = serde_json::json!({"config": record, "shard": opts.shard});
    let (journal, journaled) = Journal::open(&opts.out, &header)?;
    let pool = schedule::pool(opts)?;
    let objects = plan::load_objects(config, &sources, &pool)?;
    let (work, plan) = plan::plan_poses(config, hand, &objects, record, &pool, progress)?;
    let plan_seconds = t0.elapsed().as_secs_f64();

    let units = schedule::run_units(
        config, &work, &plan, &journal, journaled, opts.shard, &pool, progress, fail_unit,
    )?;
    if !units.failed.is_empty() {
        let units_failed = units
            .failed
            .iter()
            .map(|(key, message)| {
                let p = &work[key.0 as usize].plan;
                UnitFailure {
                    object: p.object.clone(),
                    rest_pose: p.rest_pose,
                    cloud_id: p.cloud_id,
                    unit: key.1,
                    message: message.clone(),
                }
            })
            .collect();
        return Ok(GenReport {
            out: opts.out.clone(),
            units_planned: plan.unit_keys().len(),
            units_run: units.run,
            units_resumed: units.resumed,
            units_skipped: units.skipped,
            units_failed,
            plan_seconds,
            unit_seconds: units.seconds,
            seconds: t0.elapsed().as_secs_f64(),
            ..Default::default()
        });
    }
    let procedural: Vec<(u64, usize)> = sources
        .iter()
        .filter_map(|s| match s {
            ObjectSource::Procedural { seed, index } => Some((*seed, *index)),
            _ => None,
        })
        .collect();
    write_procedural_meshes(&opts.out, &procedural)?;
    let outcomes = schedule::write_output(&opts.out, opts.shard, &plan, &work, &units)?;
    journal.remove()?;

    let pose_seconds: Vec<Real> = work
        .iter()
        .map(|w| {
            w.seconds
                + units
                    .done
                    .values()
                    .filter(|r| r.cloud_id == w.plan.cloud_id)
                    .map(|r| r.seconds)
                    .sum::<Real>()
        })
        .collect();
    Ok(GenReport {
        objects: report::summarise(&plan, &outcomes, &pose_seconds),
        out: opts.out.clone(),
        units_planned: plan.unit_keys().len(),
        units_run: units.run,
        units_resumed: units.resumed,
        units_skipped: units.skipped,
        units_failed: Vec::new(),
        plan_seconds,
        unit_seconds: units.seconds,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// The folder beside `out` that holds the OBJ files of a run's procedural shapes:
/// `dataset.mcap` → `dataset.meshes/`.
pub fn meshes_dir(out: &Path) -> PathBuf {
    out.with_extension("meshes")
}

/// Writes each procedural shape of `sources` as `NAME.obj` into [`meshes_dir`]`(out)`,
/// atomically, so that tools without this crate can load the shapes the records name
/// `procedural:SEED:INDEX`. Writes nothing (no folder) for a run without procedural shapes.
fn write_procedural_meshes(out: &Path, sources: &[(u64, usize)]) -> crate::Result<()> {
    if sources.is_empty() {
        return Ok(());
    }
    let dir = meshes_dir(out);
    std::fs::create_dir_all(&dir).map_err(|source| DatasetError::Io {
        path: dir.clone(),
        source,
    })?;
    for &(seed, index) in sources {
        let shape = procedural_shape(seed, index);
        save_obj(&shape.mesh, &dir.join(format!("{}.obj", shape.name)))?;
    }
    Ok(())
}

/// Merges shard files into the dataset `out`, identical to a single-process run.
pub fn merge(shards: &[PathBuf], out: &Path) -> crate::Result<GenReport> {
    let t0 = Instant::now();
    schedule::probe_writable(out)?;
    let (plan, outcomes, units) = crate::dataset::units::merge_shards(shards, out)?;
    // The shards' records name their procedural shapes; the merged dataset gets their files.
    let procedural: Vec<(u64, usize)> = plan.config["object_sources"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|o| ProceduralShape::parse_source(o["mesh"].as_str()?))
        .collect();
    write_procedural_meshes(out, &procedural)?;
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
        objects: report::summarise(&plan, &outcomes, &pose_seconds),
        out: out.to_path_buf(),
        units_planned: plan.unit_keys().len(),
        units_resumed: units.len(),
        seconds: t0.elapsed().as_secs_f64(),
        ..Default::default()
    })
}
