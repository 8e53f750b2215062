//! The learned proposal stage (paper §3.3.2): a PointNet++ conditional VAE that maps an object
//! point cloud and a latent `z ~ N(0, I)` to three fingertip positions (thumb, index, middle).
//!
//! | file | content |
//! |---|---|
//! | [`sampling`] | farthest-point sampling and ball query (plain Rust, outside autodiff) |
//! | [`pointnet2`] | set-abstraction levels and MLPs as burn modules |
//! | [`fused`] | layer normalisation + ReLU as one operation with a written-out backward pass |
//! | [`cvae`] | encoder, decoder, loss Eq. (3) |
//! | [`data`] | subsampling, centring, yaw/shift augmentation, batch tensors; the training set, its split and batches |
//! | [`config`] | the network's shape, saved beside the weights |
//! | [`store`] | model folders: weights (burnpack) + `config.json`, written atomically |
//! | [`inference`] | [`Proposer`]: load a model folder, sample fingertips in the world frame |
//! | [`training`] | the training config, one optimiser step, validation, the loop |
//! | [`checkpoint`] | resumable checkpoints: weights, Adam state, history |
//!
//! The backend is chosen at run time: [`cpu_device`] (burn's `flex`, pure Rust) by default, or
//! a GPU through `gpu_device` when the crate is built with the `gpu` feature.

pub mod checkpoint;
pub mod config;
pub mod cvae;
pub mod data;
pub mod fused;
pub mod inference;
pub mod pointnet2;
pub mod prior;
pub mod sampling;
pub mod store;
pub mod training;

pub use config::{CvaeConfig, ModelConfigError, SetAbstractionConfig, Variant};
pub use cvae::CvaeNet;
pub use inference::Proposer;
pub use training::TrainError;

use burn::prelude::Device;
use std::path::PathBuf;

/// Errors of the model stage; each names the file or field and the fix.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// Reading or writing a model file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A model folder's `config.json` is missing a field, malformed or inconsistent.
    #[error("{path}: {message}")]
    Config {
        /// The file.
        path: PathBuf,
        /// What is wrong and how to fix it.
        message: String,
    },
    /// The weights file does not match the config (or is not a burnpack file).
    #[error("{path}: {message}")]
    Weights {
        /// The file.
        path: PathBuf,
        /// burn's message.
        message: String,
    },
    /// A cloud passed to the model is unusable.
    #[error("invalid cloud: {0}")]
    Cloud(String),
}

/// burn's pure-Rust CPU backend (`flex`), the default everywhere.
pub fn cpu_device() -> Device {
    Device::flex()
}

/// The GPU backend (wgpu: Vulkan, Metal or DX12), with the `gpu` feature.
#[cfg(feature = "gpu")]
pub fn gpu_device() -> Device {
    Device::wgpu(Default::default())
}

/// Keeps memory freed by burn's tensors in the process instead of handing it back to the OS.
///
/// burn's CPU backend allocates a fresh buffer for every tensor op. glibc serves blocks above
/// its mmap threshold (128 KiB, growing to at most 32 MiB) with `mmap` and unmaps them on free,
/// so each op of a training step faulted in fresh zeroed pages: in `perf`, the kernel's
/// page-fault path took 30 % of a step. Raising the mmap and trim thresholds lets freed blocks be
/// reused. Call it once, before the first tensor, in processes that train or sample the model;
/// RSS then stays at its peak. Returns whether the allocator accepted both settings (always
/// `false` off glibc, where it does nothing).
pub fn keep_freed_memory() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: `mallopt` takes no pointers and only changes allocator parameters; glibc
        // serialises it with allocation.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, 1 << 30) == 1
                && libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX) == 1
        }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}

/// Checks a cloud: same number of points and normals, at least one, all finite.
pub fn validate_cloud(
    points: &[crate::math::Point3],
    normals: &[crate::math::Vec3],
) -> Result<(), ModelError> {
    if points.is_empty() {
        return Err(ModelError::Cloud("the cloud has no points".into()));
    }
    if points.len() != normals.len() {
        return Err(ModelError::Cloud(format!(
            "{} points but {} normals; give one unit normal per point",
            points.len(),
            normals.len()
        )));
    }
    if let Some(i) = points.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(ModelError::Cloud(format!(
            "point {i} is not finite ({:?})",
            points[i]
        )));
    }
    if let Some(i) = normals
        .iter()
        .position(|n| !n.iter().all(|v| v.is_finite()) || (n.norm() - 1.0).abs() > 1e-3)
    {
        return Err(ModelError::Cloud(format!(
            "normal {i} is not a finite unit vector ({:?})",
            normals[i]
        )));
    }
    Ok(())
}
