//! The certified grasp dataset (paper §3.3.1): its records, the MCAP file, and the
//! generator's stages.
//!
//! - [`records`]: [`CloudRecord`], [`DatasetGrasp`], [`Dataset`] and their JSON messages and
//!   schemas (`/clouds` as `foxglove.PointCloud`, `/grasps`, `/meta`).
//! - [`mcap_io`]: [`DatasetWriter`] (chunked, zstd, atomic) and [`read_dataset`] (streamed).
//! - [`candidates`]: candidate contact points, the network-input cloud, the hand's span.
//! - [`triples`]: enumeration of all candidate triples and the pruning stages before IK.
//! - [`units`]: work units, the resume journal, shard files, merge and assembly.
//!
//! The generator itself is [`crate::pipeline::gen_dataset`].

pub mod candidates;
pub mod mcap_io;
pub mod records;
pub mod triples;
pub mod units;

pub use mcap_io::{read_dataset, DatasetWriter};
pub use records::{CloudRecord, Dataset, DatasetGrasp};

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
    /// A record breaks a rule of the format; the message names the record and the field.
    #[error("{}: {message}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong and where.
        message: String,
    },
}
