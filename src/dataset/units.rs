//! Work units: the fixed decomposition of the IK work, the resume journal, shard files, and
//! the assembly of the final file.
//!
//! # Decomposition
//! Each (object, rest pose), identified by its `cloud_id`, has an ordered list of IK attempts
//! (assigned triples, see [`crate::pipeline::gen_dataset`]) cut into units of a fixed number
//! of attempts. A unit is keyed by (`cloud_id`, `unit`); the global order is by `cloud_id`,
//! then `unit`. Nothing in the decomposition depends on the thread count or the shard.
//!
//! # Shards
//! `--shard K/N` (0 ≤ K < N) owns the units whose global index g has g mod N = K: round
//! robin, so every shard gets a share of every object. A shard writes a shard file: an MCAP
//! with the shard's `/meta` (configuration and plan), every `/clouds` message, and one
//! `/units` message per owned unit. [`merge_shards`] checks that the shards share one plan
//! and cover 0..N once each, then assembles exactly as a single process would.
//!
//! # Resume
//! Finished units are journaled in `OUT.partial/`, one JSON file per unit, each written to a
//! temporary file and renamed, beside a `header.json` holding the configuration; a rerun with
//! the same configuration loads them and runs only the others. Grasp messages are stored as
//! their exact JSON bytes, so a resumed run writes the same bytes as an uninterrupted one.
//! Once journaled, a unit's grasps leave memory ([`UnitResult::spill`]); assembly reads them
//! back one unit at a time, so a run holds its counts, not its 10⁵ grasps.
//!
//! # Assembly
//! For each pose in order, units are taken in order and their grasps appended; with a cap
//! of M grasps per pose, assembly stops at the unit that reaches M and truncates to M. The
//! counts in `/meta` are summed over the units taken, so they do not depend on which later
//! units happened to run.

use super::records::CloudRecord;
use super::triples::PruneCounts;
use super::{DatasetError, DatasetWriter};
use crate::grasp::json::ObjectRecord;
use crate::math::Real;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Topic of a shard file's unit results.
pub const UNITS_TOPIC: &str = "/units";
/// `schema` of a shard file's `/meta`.
pub const SHARD_SCHEMA: &str = "dexgrasp.dataset-shard/1";
/// `schema` of a journal's `header.json`.
const JOURNAL_SCHEMA: &str = "dexgrasp.dataset-journal/1";

/// A unit's key: (cloud id, unit index within that pose).
pub type UnitKey = (u32, u32);

/// Counts of one unit's IK attempts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct UnitStats {
    /// Assigned triples screened by IK's phase 1 ([`crate::optimisation::reach`]); equal to
    /// `attempts` without screening.
    #[serde(default)]
    pub screened: u64,
    /// Assigned triples given to the full IK.
    pub attempts: u64,
    /// IK reached the targets with the band, clearance and limit constraints holding.
    pub ik_passed: u64,
    /// `certify` passed (after the bilevel step).
    pub certified: u64,
    /// Attempts whose refinement returned an error (counted, not fatal).
    pub errors: u64,
    /// Neighbours of certified attempts given the warm-started IK
    /// ([`crate::dataset::neighbours`]); not counted in `attempts`. Both neighbour counts
    /// are left out of records when 0, so runs without neighbours keep their bytes.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub neighbours: u64,
    /// Of those, certified; not counted in `certified`.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub neighbours_certified: u64,
}

/// Serde's `skip_serializing_if` for counts and options left out of records when 0.
pub(crate) fn is_zero<T: Default + PartialEq>(n: &T) -> bool {
    *n == T::default()
}

impl UnitStats {
    /// Adds `o` to `self`.
    pub fn add(&mut self, o: &UnitStats) {
        self.screened += o.screened;
        self.attempts += o.attempts;
        self.ik_passed += o.ik_passed;
        self.certified += o.certified;
        self.errors += o.errors;
        self.neighbours += o.neighbours;
        self.neighbours_certified += o.neighbours_certified;
    }
}

