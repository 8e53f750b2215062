//! The generator's configuration: everything the dataset depends on besides the hand, its
//! presets and its checks, and where and how a run goes.

use crate::dataset::triples::PruneConfig;
use crate::dataset::units::Shard;
use crate::dataset::ConfigError;
use crate::dataset::DatasetError;
use crate::geometry::camera::ViewConfig;
use crate::geometry::catalogue;
use crate::geometry::procedural::{ProceduralShape, ProceduralSpec};
use crate::hand::HandModel;
use crate::math::Real;
use crate::optimisation::RefineConfig;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Everything the dataset depends on (besides the hand model).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GenConfig {
    /// Catalogue names (any form [`catalogue::find`] accepts) and `procedural:N` or
    /// `procedural:N@SEED` entries ([`ProceduralSpec`]; without `@SEED`, the run's seed).
    pub objects: Vec<String>,
    /// Folder of real YCB scans; `None`: the built-in shapes.
    #[serde(serialize_with = "display_path")]
    pub ycb_dir: Option<PathBuf>,
    /// Folder whose every `.obj`, `.stl` and `.ply` file (in metres) joins the objects, in
    /// file-name order, each named by its file stem with [`DEFAULT_MASS`]. Left out of the
    /// configuration record when `None`, so catalogue runs keep their record.
    ///
    /// [`DEFAULT_MASS`]: crate::geometry::object::DEFAULT_MASS
    #[serde(
        serialize_with = "display_path",
        skip_serializing_if = "Option::is_none"
    )]
    pub mesh_dir: Option<PathBuf>,
    /// The seed of every sampler.
    pub seed: u64,
    /// Candidate points sampled per (object, rest pose), before the table margin.
    pub points: usize,
    /// Points of the network-input complete cloud; a camera view keeps at most this many.
    pub cloud_points: usize,
    /// Camera views rendered per (object, rest pose) besides the complete cloud
    /// ([`crate::geometry::camera`]).
    pub views: usize,
    /// Where the view cameras stand and what they are.
    pub view: ViewConfig,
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
    /// Each unit screens `screen × unit_attempts` planned attempts by IK's cheap phase 1
    /// ([`crate::optimisation::reach`], about 6 ms each) and gives the full IK only to the
    /// `unit_attempts` with the best reach score; `max_ik_per_pose` then counts full IK
    /// attempts (1: no screening, every planned attempt gets the full IK).
    pub screen: usize,
    /// Each certified planned attempt floods up to this many neighbouring assignments (one
    /// finger moved to a nearby candidate from a certified one, [`crate::dataset::neighbours`]),
    /// each with an IK warm-started from the configuration it was reached from; 0: none.
    /// With neighbours, a unit stops once it holds `max_grasps_per_pose`. Left out of the
    /// configuration record when 0, so runs without neighbours keep their record.
    #[serde(skip_serializing_if = "crate::dataset::units::is_zero")]
    pub neighbours: usize,
    /// Candidates whose contact patch, widened by this much, has an unstable normal are
    /// dropped before enumeration ([`crate::dataset::candidates::stable_candidates`]),
    /// metres; `None` keeps every candidate.
    pub patch_slack: Option<Real>,
    /// Stages 1–4.
    pub prune: PruneConfig,
    /// Joint samples of the hand-span estimate.
    pub span_samples: usize,
    /// Added to the sampled hand span, metres.
    pub span_slack: Real,
    /// IK and the bilevel step.
    pub refine: RefineConfig,
}

/// A path as the text a user gave (lossy for non-UTF-8 names, which serde would refuse).
fn display_path<S: serde::Serializer>(p: &Option<PathBuf>, s: S) -> Result<S::Ok, S::Error> {
    p.as_ref().map(|d| d.display().to_string()).serialize(s)
}

/// Default [`GenConfig::patch_slack`]: the IK's tangential tolerance, how far a final
/// contact may slide from its candidate, metres.
pub const DEFAULT_PATCH_SLACK: Real = 0.002;

