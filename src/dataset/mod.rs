//! The certified grasp dataset (paper §3.3.1): its records, the MCAP file, and the
//! generator's stages.
//!
//! - [`records`]: [`CloudRecord`], [`DatasetGrasp`], [`Dataset`] and their JSON messages and
//!   schemas (`/clouds` as `foxglove.PointCloud`, `/grasps`, `/meta`).
//! - [`mcap_io`]: [`DatasetWriter`] (chunked, zstd, atomic) and [`read_dataset`] (streamed).
//! - [`candidates`]: candidate contact points, the network-input cloud, the hand's span.
//! - [`triples`]: enumeration of all candidate triples and the pruning stages before IK.
//! - [`neighbours`]: the warm-started neighbours of a certified triple.
//! - [`units`]: work units, the resume journal, shard files, merge and assembly.
//!
//! The generator itself is [`crate::pipeline::gen_dataset`].

pub mod candidates;
pub mod mcap_check;
pub mod mcap_io;
pub mod neighbours;
pub mod records;
pub mod triples;
pub mod units;

pub use mcap_io::{read_dataset, DatasetWriter};
pub use records::{CloudRecord, Dataset, DatasetGrasp, RecordError};

use crate::math::Real;
use std::path::PathBuf;

/// Why a dataset could not be written, read or generated. Every variant names the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DatasetError {
    /// Opening, writing, syncing or renaming a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The MCAP layer failed (a truncated or corrupt file, or a write error).
    #[error("{}: MCAP: {source}", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What the mcap crate reported.
        source: mcap::McapError,
    },
    /// A record breaks a rule of the format, or its message could not be made or parsed.
    #[error("{}: {}{error}", path.display(), context_prefix(context))]
    Record {
        /// The file.
        path: PathBuf,
        /// Where in the file, e.g. `/clouds message 3` (`None`: the error names the record).
        context: Option<String>,
        /// What is wrong.
        error: RecordError,
    },
    /// The generator's configuration is unusable (checked before any work starts).
    #[error("{}: {error}", path.display())]
    Config {
        /// The output file of the run.
        path: PathBuf,
        /// What is wrong.
        error: ConfigError,
    },
    /// A record breaks a rule of the format; the message names the record and the field.
    #[error("{}: {message}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong and where.
        message: String,
    },
}

fn context_prefix(context: &Option<String>) -> String {
    context
        .as_deref()
        .map_or_else(String::new, |c| format!("{c}: "))
}

/// Why a generator configuration or a `--shard` value is unusable; the message names the
/// option and the fix.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The object list is empty.
    #[error("--objects: no objects; give `all`, catalogue names, procedural:N or --mesh-dir DIR")]
    NoObjects,
    /// A `procedural:N` entry of `--objects` cannot be read.
    #[error(transparent)]
    Procedural(#[from] crate::geometry::procedural::ProceduralError),
    /// The `--mesh-dir` folder cannot be listed.
    #[error("--mesh-dir {}: cannot list the folder: {error}; check the path and its permissions", dir.display())]
    MeshDir {
        /// The folder.
        dir: PathBuf,
        /// The I/O error; not a `source`, as the message already shows it.
        error: std::io::Error,
    },
    /// The `--mesh-dir` folder holds no mesh file.
    #[error("--mesh-dir {}: no .obj, .stl or .ply file in the folder; put the meshes there (in metres) or leave out --mesh-dir", dir.display())]
    NoMeshFiles {
        /// The folder.
        dir: PathBuf,
    },
    /// Two objects of the run have the same name (their sampling seeds and records would mix).
    #[error("two objects are named `{name}` ({first} and {second}); rename one of the mesh files or drop one of them from --objects")]
    DuplicateObject {
        /// The shared name.
        name: String,
        /// Where the first comes from.
        first: String,
        /// Where the second comes from.
        second: String,
    },
    /// Fewer than 3 candidate points.
    #[error("--points {0}: need at least 3 candidates")]
    TooFewPoints(usize),
    /// More candidate points than a `u32` index reaches.
    #[error("--points {0}: too many")]
    TooManyPoints(usize),
    /// An empty network-input cloud.
    #[error("--cloud-points 0: the cloud needs at least one point")]
    NoCloudPoints,
    /// Too many camera views per pose.
    #[error("--views {0}: at most {max} camera views per rest pose (each is a ray-cast image)", max = crate::pipeline::gen_dataset::MAX_VIEWS)]
    TooManyViews(usize),
    /// A depth noise that is negative or not finite.
    #[error("--depth-noise {0}: must be a finite standard deviation ≥ 0, in metres (e.g. 0.0005)")]
    BadDepthNoise(f64),
    /// Units of no attempts.
    #[error("--unit-attempts 0: a unit needs at least one attempt")]
    NoUnitAttempts,
    /// A screening ratio of zero.
    #[error("--screen 0: screen at least one attempt per full IK attempt (1 turns screening off)")]
    NoScreen,
    /// No rest pose.
    #[error("--rest-poses 0: use at least one rest pose")]
    NoRestPoses,
    /// No IK attempt per pose.
    #[error("--max-ik-per-pose 0: allow at least one attempt")]
    NoIkAttempts,
    /// No grasp kept per pose.
    #[error("--max-grasps-per-pose 0: keep at least one grasp")]
    NoGrasps,
    /// A length or coefficient is negative, NaN or infinite.
    #[error("{name} = {value}: must be a finite, non-negative number")]
    Negative {
        /// The parameter, in words.
        name: &'static str,
        /// Its value.
        value: Real,
    },
    /// The IK and bilevel parameters are unusable.
    #[error(transparent)]
    Refine(#[from] crate::optimisation::OptimisationError),
    /// A `--shard` value is not `K/N` with 0 ≤ K < N.
    #[error(
        "--shard `{0}`: expected K/N with 0 ≤ K < N, e.g. --shard 0/4 … --shard 3/4 \
         (K is a 0-based job index such as $SLURM_ARRAY_TASK_ID or $JOB_COMPLETION_INDEX)"
    )]
    Shard(String),
}