/// A finished unit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnitResult {
    /// The pose's cloud id.
    pub cloud_id: u32,
    /// Unit index within the pose.
    pub unit: u32,
    /// Counts.
    pub stats: UnitStats,
    /// Wall time of the unit, seconds (reported, never written to the dataset).
    pub seconds: Real,
    /// The certified grasps' `/grasps` messages, exact JSON, in attempt order; empty once
    /// [`UnitResult::spill`]ed.
    pub grasps: Vec<String>,
    /// When the grasps live only in the unit's journal file: how many, and the file.
    #[serde(skip)]
    pub spilled: Option<(usize, PathBuf)>,
}

impl UnitResult {
    /// The unit's key.
    pub fn key(&self) -> UnitKey {
        (self.cloud_id, self.unit)
    }

    /// Number of grasps, held or spilled.
    pub fn grasp_count(&self) -> usize {
        self.spilled.as_ref().map_or(self.grasps.len(), |s| s.0)
    }

    /// Drops the grasps from memory, leaving them in `journal`'s file for this unit (which
    /// [`Journal::record`] wrote): a big run holds ~3 kB per grasp otherwise, 10⁵ grasps in
    /// all. [`UnitResult::loaded`] reads them back.
    pub fn spill(&mut self, journal: &Journal) {
        if self.spilled.is_none() {
            let path = journal.unit_path(self.key());
            self.spilled = Some((self.grasps.len(), path));
            self.grasps = Vec::new();
        }
    }

    /// The unit with its grasps in memory: itself, or its journal file read back.
    pub fn loaded(&self) -> Result<std::borrow::Cow<'_, UnitResult>, DatasetError> {
        let Some((count, path)) = &self.spilled else {
            return Ok(std::borrow::Cow::Borrowed(self));
        };
        let text = std::fs::read(path).map_err(io_err(path))?;
        let r: UnitResult = serde_json::from_slice(&text)
            .ok()
            .filter(|r: &UnitResult| r.key() == self.key() && r.grasps.len() == *count)
            .ok_or_else(|| DatasetError::Invalid {
                path: path.clone(),
                message: format!(
                    "journal file changed during the run (unit {} of cloud {} should hold {count} \
                     grasps); rerun the same command",
                    self.unit, self.cloud_id
                ),
            })?;
        Ok(std::borrow::Cow::Owned(r))
    }
}

/// One (object, rest pose) of the plan: what every process computes identically before IK.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PosePlan {
    /// Cloud id (index in the plan).
    pub cloud_id: u32,
    /// Catalogue name.
    pub object: String,
    /// Rest pose index, most probable first.
    pub rest_pose: usize,
    /// Probability of the rest pose.
    pub probability: Real,
    /// The spec's object block with this rest pose's world pose.
    pub object_block: ObjectRecord,
    /// Ids of this pose's camera-view clouds (the complete cloud is `cloud_id`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub view_clouds: Vec<u32>,
    /// Candidate points kept (above the table margin, on a stable patch).
    pub candidates: usize,
    /// Candidates above the table margin dropped for an unstable patch (an edge or a rim).
    #[serde(default)]
    pub unstable: usize,
    /// Stage 1–4 counts.
    pub prune: PruneCounts,
    /// IK attempts planned (after the cap).
    pub attempts: u64,
    /// Units the attempts are cut into.
    pub units: u32,
}

/// The whole plan: the configuration record and every pose.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// The generator's configuration (everything the output depends on).
    pub config: serde_json::Value,
    /// The seed.
    pub seed: u64,
    /// Grasps kept per pose at most (`None`: all).
    pub max_grasps_per_pose: Option<usize>,
    /// The poses, by cloud id.
    pub poses: Vec<PosePlan>,
}

impl Plan {
    /// Every unit key in global order.
    pub fn unit_keys(&self) -> Vec<UnitKey> {
        self.poses
            .iter()
            .flat_map(|p| (0..p.units).map(move |u| (p.cloud_id, u)))
            .collect()
    }
}

/// A share of the work: shard `index` of `count` (0 ≤ index < count).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// K, from 0.
    pub index: u32,
    /// N.
    pub count: u32,
}