/// Default [`GenConfig::neighbours`]: on the six scans (one rest pose, 16 IK attempts each,
/// no cap) a flood of 16 attempts per certified planned attempt gave 780 grasps, 64 gave
/// 2,552 and 256 gave 8,026 (against 58 with none): 14.9, 29.1 and 39.4 certified grasps
/// per CPU-second against 1.6, as the fixed costs (planning, the solvers' grids, screens)
/// are shared by more grasps (2026-12-21, one run each).
pub const DEFAULT_NEIGHBOURS: usize = 256;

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
            mesh_dir: None,
            seed: 0,
            points: 256,
            cloud_points: 2048,
            views: 8,
            view: ViewConfig::default(),
            table_margin: 0.015,
            rest_poses: Some(2),
            max_grasps_per_pose: Some(8),
            max_ik_per_pose: Some(16),
            unit_attempts: 4,
            screen: 4,
            neighbours: DEFAULT_NEIGHBOURS,
            patch_slack: Some(DEFAULT_PATCH_SLACK),
            prune: PruneConfig::default(),
            span_samples: 20_000,
            span_slack: 0.005,
            refine: RefineConfig {
                ik_targets_required: true,
                ik_accept_held: false,
                ..RefineConfig::default()
            },
        };
        match preset {
            Preset::Default => base,
            Preset::Paper => Self {
                rest_poses: None,
                max_grasps_per_pose: None,
                max_ik_per_pose: None,
                unit_attempts: 16,
                screen: 1,
                ..base
            },
        }
    }

    /// Planned attempts per work unit: `unit_attempts × screen`.
    pub fn unit_span(&self) -> usize {
        self.unit_attempts.saturating_mul(self.screen)
    }

    /// Checks every parameter; the error names the option and the fix.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.objects.is_empty() && self.mesh_dir.is_none() {
            return Err(ConfigError::NoObjects);
        }
        if self.points < 3 {
            return Err(ConfigError::TooFewPoints(self.points));
        }
        if self.points > u32::MAX as usize {
            return Err(ConfigError::TooManyPoints(self.points));
        }
        if self.cloud_points == 0 {
            return Err(ConfigError::NoCloudPoints);
        }
        if self.views > super::MAX_VIEWS {
            return Err(ConfigError::TooManyViews(self.views));
        }
        let noise = self.view.intrinsics.depth_noise;
        if !(noise.is_finite() && noise >= 0.0) {
            return Err(ConfigError::BadDepthNoise(noise));
        }
        if self.unit_attempts == 0 {
            return Err(ConfigError::NoUnitAttempts);
        }
        if self.screen == 0 {
            return Err(ConfigError::NoScreen);
        }
        if self.rest_poses == Some(0) {
            return Err(ConfigError::NoRestPoses);
        }
        if self.max_ik_per_pose == Some(0) {
            return Err(ConfigError::NoIkAttempts);
        }
        if self.max_grasps_per_pose == Some(0) {
            return Err(ConfigError::NoGrasps);
        }
        let finite = [
            ("table margin", self.table_margin),
            ("minimum pair distance", self.prune.min_pair_distance),
            ("prune friction", self.prune.mu),
            ("prune J", self.prune.j_max),
            ("tip depth", self.prune.tip_depth),
            ("span slack", self.span_slack),
            ("patch slack", self.patch_slack.unwrap_or(0.0)),
        ];
        if let Some(&(name, value)) = finite.iter().find(|(_, v)| !(v.is_finite() && *v >= 0.0)) {
            return Err(ConfigError::Negative { name, value });
        }
        Ok(self.refine.validate()?)
    }

    /// The record of the configuration stored in `/meta` and the journal: every value the
    /// output depends on (the serialised configuration), with the canonical object names in
    /// place of the given ones and the hand's source. Runs with procedural or mesh-file
    /// objects also list each object's name and mesh source under `object_sources`.
    pub fn record(&self, objects: &[ObjectSource], hand: &HandModel) -> serde_json::Value {
        let mut record = serde_json::to_value(self).expect("the configuration serialises");
        let names: Vec<String> = objects.iter().map(ObjectSource::name).collect();
        record["objects"] = serde_json::json!(names);
        if objects
            .iter()
            .any(|o| !matches!(o, ObjectSource::Catalogue(_)))
        {
            record["object_sources"] = objects
                .iter()
                .map(|o| serde_json::json!({"name": o.name(), "mesh": o.mesh_source()}))
                .collect();
        }
        record["hand"] = serde_json::json!({"name": hand.name, "urdf": hand.urdf_source});
        record
    }

    /// The run's objects: `objects` in order of first mention (catalogue names canonical,
    /// each `procedural:N` expanded to shapes 0 … N − 1), then the files of `mesh_dir` by
    /// name. A repeated entry counts once; two different objects of one name are an error
    /// (names seed the samplers). Configuration errors name `out`, the run's output.
    pub(super) fn object_sources(&self, out: &Path) -> crate::Result<Vec<ObjectSource>> {
        let config_err = |error: ConfigError| -> crate::Error {
            DatasetError::Config {
                path: out.to_path_buf(),
                error,
            }
            .into()
        };
        let mut sources = Vec::new();
        for n in &self.objects {
            match ProceduralSpec::parse(n).map_err(|e| config_err(e.into()))? {
                Some(spec) => {
                    let seed = spec.seed.unwrap_or(self.seed);
                    sources.extend(
                        (0..spec.count).map(|index| ObjectSource::Procedural { seed, index }),
                    );
                }
                None => sources.push(ObjectSource::Catalogue(catalogue::find(n)?.name)),
            }
        }
        if let Some(dir) = &self.mesh_dir {
            sources.extend(mesh_files(dir).map_err(config_err)?);
        }
        let mut unique: Vec<ObjectSource> = Vec::with_capacity(sources.len());
        for s in sources {
            if unique.contains(&s) {
                continue;
            }
            let name = s.name();
            if let Some(first) = unique.iter().find(|u| u.name() == name) {
                return Err(config_err(ConfigError::DuplicateObject {
                    name,
                    first: first.mesh_source(),
                    second: s.mesh_source(),
                }));
            }
            unique.push(s);
        }
        Ok(unique)
    }
}

