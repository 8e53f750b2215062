//! Resumable checkpoints of a training run in `OUT/checkpoint/`: the weights
//! (`weights.bpk`), Adam's moment estimates (`optimizer.bpk`) and `state.json` (step, config,
//! split sizes, loss history).
//!
//! A checkpoint is written into a fresh temporary folder and renamed over the old one, so a
//! killed run leaves either the previous or the new checkpoint whole (`.checkpoint.old/` when
//! it died between the two renames; `read_checkpoint` takes it then).

use super::cvae::CvaeNet;
use super::store::{load_weights, save_weights, write_atomic};
use super::training::{adam, LogRow, TrainConfig, TrainError};
use super::ModelError;
use burn::optim::ModuleOptimizer;
use burn::prelude::*;
use burn::tensor::Bytes;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The state saved beside a checkpoint's weights.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(super) struct CheckpointState {
    pub(super) format: String,
    pub(super) step: u64,
    pub(super) config: TrainConfig,
    pub(super) train_grasps: usize,
    pub(super) val_grasps: usize,
    pub(super) history: Vec<LogRow>,
}

/// The `format` of `state.json`.
pub(super) const CHECKPOINT_FORMAT: &str = "dexgrasp.train-checkpoint/1";

/// Paths inside `--out`.
pub(super) fn checkpoint_dir(out: &Path) -> PathBuf {
    out.join("checkpoint")
}

/// Maps an I/O error on `path` to [`ModelError::Io`].
pub(super) fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> ModelError + '_ {
    move |source| ModelError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes a checkpoint folder atomically: a fresh temporary folder, then renamed over the old.
pub(super) fn write_checkpoint(
    out: &Path,
    net: &CvaeNet,
    optim: &ModuleOptimizer,
    state: &CheckpointState,
) -> Result<(), TrainError> {
    let dir = checkpoint_dir(out);
    let tmp = out.join(".checkpoint.tmp");
    let old = out.join(".checkpoint.old");
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(io_err(&tmp))?;
    }
    std::fs::create_dir_all(&tmp).map_err(io_err(&tmp))?;
    save_weights(net, &tmp.join("weights.bpk"))?;
    let bytes = optim.into_bytes().map_err(|e| ModelError::Weights {
        path: tmp.join("optimizer.bpk"),
        message: e.to_string(),
    })?;
    write_atomic(&tmp.join("optimizer.bpk"), &bytes)?;
    let text = serde_json::to_string_pretty(state).expect("state serialises");
    write_atomic(&tmp.join("state.json"), text.as_bytes())?;
    if old.exists() {
        std::fs::remove_dir_all(&old).map_err(io_err(&old))?;
    }
    if dir.exists() {
        std::fs::rename(&dir, &old).map_err(io_err(&dir))?;
    }
    std::fs::rename(&tmp, &dir).map_err(io_err(&dir))?;
    if old.exists() {
        std::fs::remove_dir_all(&old).map_err(io_err(&old))?;
    }
    Ok(())
}

/// Reads the newest complete checkpoint (`checkpoint/`, or `.checkpoint.old/` when a run was
/// killed between the two renames).
pub(super) fn read_checkpoint(
    out: &Path,
    device: &Device,
) -> Result<Option<(CheckpointState, CvaeNet, ModuleOptimizer)>, TrainError> {
    let dir = [checkpoint_dir(out), out.join(".checkpoint.old")]
        .into_iter()
        .find(|d| d.join("state.json").is_file());
    let Some(dir) = dir else { return Ok(None) };
    let path = dir.join("state.json");
    let text = std::fs::read_to_string(&path).map_err(io_err(&path))?;
    let state: CheckpointState =
        serde_json::from_str(&text).map_err(|e| TrainError::Checkpoint {
            path: path.clone(),
            message: format!("{e}; delete the folder to start afresh"),
        })?;
    if state.format != CHECKPOINT_FORMAT {
        return Err(TrainError::Checkpoint {
            path,
            message: format!("format {:?}, expected {CHECKPOINT_FORMAT:?}", state.format),
        });
    }
    let net = load_weights(&state.config.cvae, &dir.join("weights.bpk"), device)?;
    let opath = dir.join("optimizer.bpk");
    let bytes = std::fs::read(&opath).map_err(io_err(&opath))?;
    let optim = adam(&state.config)
        .from_bytes(Bytes::from_bytes_vec(bytes))
        .map_err(|e| ModelError::Weights {
            path: opath.clone(),
            message: e.to_string(),
        })?;
    Ok(Some((state, net, optim)))
}
