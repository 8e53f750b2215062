//! Loading meshes from OBJ / STL / PLY files, with validation (helper A owns this).

use std::path::PathBuf;

/// Why a mesh could not be loaded or was rejected.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MeshError {
    /// The file could not be read.
    #[error("{path}: cannot read mesh file: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}
