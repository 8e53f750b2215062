//! The generator's configuration: everything the dataset depends on besides the hand, its
//! presets and its checks, and where and how a run goes.

use crate::dataset::triples::PruneConfig;
use crate::dataset::units::Shard;
use crate::dataset::ConfigError;
use crate::geometry::catalogue;
use crate::hand::HandModel;
use crate::math::Real;
use crate::optimisation::RefineConfig;
use serde::Serialize;
use std::path::PathBuf;

/// Everything the dataset depends on (besides the hand model).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GenConfig {
    /// Catalogue names (any form [`catalogue::find`] accepts).
    pub objects: Vec<String>,
    /// Folder of real YCB scans; `None`: the built-in shapes.
    #[serde(serialize_with = "display_path")]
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

/// A path as the text a user gave (lossy for non-UTF-8 names, which serde would refuse).
fn display_path<S: serde::Serializer>(p: &Option<PathBuf>, s: S) -> Result<S::Ok, S::Error> {
    p.as_ref().map(|d| d.display().to_string()).serialize(s)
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

    /// Checks every parameter; the error names the option and the fix.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.objects.is_empty() {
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
        if self.unit_attempts == 0 {
            return Err(ConfigError::NoUnitAttempts);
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
        ];
        if let Some(&(name, value)) = finite.iter().find(|(_, v)| !(v.is_finite() && *v >= 0.0)) {
            return Err(ConfigError::Negative { name, value });
        }
        Ok(self.refine.validate()?)
    }

    /// The record of the configuration stored in `/meta` and the journal: every value the
    /// output depends on (the serialised configuration), with the canonical object names in
    /// place of the given ones and the hand's source.
    pub fn record(&self, objects: &[&str], hand: &HandModel) -> serde_json::Value {
        let mut record = serde_json::to_value(self).expect("the configuration serialises");
        record["objects"] = serde_json::json!(objects);
        record["hand"] = serde_json::json!({"name": hand.name, "urdf": hand.urdf_source});
        record
    }

    /// Canonical names of `objects`, each once, in the order of first mention.
    pub(super) fn canonical_objects(&self) -> crate::Result<Vec<&'static str>> {
        let mut names = Vec::new();
        for n in &self.objects {
            let e = catalogue::find(n)?;
            if !names.contains(&e.name) {
                names.push(e.name);
            }
        }
        Ok(names)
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
