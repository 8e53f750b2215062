//! What a person looks at: one posed scene per grasp, written as a Foxglove MCAP file or
//! rendered to PNG pictures.
//!
//! - [`scene`]: a [`scene::GraspFrame`] holds one grasp posed in the world: the object mesh,
//!   the table top z = 0, every hand collision shape posed by forward kinematics, and the
//!   contacts with their forces. Built from a `dexgrasp.grasps/1` record or a fresh
//!   [`crate::grasp::certify::Certificate`].
//! - [`foxglove`]: [`foxglove::write_scene`] writes frames as `foxglove.SceneUpdate` JSON
//!   messages in an MCAP file, one log time per grasp, each channel with its JSON schema.
//! - [`render`]: a z-buffered software rasteriser; [`render::render_grasp_png`] draws a grasp
//!   from two viewpoints side by side into a PNG.
//! - [`plot`]: training loss curves as a PNG, through the renderer's encoder.

pub mod foxglove;
pub mod plot;
pub mod render;
pub mod scene;

pub use scene::GraspFrame;

use std::path::PathBuf;

/// Why a scene could not be built, written or rendered.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VizError {
    /// A grasp does not fit the hand or the object (a missing joint, a bad pose, an empty
    /// mesh, a non-finite value).
    #[error("{what}: {message}")]
    Invalid {
        /// The grasp or value at fault, e.g. `grasps[2].joints`.
        what: String,
        /// What is wrong and how to fix it.
        message: String,
    },
    /// Creating, writing or renaming an output file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The MCAP writer failed.
    #[error("{}: writing MCAP: {source}", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What the writer reported.
        source: mcap::McapError,
    },
    /// The PNG encoder failed.
    #[error("{}: encoding PNG: {source}", path.display())]
    Png {
        /// The file.
        path: PathBuf,
        /// What the encoder reported.
        source: png::EncodingError,
    },
}

impl VizError {
    pub(crate) fn invalid(what: impl Into<String>, message: impl Into<String>) -> Self {
        Self::Invalid {
            what: what.into(),
            message: message.into(),
        }
    }
}

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, synced, then
/// renamed over `path`. On failure the temporary file is removed and `path` is untouched.
pub(crate) fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> Result<(), VizError> {
    crate::atomic_file::write_atomic(path, bytes).map_err(|source| VizError::Io {
        path: path.to_path_buf(),
        source,
    })
}