/// The `.obj`, `.stl` and `.ply` files (any case) directly in `dir`, sorted by path.
fn mesh_files(dir: &Path) -> Result<Vec<ObjectSource>, ConfigError> {
    let io = |error| ConfigError::MeshDir {
        dir: dir.to_path_buf(),
        error,
    };
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let path = entry.map_err(io)?.path();
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase());
        if path.is_file() && matches!(ext.as_deref(), Some("obj" | "stl" | "ply")) {
            files.push(path);
        }
    }
    if files.is_empty() {
        return Err(ConfigError::NoMeshFiles {
            dir: dir.to_path_buf(),
        });
    }
    files.sort();
    Ok(files.into_iter().map(ObjectSource::File).collect())
}

/// Where an object of a run comes from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ObjectSource {
    /// A catalogue object, by canonical name.
    Catalogue(&'static str),
    /// Procedural shape `index` under `seed` ([`crate::geometry::procedural`]).
    Procedural {
        /// The shapes' seed.
        seed: u64,
        /// The shape's index.
        index: usize,
    },
    /// A mesh file, loaded as `infer --mesh` loads one.
    File(PathBuf),
}

impl ObjectSource {
    /// The object's name: the catalogue name, `procedural_NNNN`, or the file stem.
    pub fn name(&self) -> String {
        match self {
            Self::Catalogue(n) => n.to_string(),
            Self::Procedural { index, .. } => ProceduralShape::name_of(*index),
            Self::File(p) => p.file_stem().map_or_else(
                || p.display().to_string(),
                |s| s.to_string_lossy().into_owned(),
            ),
        }
    }

    /// Its mesh source: `builtin:NAME` for a catalogue object even with `ycb_dir` (each pose's
    /// object block names the scan actually loaded), `procedural:SEED:INDEX`, or the path.
    pub fn mesh_source(&self) -> String {
        match self {
            Self::Catalogue(n) => format!("builtin:{n}"),
            Self::Procedural { seed, index } => ProceduralShape::source_of(*seed, *index),
            Self::File(p) => p.display().to_string(),
        }
    }
}

/// Where and how to run.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// The output: the dataset, or this shard's file with `shard`.
    pub out: PathBuf,
    /// Worker threads (`None`: rayon's default, all cores).
    pub threads: Option<usize>,
    /// Run one shard and write its shard file (merge them with [`super::merge`]).
    pub shard: Option<Shard>,
}