impl Shard {
    /// Parses `K/N` with 0 ≤ K < N.
    pub fn parse(text: &str) -> Result<Shard, super::ConfigError> {
        let bad = || super::ConfigError::Shard(text.to_string());
        let (k, n) = text.split_once('/').ok_or_else(bad)?;
        let index: u32 = k.trim().parse().map_err(|_| bad())?;
        let count: u32 = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    /// True when this shard owns the unit at global index `g`.
    pub fn owns(&self, g: usize) -> bool {
        g % self.count as usize == self.index as usize
    }
}

/// The resume journal of one output file (module docs).
pub struct Journal {
    dir: PathBuf,
}

/// The journal folder of output `out`: `OUT.partial`.
pub fn journal_dir(out: &Path) -> PathBuf {
    let mut s = out.as_os_str().to_os_string();
    s.push(".partial");
    PathBuf::from(s)
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> DatasetError + '_ {
    move |source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `bytes` to `path` through a temporary file in the same folder, synced, renamed.
pub fn write_file_atomic(path: &Path, bytes: &[u8]) -> Result<(), DatasetError> {
    crate::atomic_file::write_atomic(path, bytes).map_err(io_err(path))
}

impl Journal {
    /// Opens (or creates) the journal of `out` for configuration `header` and loads the
    /// finished units. A journal made with another configuration is an error that says how
    /// to proceed; leftover temporary files of a killed run are removed.
    pub fn open(
        out: &Path,
        header: &serde_json::Value,
    ) -> Result<(Journal, Vec<UnitResult>), DatasetError> {
        let dir = journal_dir(out);
        std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
        let header_path = dir.join("header.json");
        let header = serde_json::json!({"schema": JOURNAL_SCHEMA, "run": header});
        let invalid = |path: &Path, message: String| DatasetError::Invalid {
            path: path.to_path_buf(),
            message,
        };
        if header_path.exists() {
            let text = std::fs::read(&header_path).map_err(io_err(&header_path))?;
            let old: serde_json::Value = serde_json::from_slice(&text).map_err(|e| {
                invalid(
                    &header_path,
                    format!("unreadable journal header ({e}); delete {}", dir.display()),
                )
            })?;
            if old != header {
                return Err(invalid(
                    &header_path,
                    format!(
                        "the partial output in {} was made with a different configuration; \
                         rerun with the same options to resume it, or delete the folder to \
                         start afresh",
                        dir.display()
                    ),
                ));
            }
        } else {
            let bytes = serde_json::to_vec_pretty(&header).expect("header serialises");
            write_file_atomic(&header_path, &bytes)?;
        }
        let mut units = Vec::new();
        let mut names: Vec<PathBuf> = std::fs::read_dir(&dir)
            .map_err(io_err(&dir))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .collect();
        names.sort();
        for path in names {
            let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
            let Some(name) = name else { continue };
            if name.ends_with(".tmp") {
                let _ = std::fs::remove_file(&path);
            } else if name.starts_with("unit-") && name.ends_with(".json") {
                let text = std::fs::read(&path).map_err(io_err(&path))?;
                let r: UnitResult = serde_json::from_slice(&text).map_err(|e| {
                    invalid(
                        &path,
                        format!("unreadable unit record ({e}); delete this file and rerun"),
                    )
                })?;
                units.push(r);
            }
        }
        Ok((Journal { dir }, units))
    }

    /// The file of unit `key`.
    pub fn unit_path(&self, key: UnitKey) -> PathBuf {
        self.dir
            .join(format!("unit-{:05}-{:07}.json", key.0, key.1))
    }

    /// Records a finished unit (atomically).
    pub fn record(&self, r: &UnitResult) -> Result<(), DatasetError> {
        let bytes = serde_json::to_vec(r).expect("unit results serialise");
        write_file_atomic(&self.unit_path(r.key()), &bytes)
    }

    /// Removes the journal once the output it belongs to is in place.
    pub fn remove(self) -> Result<(), DatasetError> {
        std::fs::remove_dir_all(&self.dir).map_err(io_err(&self.dir))
    }

    /// The journal folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

/// Per-pose outcome of the assembly.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PoseOutcome {
    /// Cloud id.
    pub cloud_id: u32,
    /// Units taken.
    pub units_used: u32,
    /// Counts over the units taken.
    pub stats: UnitStats,
    /// Grasps written (≤ the cap).
    pub grasps: u64,
}

/// The `/meta` message of a final dataset from its plan and the per-pose outcomes.
pub fn dataset_meta(plan: &Plan, outcomes: &[PoseOutcome]) -> serde_json::Value {
    let mut objects: Vec<serde_json::Value> = Vec::new();
    let mut names: Vec<&str> = Vec::new();
    for p in &plan.poses {
        if !names.contains(&p.object.as_str()) {
            names.push(&p.object);
        }
    }
    let mut total = serde_json::Map::new();
    let mut totals = (PruneCounts::default(), UnitStats::default(), 0u64);
    for name in names {
        let mut prune = PruneCounts::default();
        let mut stats = UnitStats::default();
        let mut grasps = 0;
        let mut poses = Vec::new();
        for (p, o) in plan
            .poses
            .iter()
            .zip(outcomes)
            .filter(|(p, _)| p.object == name)
        {
            prune.add(&p.prune);
            stats.add(&o.stats);
            grasps += o.grasps;
            poses.push(serde_json::json!({
                "rest_pose": p.rest_pose,
                "cloud_id": p.cloud_id,
                "probability": p.probability,
                "pose": p.object_block.pose,
                "candidates": p.candidates,
                "unstable_candidates": p.unstable,
                "triples": p.prune,
                "ik_attempts_planned": p.attempts,
                "units_planned": p.units,
                "units_used": o.units_used,
                "ik": o.stats,
                "grasps": o.grasps,
            }));
        }
        totals.0.add(&prune);
        totals.1.add(&stats);
        totals.2 += grasps;
        objects.push(serde_json::json!({
            "name": name,
            "triples": prune,
            "ik": stats,
            "grasps": grasps,
            "poses": poses,
        }));
    }
    total.insert(
        "triples".into(),
        serde_json::to_value(totals.0).expect("counts"),
    );
    total.insert("ik".into(), serde_json::to_value(totals.1).expect("counts"));
    total.insert("grasps".into(), totals.2.into());
    serde_json::json!({
        "schema": super::records::META_SCHEMA,
        "crate_version": env!("CARGO_PKG_VERSION"),
        "seed": plan.seed,
        "config": plan.config,
        "objects": objects,
        "totals": total,
    })
}

/// For each pose, the units assembly takes (module docs), or the first missing unit.
pub fn units_needed(
    plan: &Plan,
    have: &BTreeMap<UnitKey, UnitResult>,
) -> Result<Vec<(u32, u32)>, UnitKey> {
    let mut used = Vec::with_capacity(plan.poses.len());
    for p in &plan.poses {
        let mut grasps = 0usize;
        let mut n = 0;
        for u in 0..p.units {
            if plan.max_grasps_per_pose.is_some_and(|m| grasps >= m) {
                break;
            }
            let r = have.get(&(p.cloud_id, u)).ok_or((p.cloud_id, u))?;
            grasps += r.grasp_count();
            n = u + 1;
        }
        used.push((p.cloud_id, n));
    }
    Ok(used)
}

/// True when unit `key` cannot change the output: the earlier units of its pose are all
/// present and already hold the cap's worth of grasps.
pub fn unit_is_redundant(plan: &Plan, have: &BTreeMap<UnitKey, UnitResult>, key: UnitKey) -> bool {
    let Some(m) = plan.max_grasps_per_pose else {
        return false;
    };
    let mut grasps = 0;
    for u in 0..key.1 {
        match have.get(&(key.0, u)) {
            Some(r) => grasps += r.grasp_count(),
            None => return false,
        }
        if grasps >= m {
            return true;
        }
    }
    false
}

/// Writes the final dataset to `out` (atomically) from the plan, the clouds and the unit
/// results; returns the per-pose outcomes. A unit the assembly needs but `have` lacks is an
/// error naming it.
pub fn assemble(
    plan: &Plan,
    clouds: &[&CloudRecord],
    have: &BTreeMap<UnitKey, UnitResult>,
    out: &Path,
) -> Result<Vec<PoseOutcome>, DatasetError> {
    let used = units_needed(plan, have).map_err(|(c, u)| DatasetError::Invalid {
        path: out.to_path_buf(),
        message: format!("cannot assemble: unit {u} of cloud {c} has not been run"),
    })?;
    let mut outcomes = Vec::with_capacity(plan.poses.len());
    for (p, &(_, n)) in plan.poses.iter().zip(&used) {
        let mut stats = UnitStats::default();
        let mut grasps = 0;
        for u in 0..n {
            let r = &have[&(p.cloud_id, u)];
            stats.add(&r.stats);
            grasps += r.grasp_count();
        }
        if let Some(m) = plan.max_grasps_per_pose {
            grasps = grasps.min(m);
        }
        outcomes.push(PoseOutcome {
            cloud_id: p.cloud_id,
            units_used: n,
            stats,
            grasps: grasps as u64,
        });
    }
    let ordered = clouds_in_order(plan, clouds).map_err(|message| DatasetError::Invalid {
        path: out.to_path_buf(),
        message,
    })?;
    let mut w = DatasetWriter::new(out)?;
    w.write_meta(&dataset_meta(plan, &outcomes))?;
    for (c, object) in ordered {
        w.write_cloud_with_object(c, object)?;
    }
    // One unit's grasps in memory at a time (spilled units are read back from the journal).
    for (p, (o, &(_, n))) in plan.poses.iter().zip(outcomes.iter().zip(&used)) {
        let mut left = o.grasps as usize;
        for u in 0..n {
            let r = have[&(p.cloud_id, u)].loaded()?;
            for g in r.grasps.iter().take(left) {
                w.write_grasp_bytes(p.cloud_id, g.as_bytes())?;
            }
            left = left.saturating_sub(r.grasps.len());
        }
    }
    w.finish()?;
    Ok(outcomes)
}

/// The JSON Schema of a shard file's `/units` messages.
fn units_schema() -> serde_json::Value {
    serde_json::json!({
        "title": "dexgrasp.DatasetUnit",
        "description": "One finished work unit of a gen_dataset shard: its key, counts, wall \
            time and the exact /grasps messages it produced.",
        "type": "object",
        "properties": {
            "cloud_id": {"type": "integer"}, "unit": {"type": "integer"},
            "stats": {"type": "object"}, "seconds": {"type": "number"},
            "grasps": {"type": "array", "items": {"type": "string"}}
        }
    })
}

/// Every planned cloud of `clouds` with its pose's object block, by cloud id (each pose's
/// complete cloud, then the camera views); an error when a planned cloud is missing or one
/// is not in the plan.
fn clouds_in_order<'a>(
    plan: &'a Plan,
    clouds: &[&'a CloudRecord],
) -> Result<Vec<(&'a CloudRecord, &'a ObjectRecord)>, String> {
    let mut block = BTreeMap::new();
    for p in &plan.poses {
        for id in std::iter::once(p.cloud_id).chain(p.view_clouds.iter().copied()) {
            block.insert(id, &p.object_block);
        }
    }
    if clouds.len() != block.len() {
        return Err(format!(
            "{} clouds for the {} the plan names ({} poses)",
            clouds.len(),
            block.len(),
            plan.poses.len()
        ));
    }
    let mut out = Vec::with_capacity(clouds.len());
    for &c in clouds {
        let object = block
            .get(&c.cloud_id)
            .ok_or_else(|| format!("cloud {} is not in the plan", c.cloud_id))?;
        out.push((c, *object));
    }
    out.sort_by_key(|(c, _)| c.cloud_id);
    Ok(out)
}

/// Writes shard `shard`'s file: `/meta` with the plan, every cloud, and the given units.
pub fn write_shard(
    out: &Path,
    plan: &Plan,
    shard: Shard,
    clouds: &[&CloudRecord],
    units: &[&UnitResult],
) -> Result<(), DatasetError> {
    let ordered = clouds_in_order(plan, clouds).map_err(|message| DatasetError::Invalid {
        path: out.to_path_buf(),
        message,
    })?;
    let mut w = DatasetWriter::new(out)?;
    let meta = serde_json::json!({
        "schema": SHARD_SCHEMA,
        "crate_version": env!("CARGO_PKG_VERSION"),
        "shard": shard,
        "plan": plan,
    });
    w.write_meta(&meta)?;
    for (c, object) in ordered {
        w.write_cloud_with_object(c, object)?;
    }
    let ch = w.add_json_channel(UNITS_TOPIC, "dexgrasp.DatasetUnit", &units_schema())?;
    for (i, r) in units.iter().enumerate() {
        let bytes = serde_json::to_vec(&*r.loaded()?).expect("unit results serialise");
        w.write_json(ch, i as u64, &bytes)?;
    }
    w.finish()
}

/// A shard file read back.
pub struct ShardFile {
    /// Its shard.
    pub shard: Shard,
    /// The plan it was made under.
    pub plan: Plan,
    /// Its clouds.
    pub clouds: Vec<CloudRecord>,
    /// Its units.
    pub units: Vec<UnitResult>,
}

/// Reads a shard file written by [`write_shard`].
pub fn read_shard(path: &Path) -> Result<ShardFile, DatasetError> {
    let invalid = |message: String| DatasetError::Invalid {
        path: path.to_path_buf(),
        message,
    };
    let open = || {
        std::fs::File::open(path)
            .map(std::io::BufReader::new)
            .map_err(io_err(path))
    };
    super::mcap_check::check_records(open()?, path)?;
    let mut meta: Option<serde_json::Value> = None;
    let mut clouds = Vec::new();
    let mut units = Vec::new();
    for m in mcap::io::MessageReader::new_with_options(open()?, super::mcap_io::reader_options()) {
        let m = m.map_err(|source| DatasetError::Mcap {
            path: path.to_path_buf(),
            source,
        })?;
        match m.channel.topic.as_str() {
            super::records::META_TOPIC => {
                meta = Some(
                    serde_json::from_slice(&m.data).map_err(|e| invalid(format!("/meta: {e}")))?,
                )
            }
            super::records::CLOUDS_TOPIC => {
                clouds.push(super::records::decode_cloud(&m.data).map_err(|error| {
                    DatasetError::Record {
                        path: path.to_path_buf(),
                        context: Some(format!("/clouds message {}", clouds.len())),
                        error,
                    }
                })?)
            }
            UNITS_TOPIC => units.push(
                serde_json::from_slice::<UnitResult>(&m.data)
                    .map_err(|e| invalid(format!("/units message {}: {e}", units.len())))?,
            ),
            _ => {}
        }
    }
    let meta = meta.ok_or_else(|| invalid("no /meta message: not a gen_dataset shard".into()))?;
    if meta["schema"] != SHARD_SCHEMA {
        return Err(invalid(format!(
            "/meta schema is {}, not {SHARD_SCHEMA}: give the files written by `gen_dataset --shard K/N`",
            meta["schema"]
        )));
    }
    let shard: Shard = serde_json::from_value(meta["shard"].clone())
        .map_err(|e| invalid(format!("/meta shard: {e}")))?;
    let plan: Plan = serde_json::from_value(meta["plan"].clone())
        .map_err(|e| invalid(format!("/meta plan: {e}")))?;
    clouds_in_order(&plan, &clouds.iter().collect::<Vec<_>>()).map_err(invalid)?;
    Ok(ShardFile {
        shard,
        plan,
        clouds,
        units,
    })
}

/// Merges shard files into the final dataset `out`: they must share one plan and cover
/// shards 0..N exactly once, and every unit a shard owns must be in it. The output is
/// identical to a single-process run.
pub fn merge_shards(
    paths: &[PathBuf],
    out: &Path,
) -> Result<(Plan, Vec<PoseOutcome>, Vec<UnitResult>), DatasetError> {
    let invalid = |path: &Path, message: String| DatasetError::Invalid {
        path: path.to_path_buf(),
        message,
    };
    let first = paths
        .first()
        .ok_or_else(|| invalid(out, "no shard files to merge".into()))?;
    let mut plan: Option<(Plan, Vec<CloudRecord>)> = None;
    let mut seen: BTreeMap<u32, PathBuf> = BTreeMap::new();
    let mut have: BTreeMap<UnitKey, UnitResult> = BTreeMap::new();
    let mut count = None;
    for path in paths {
        let s = read_shard(path)?;
        match &plan {
            None => plan = Some((s.plan.clone(), s.clouds.clone())),
            Some((p, c)) => {
                if *p != s.plan || *c != s.clouds {
                    return Err(invalid(
                        path,
                        format!(
                            "made with a different configuration or plan than {}; merge only \
                             shards of one command",
                            first.display()
                        ),
                    ));
                }
            }
        }
        if *count.get_or_insert(s.shard.count) != s.shard.count {
            return Err(invalid(
                path,
                format!(
                    "is shard {}/{}, but {} is one of {} shards",
                    s.shard.index,
                    s.shard.count,
                    first.display(),
                    count.unwrap_or(0)
                ),
            ));
        }
        if let Some(other) = seen.insert(s.shard.index, path.clone()) {
            return Err(invalid(
                path,
                format!(
                    "shard {} given twice (also {})",
                    s.shard.index,
                    other.display()
                ),
            ));
        }
        let (p, _) = plan.as_ref().expect("set above");
        let keys = p.unit_keys();
        let owned: Vec<UnitKey> = keys
            .iter()
            .enumerate()
            .filter(|(g, _)| s.shard.owns(*g))
            .map(|(_, k)| *k)
            .collect();
        for u in s.units {
            have.insert(u.key(), u);
        }
        if let Some(k) = owned.iter().find(|k| !have.contains_key(k)) {
            return Err(invalid(
                path,
                format!(
                    "lacks unit {} of cloud {}: the shard did not finish; rerun it",
                    k.1, k.0
                ),
            ));
        }
    }
    let n = count.unwrap_or(0);
    if let Some(missing) = (0..n).find(|k| !seen.contains_key(k)) {
        return Err(invalid(
            out,
            format!("shard {missing}/{n} is missing: give all {n} shard files"),
        ));
    }
    let (plan, clouds) = plan.expect("at least one shard");
    let outcomes = assemble(&plan, &clouds.iter().collect::<Vec<_>>(), &have, out)?;
    Ok((plan, outcomes, have.into_values().collect()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit(grasps: &[&str]) -> UnitResult {
        UnitResult {
            cloud_id: 3,
            unit: 7,
            stats: UnitStats {
                screened: 8,
                attempts: 2,
                ik_passed: 2,
                certified: grasps.len() as u64,
                ..Default::default()
            },
            seconds: 0.5,
            grasps: grasps.iter().map(|g| g.to_string()).collect(),
            spilled: None,
        }
    }

    /// A spilled unit keeps its count, holds no grasps, and reads back exactly what was
    /// journaled; a journal file that no longer matches is an error naming it.
    #[test]
    fn spilled_units_read_back_from_the_journal() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("d.mcap");
        let (journal, loaded) = Journal::open(&out, &serde_json::json!({"k": 1})).unwrap();
        assert!(loaded.is_empty());
        let original = unit(&[r#"{"a":1}"#, r#"{"b":2}"#]);
        journal.record(&original).unwrap();
        let mut r = original.clone();
        r.spill(&journal);
        assert!(r.grasps.is_empty());
        assert_eq!(r.grasp_count(), 2);
        let back = r.loaded().unwrap().into_owned();
        assert_eq!(back, original);

        journal.record(&unit(&[r#"{"a":1}"#])).unwrap();
        let err = r.loaded().unwrap_err().to_string();
        assert!(err.contains("unit-00003-0000007.json"), "{err}");
        assert!(err.contains("should hold 2 grasps"), "{err}");
    }
}
