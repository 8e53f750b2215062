//! Model folders: `weights.bpk` (burnpack, burn's format) and `config.json`, each written to a
//! temporary file then renamed, so a reader never sees a half-written model.

use super::config::CvaeConfig;
use super::cvae::CvaeNet;
use super::prior::LatentPrior;
use super::ModelError;
use burn::module::Module;
use burn::prelude::Device;
use burn::store::ModuleRecord;
use burn::tensor::Bytes;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The `format` tag of `config.json`.
pub const FORMAT: &str = "dexgrasp.cvae/1";
/// Weights file name in a model folder.
pub const WEIGHTS_FILE: &str = "weights.bpk";
/// Config file name in a model folder.
pub const CONFIG_FILE: &str = "config.json";

/// `config.json`: the network shape plus what training reached.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ModelFile {
    /// Always [`FORMAT`].
    pub format: String,
    /// The network.
    pub cvae: CvaeConfig,
    /// Optimiser steps the weights were trained for.
    pub steps: u64,
    /// Held-out mean fingertip error at save time, cm (absent before any validation).
    pub val_recon_cm: Option<f64>,
    /// Held-out mean absolute error per coordinate at save time, cm (Eq. 3's L1, z = μ);
    /// absent in models saved before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub val_mae_cm: Option<f64>,
    /// The Gaussian fitted to the training set's aggregate posterior, which
    /// `infer --latent-prior fitted` draws z from ([`super::prior`]); absent in models saved
    /// before it was fitted, which draw from N(0, I) either way.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub latent_prior: Option<LatentPrior>,
}

/// Writes `bytes` to `path` atomically (temporary file in the same folder, fsync, rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ModelError> {
    crate::atomic_file::write_atomic(path, bytes).map_err(|source| ModelError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Saves a network's weights as burnpack bytes at `path`.
pub fn save_weights(net: &CvaeNet, path: &Path) -> Result<(), ModelError> {
    let bytes = net
        .clone()
        .into_record()
        .into_bytes()
        .map_err(|e| ModelError::Weights {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
    write_atomic(path, &bytes)
}

/// Loads weights from `path` into a network of shape `config` on `device`.
pub fn load_weights(
    config: &CvaeConfig,
    path: &Path,
    device: &Device,
) -> Result<CvaeNet, ModelError> {
    let bytes = std::fs::read(path).map_err(|source| ModelError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let weights = |e: burn::store::RecordError| ModelError::Weights {
        path: path.to_path_buf(),
        message: format!("{e} (was it written by `train` for this config.json?)"),
    };
    let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(bytes)).map_err(weights)?;
    // Any initial values: every one is overwritten by the record.
    let template = CvaeNet::new(config, &mut ChaCha8Rng::seed_from_u64(0), device);
    template.try_load_record(record).map_err(weights)
}

/// Writes a model folder: `weights.bpk` then `config.json`.
pub fn save_model(dir: &Path, net: &CvaeNet, file: &ModelFile) -> Result<(), ModelError> {
    std::fs::create_dir_all(dir).map_err(|source| ModelError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    save_weights(net, &dir.join(WEIGHTS_FILE))?;
    let mut text = serde_json::to_string_pretty(file).expect("ModelFile serialises");
    text.push('\n');
    write_atomic(&dir.join(CONFIG_FILE), text.as_bytes())
}

/// Reads and checks a model folder's `config.json`.
pub fn read_model_file(dir: &Path) -> Result<ModelFile, ModelError> {
    let path = dir.join(CONFIG_FILE);
    let text = std::fs::read_to_string(&path).map_err(|source| ModelError::Io {
        path: path.clone(),
        source,
    })?;
    parse_model_file(&text, &path)
}

/// Parses and checks `config.json` text; `path` only labels errors.
pub fn parse_model_file(text: &str, path: &Path) -> Result<ModelFile, ModelError> {
    let config = |message: String| ModelError::Config {
        path: path.to_path_buf(),
        message,
    };
    let file: ModelFile = serde_json::from_str(text).map_err(|e| {
        config(format!(
            "{e}; expected the config.json that `train --out DIR` writes"
        ))
    })?;
    if file.format != FORMAT {
        return Err(config(format!(
            "format is {:?}, expected {FORMAT:?}",
            file.format
        )));
    }
    file.cvae
        .validate()
        .map_err(|m| config(format!("cvae: {m}")))?;
    if let Some(p) = &file.latent_prior {
        if !p.is_valid_for(file.cvae.latent) {
            return Err(config(format!(
                "latent_prior: expected a finite mean of {0} values, a lower-triangular \
                 scale of {0} rows with a positive diagonal and posteriors of {0} finite μ and \
                 σ ≥ 0 each; remove the field to draw from N(0, I)",
                file.cvae.latent
            )));
        }
    }
    Ok(file)
}

/// Loads a model folder on `device`.
pub fn load_model(dir: &Path, device: &Device) -> Result<(ModelFile, CvaeNet), ModelError> {
    let file = read_model_file(dir)?;
    let net = load_weights(&file.cvae, &dir.join(WEIGHTS_FILE), device)?;
    Ok((file, net))
}
