//! `train`: fit the CVAE (paper §3.3.2) to certified grasps, with held-out validation,
//! loss curves (CSV + PNG), resumable checkpoints and a final model folder.
//!
//! # Determinism and resuming
//! Every random choice of step `s` (which grasps, which point subset, yaw, shift, `ε`) comes
//! from a ChaCha8 stream keyed by `(seed, s)`, and each epoch's order from `(seed, epoch)`. A
//! run resumed from the checkpoint of step `s` therefore takes exactly the steps an
//! uninterrupted run would have taken.

use crate::math::{Point3, Vec3};
use crate::model::cvae::{fingertip_distance_sum, loss, CvaeNet};
use crate::model::data::{
    standard_normal, subsample_centred, Augmentation, Batch, Fingertips, GroupedCloud,
};
use crate::model::store::{
    load_weights, save_model, save_weights, write_atomic, ModelFile, FORMAT,
};
use crate::model::{validate_cloud, CvaeConfig, ModelError, Variant};
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use burn::tensor::Bytes;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// One cloud of the training data (world frame).
#[derive(Debug, Clone)]
pub struct TrainCloud {
    /// Catalogue name of the object, for `--holdout-object`.
    pub object: String,
    /// Points, metres.
    pub points: Vec<Point3>,
    /// Unit outward normals, one per point.
    pub normals: Vec<Vec3>,
}

/// One certified grasp: the index of its cloud and its contact points (thumb, index, middle).
#[derive(Debug, Clone)]
pub struct TrainGrasp {
    /// Index into [`TrainData::clouds`].
    pub cloud: usize,
    /// Contact points, world frame, metres.
    pub contacts: [Point3; 3],
}

/// An in-memory training set.
#[derive(Debug, Clone, Default)]
pub struct TrainData {
    /// The clouds.
    pub clouds: Vec<TrainCloud>,
    /// The grasps.
    pub grasps: Vec<TrainGrasp>,
}

/// How long to train.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Duration {
    /// Passes over the training grasps.
    Epochs(u64),
    /// Optimiser steps.
    Steps(u64),
}

/// Everything `train` needs besides the data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// The network.
    pub cvae: CvaeConfig,
    /// Grasps per optimiser step.
    pub batch: usize,
    /// SharedCloud only: grasps that share one cloud instance (one augmentation, one
    /// PointNet++ pass) within a batch.
    pub grasps_per_cloud: usize,
    /// Adam learning rate (paper's code: 2e-4).
    pub learning_rate: f64,
    /// Training length.
    pub duration: Duration,
    /// Seed of every random choice.
    pub seed: u64,
    /// Fraction of grasps held out for validation (ignored with `holdout_object`).
    pub val_fraction: f64,
    /// Hold out every grasp of this object instead (generalisation to an unseen object).
    pub holdout_object: Option<String>,
    /// At most this many held-out grasps are evaluated (a fixed random subset).
    pub val_max: usize,
    /// Augmentation: maximum horizontal shift, metres (yaw is always uniform).
    pub max_shift: f32,
    /// Validate, log and plot every this many steps (and at the end).
    pub val_every: u64,
    /// Write a checkpoint every this many steps (and at the end).
    pub checkpoint_every: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            cvae: CvaeConfig::default(),
            batch: 32,
            grasps_per_cloud: 8,
            learning_rate: 2e-4,
            duration: Duration::Epochs(10),
            seed: 0,
            val_fraction: 0.1,
            holdout_object: None,
            val_max: 512,
            max_shift: 0.05,
            val_every: 100,
            checkpoint_every: 500,
        }
    }
}

/// Errors of the training stage.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TrainError {
    /// The model stage failed (I/O, weights, a bad cloud).
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A dataset file could not be read.
    #[error(transparent)]
    Dataset(#[from] crate::dataset::DatasetError),
    /// The training set or the config cannot be used.
    #[error("{0}")]
    Invalid(String),
    /// The checkpoint in `--out` does not belong to this run.
    #[error("{path}: {message}")]
    Checkpoint {
        /// The checkpoint's state file.
        path: PathBuf,
        /// What differs and the fix.
        message: String,
    },
}

/// One logged point of the loss curves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogRow {
    /// Steps done.
    pub step: u64,
    /// Epochs done (fractional).
    pub epoch: f64,
    /// Mean Eq. (3) loss over the steps since the previous row.
    pub loss: f64,
    /// Mean `L_rec` (metres) over those steps.
    pub recon_m: f64,
    /// Mean `D_KL` (nats) over those steps.
    pub kl: f64,
    /// Held-out mean fingertip distance, cm (z = μ).
    pub val_recon_cm: f64,
}

/// Progress passed to the caller after every step.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    /// Steps done.
    pub step: u64,
    /// Steps in the whole run.
    pub total: u64,
    /// The latest step's loss.
    pub loss: f64,
    /// The latest validation, cm.
    pub val_recon_cm: Option<f64>,
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct TrainReport {
    /// Steps in the run (including those before a resume).
    pub steps: u64,
    /// Steps this process took.
    pub steps_this_run: u64,
    /// Step this process started from (0 without `--resume`).
    pub resumed_from: u64,
    /// Grasps used for training / validation.
    pub train_grasps: usize,
    /// Held-out grasps (all of them, before `val_max`).
    pub val_grasps: usize,
    /// Held-out grasps evaluated.
    pub val_evaluated: usize,
    /// Final held-out mean fingertip distance, cm (z = μ).
    pub val_recon_cm: f64,
    /// Last logged training loss.
    pub final_loss: f64,
    /// Wall time of this process's steps, seconds (validation excluded).
    pub train_seconds: f64,
    /// Training grasps per second this process.
    pub samples_per_second: f64,
    /// The loss-curve rows.
    pub history: Vec<LogRow>,
}

/// The state saved beside a checkpoint's weights.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct CheckpointState {
    format: String,
    step: u64,
    config: TrainConfig,
    train_grasps: usize,
    val_grasps: usize,
    history: Vec<LogRow>,
}

const CHECKPOINT_FORMAT: &str = "dexgrasp.train-checkpoint/1";

/// Reads gen_dataset MCAP files into one training set. Cloud ids are per file, so each
/// file's clouds are renumbered; a grasp whose cloud is missing is an error naming the file.
pub fn load_datasets(paths: &[PathBuf]) -> Result<TrainData, TrainError> {
    let mut data = TrainData::default();
    for path in paths {
        let ds = crate::dataset::read_dataset(path)?;
        let mut index = std::collections::HashMap::new();
        for c in ds.clouds {
            index.insert(c.cloud_id, data.clouds.len());
            data.clouds.push(TrainCloud {
                object: c.object,
                points: c.points,
                normals: c.normals,
            });
        }
        for (i, g) in ds.grasps.iter().enumerate() {
            let cloud = *index.get(&g.cloud_id).ok_or_else(|| {
                TrainError::Invalid(format!(
                    "{}: grasp {i} names cloud_id {} but the file has no such cloud; regenerate it with gen_dataset",
                    path.display(),
                    g.cloud_id
                ))
            })?;
            data.grasps.push(TrainGrasp {
                cloud,
                contacts: g.contact_points(),
            });
        }
    }
    Ok(data)
}

/// Train/validation split: grasp indices.
#[derive(Debug, Clone)]
pub struct Split {
    /// Training grasps.
    pub train: Vec<usize>,
    /// Held-out grasps.
    pub val: Vec<usize>,
}

/// Splits by grasp (a seeded shuffle; `val_fraction` of them held out, at least one), or by
/// object with `holdout_object`.
pub fn split(data: &TrainData, config: &TrainConfig) -> Result<Split, TrainError> {
    let n = data.grasps.len();
    if let Some(object) = &config.holdout_object {
        let (val, train): (Vec<usize>, Vec<usize>) =
            (0..n).partition(|&i| &data.clouds[data.grasps[i].cloud].object == object);
        if val.is_empty() {
            let mut names: Vec<&str> = data.clouds.iter().map(|c| c.object.as_str()).collect();
            names.sort_unstable();
            names.dedup();
            return Err(TrainError::Invalid(format!(
                "--holdout-object {object}: no grasp of that object in the dataset (objects: {})",
                names.join(", ")
            )));
        }
        if train.is_empty() {
            return Err(TrainError::Invalid(format!(
                "--holdout-object {object}: every grasp is of that object, none is left to train on"
            )));
        }
        return Ok(Split { train, val });
    }
    if n < 2 {
        return Err(TrainError::Invalid(format!(
            "the dataset has {n} grasp(s); training needs at least 2 (one held out)"
        )));
    }
    let mut idx: Vec<usize> = (0..n).collect();
    idx.shuffle(&mut ChaCha8Rng::seed_from_u64(config.seed ^ 0x5EED_5EED));
    let n_val = ((config.val_fraction * n as f64).round() as usize).clamp(1, n - 1);
    let val = idx[..n_val].to_vec();
    let train = idx[n_val..].to_vec();
    Ok(Split { train, val })
}

fn check(data: &TrainData, config: &TrainConfig) -> Result<(), TrainError> {
    config
        .cvae
        .validate()
        .map_err(|m| TrainError::Invalid(format!("model config: {m}")))?;
    let bad = |m: String| Err(TrainError::Invalid(m));
    if config.batch == 0 {
        return bad("--batch must be at least 1".into());
    }
    if config.cvae.variant == Variant::SharedCloud
        && (config.grasps_per_cloud == 0 || !config.batch.is_multiple_of(config.grasps_per_cloud))
    {
        return bad(format!(
            "--grasps-per-cloud {} must divide --batch {}",
            config.grasps_per_cloud, config.batch
        ));
    }
    if !(config.learning_rate.is_finite() && config.learning_rate > 0.0) {
        return bad("--lr must be a positive number".into());
    }
    if !(0.0..1.0).contains(&config.val_fraction) {
        return bad("--val-fraction must be in [0, 1)".into());
    }
    if !(config.max_shift.is_finite() && config.max_shift >= 0.0) {
        return bad("--max-shift must be a non-negative length in metres".into());
    }
    if config.val_every == 0 || config.checkpoint_every == 0 || config.val_max == 0 {
        return bad("--val-every, --checkpoint-every and --val-max must be at least 1".into());
    }
    match config.duration {
        Duration::Epochs(0) | Duration::Steps(0) => {
            return bad("--epochs / --steps must be at least 1".into())
        }
        _ => {}
    }
    for (i, c) in data.clouds.iter().enumerate() {
        validate_cloud(&c.points, &c.normals)
            .map_err(|e| TrainError::Invalid(format!("cloud {i} ({}): {e}", c.object)))?;
    }
    for (i, g) in data.grasps.iter().enumerate() {
        if g.cloud >= data.clouds.len() {
            return bad(format!(
                "grasp {i} names cloud {} but there are {}",
                g.cloud,
                data.clouds.len()
            ));
        }
        if !g.contacts.iter().all(|p| p.iter().all(|v| v.is_finite())) {
            return bad(format!("grasp {i}: a contact point is not finite"));
        }
    }
    Ok(())
}

/// Each epoch's batches, as lists of grasp indices grouped by shared cloud instance.
struct Plan {
    train: Vec<usize>,
    /// Training grasps grouped by cloud (for SharedCloud).
    by_cloud: Vec<Vec<usize>>,
    steps_per_epoch: u64,
}

impl Plan {
    fn new(data: &TrainData, train: &[usize], config: &TrainConfig) -> Self {
        let mut map: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
        for &g in train {
            map.entry(data.grasps[g].cloud).or_default().push(g);
        }
        let by_cloud: Vec<Vec<usize>> = map.into_values().collect();
        let steps_per_epoch = match config.cvae.variant {
            Variant::PerGrasp => train.len().div_ceil(config.batch),
            Variant::SharedCloud => {
                let chunks: usize = by_cloud
                    .iter()
                    .map(|g| g.len().div_ceil(config.grasps_per_cloud))
                    .sum();
                chunks.div_ceil(config.batch / config.grasps_per_cloud)
            }
        } as u64;
        Self {
            train: train.to_vec(),
            by_cloud,
            steps_per_epoch: steps_per_epoch.max(1),
        }
    }

    /// The batches of `epoch`: each batch a list of groups sharing one cloud instance.
    fn epoch(&self, epoch: u64, config: &TrainConfig) -> Vec<Vec<Vec<usize>>> {
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        rng.set_stream(epoch.wrapping_mul(2) + 1);
        match config.cvae.variant {
            Variant::PerGrasp => {
                let mut order = self.train.clone();
                order.shuffle(&mut rng);
                order
                    .chunks(config.batch)
                    .map(|b| b.iter().map(|&g| vec![g]).collect())
                    .collect()
            }
            Variant::SharedCloud => {
                let mut chunks = Vec::new();
                for grasps in &self.by_cloud {
                    let mut g = grasps.clone();
                    g.shuffle(&mut rng);
                    chunks.extend(g.chunks(config.grasps_per_cloud).map(<[usize]>::to_vec));
                }
                chunks.shuffle(&mut rng);
                chunks
                    .chunks(config.batch / config.grasps_per_cloud)
                    .map(<[Vec<usize>]>::to_vec)
                    .collect()
            }
        }
    }
}

/// Grasp contacts in a cloud instance's network frame: minus the centroid, then augmented.
fn grasp_in_frame(contacts: &[Point3; 3], centroid: &[f64; 3], aug: &Augmentation) -> Fingertips {
    contacts.map(|p| {
        aug.apply([
            (p.x - centroid[0]) as f32,
            (p.y - centroid[1]) as f32,
            (p.z - centroid[2]) as f32,
        ])
    })
}

/// Builds one training batch: each group of grasp indices (all of one cloud) gets one cloud
/// instance (subset, centring, augmentation); every grasp gets its `ε`.
pub fn build_batch(
    data: &TrainData,
    groups: &[Vec<usize>],
    config: &TrainConfig,
    rng: &mut ChaCha8Rng,
) -> Batch {
    assemble_batch(data, groups, config, rng, true)
}

/// One batch of `groups`: with `augment`, a random yaw and shift per cloud instance and a random
/// `ε` per grasp (training); without, the plain centred clouds and `ε = 0`, i.e. `z = μ`
/// (validation).
fn assemble_batch(
    data: &TrainData,
    groups: &[Vec<usize>],
    config: &TrainConfig,
    rng: &mut ChaCha8Rng,
    augment: bool,
) -> Batch {
    let cfg = &config.cvae;
    let mut batch = Batch {
        clouds: Vec::new(),
        cloud_of: Vec::new(),
        grasps: Vec::new(),
        eps: Vec::new(),
    };
    for group in groups {
        let cloud = &data.clouds[data.grasps[group[0]].cloud];
        let (mut net_cloud, centroid) =
            subsample_centred(&cloud.points, &cloud.normals, cfg.num_points, rng);
        let aug = if augment {
            let aug = Augmentation::random(config.max_shift, rng);
            aug.apply_cloud(&mut net_cloud);
            aug
        } else {
            Augmentation::NONE
        };
        let k = batch.clouds.len();
        batch.clouds.push(GroupedCloud::new(net_cloud, cfg));
        for &g in group {
            batch.cloud_of.push(k);
            batch
                .grasps
                .push(grasp_in_frame(&data.grasps[g].contacts, &centroid, &aug));
        }
    }
    batch.eps = if augment {
        standard_normal(batch.len() * cfg.latent, rng)
    } else {
        vec![0.0; batch.len() * cfg.latent]
    };
    batch
}

/// The fixed validation batches: one un-augmented cloud instance per cloud, `z = μ`.
fn validation_batches(data: &TrainData, val: &[usize], config: &TrainConfig) -> Vec<Batch> {
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    rng.set_stream(0);
    let mut chosen = val.to_vec();
    if chosen.len() > config.val_max {
        chosen.shuffle(&mut rng);
        chosen.truncate(config.val_max);
    }
    let mut map: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for g in chosen {
        map.entry(data.grasps[g].cloud).or_default().push(g);
    }
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for (_, grasps) in map {
        groups.extend(grasps.chunks(config.batch).map(<[usize]>::to_vec));
    }
    // Pack whole groups into batches of at most `batch` grasps.
    let mut batches = Vec::new();
    let mut current: Vec<Vec<usize>> = Vec::new();
    let mut size = 0;
    for g in groups {
        if size + g.len() > config.batch && !current.is_empty() {
            batches.push(assemble_batch(data, &current, config, &mut rng, false));
            current.clear();
            size = 0;
        }
        size += g.len();
        current.push(g);
    }
    if !current.is_empty() {
        batches.push(assemble_batch(data, &current, config, &mut rng, false));
    }
    batches
}

/// Mean fingertip distance (cm) over `batches`, with `z = μ` (the reconstruction error the
/// paper reports).
pub fn validate(net: &CvaeNet, cfg: &CvaeConfig, batches: &[Batch], device: &Device) -> f64 {
    let device = device.clone().inner();
    let net = net.valid().to_device(&device);
    let mut sum = 0.0f64;
    let mut count = 0usize;
    for b in batches {
        let t = b.to_tensors(cfg, &device);
        let target = t.grasps.clone().expect("validation grasps");
        let fwd = net.forward(cfg, &t, true);
        sum += fingertip_distance_sum(fwd.prediction, target).into_scalar::<f32>() as f64;
        count += 3 * b.len();
    }
    100.0 * sum / count.max(1) as f64
}

/// Paths inside `--out`.
fn checkpoint_dir(out: &Path) -> PathBuf {
    out.join("checkpoint")
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> ModelError + '_ {
    move |source| ModelError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes a checkpoint folder atomically: a fresh temporary folder, then renamed over the old.
fn write_checkpoint(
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
fn read_checkpoint(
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

/// Adam with PyTorch's epsilon 1e-8 (the original code's optimiser; burn's default is 1e-5).
pub fn adam(_config: &TrainConfig) -> ModuleOptimizer {
    AdamConfig::new().with_epsilon(1e-8).init()
}

/// The terms of Eq. (3) for one step, as numbers.
#[derive(Debug, Clone, Copy)]
pub struct StepLoss {
    /// `10 · L_rec + 0.01 · D_KL`.
    pub total: f64,
    /// `L_rec`, metres.
    pub recon: f64,
    /// `D_KL`, nats.
    pub kl: f64,
}

/// One optimiser step on `batch`: forward (`z = μ + σ ε`), Eq. (3), backward, Adam.
/// `device` must be an autodiff device holding `net`.
pub fn train_step(
    net: CvaeNet,
    optim: &mut ModuleOptimizer,
    config: &TrainConfig,
    batch: &Batch,
    device: &Device,
) -> (CvaeNet, StepLoss) {
    let t = batch.to_tensors(&config.cvae, device);
    let fwd = net.forward(&config.cvae, &t, false);
    let l = loss(&fwd, t.grasps.clone().expect("training grasps"));
    let grads = GradientsParams::from_grads(l.total.backward(), &net);
    let net = optim.step(config.learning_rate, net, grads);
    let out = StepLoss {
        total: l.total.into_scalar::<f32>() as f64,
        recon: l.recon.into_scalar::<f32>() as f64,
        kl: l.kl.into_scalar::<f32>() as f64,
    };
    (net, out)
}

/// `loss.csv` with one row per logged point.
fn write_csv(out: &Path, history: &[LogRow]) -> Result<(), TrainError> {
    let mut s = String::from("step,epoch,loss,recon_m,kl,val_recon_cm\n");
    for r in history {
        s.push_str(&format!(
            "{},{:.4},{:.6e},{:.6e},{:.6e},{:.4}\n",
            r.step, r.epoch, r.loss, r.recon_m, r.kl, r.val_recon_cm
        ));
    }
    Ok(write_atomic(&out.join("loss.csv"), s.as_bytes())?)
}

/// Trains on `data`, writing checkpoints, `loss.csv`, `loss.png` and the model folder to `out`.
///
/// With `resume`, continues from `out/checkpoint` when present (its config must match).
/// `progress` is called after every step.
pub fn run(
    data: &TrainData,
    config: &TrainConfig,
    out: &Path,
    resume: bool,
    device: &Device,
    mut progress: impl FnMut(&Progress),
) -> Result<TrainReport, TrainError> {
    check(data, config)?;
    let device = device.clone().autodiff();
    let split = split(data, config)?;
    let plan = Plan::new(data, &split.train, config);
    let total = match config.duration {
        Duration::Steps(s) => s,
        Duration::Epochs(e) => e * plan.steps_per_epoch,
    };
    std::fs::create_dir_all(out).map_err(io_err(out))?;
    let val_batches = validation_batches(data, &split.val, config);
    let val_evaluated: usize = val_batches.iter().map(Batch::len).sum();

    let mut history = Vec::new();
    let mut start = 0;
    let (mut net, mut optim) = match resume
        .then(|| read_checkpoint(out, &device))
        .transpose()?
        .flatten()
    {
        Some((state, net, optim)) => {
            let path = checkpoint_dir(out).join("state.json");
            let mismatch = |what: &str| {
                TrainError::Checkpoint {
                path: path.clone(),
                message: format!("the checkpoint was made with a different {what}; rerun with the same arguments or without --resume into a fresh --out"),
            }
            };
            let mut same = state.config.clone();
            same.duration = config.duration;
            same.val_every = config.val_every;
            same.checkpoint_every = config.checkpoint_every;
            if same.cvae != config.cvae {
                return Err(mismatch("model config (--variant or size)"));
            }
            if same != *config {
                return Err(mismatch(
                    "training config (batch, seed, lr, split or augmentation)",
                ));
            }
            if state.train_grasps != split.train.len() || state.val_grasps != split.val.len() {
                return Err(mismatch("dataset"));
            }
            start = state.step;
            history = state.history;
            (net, optim)
        }
        None => {
            let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
            rng.set_stream(u64::MAX);
            (CvaeNet::new(&config.cvae, &mut rng, &device), adam(config))
        }
    };

    let mut val_cm = history.last().map(|r: &LogRow| r.val_recon_cm);
    let (mut acc_loss, mut acc_recon, mut acc_kl, mut acc_n) = (0.0, 0.0, 0.0, 0u64);
    let mut epoch_cache: Option<(u64, Vec<Vec<Vec<usize>>>)> = None;
    let mut train_seconds = 0.0;
    let mut samples = 0usize;
    let mut last_loss = history.last().map_or(f64::NAN, |r| r.loss);
    for step in start..total {
        let t0 = Instant::now();
        let epoch = step / plan.steps_per_epoch;
        if epoch_cache.as_ref().map(|(e, _)| *e) != Some(epoch) {
            epoch_cache = Some((epoch, plan.epoch(epoch, config)));
        }
        let batches = &epoch_cache.as_ref().expect("cached").1;
        let groups = &batches[(step % plan.steps_per_epoch) as usize % batches.len()];
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        rng.set_stream(step.wrapping_mul(2) + 2);
        let batch = build_batch(data, groups, config, &mut rng);
        let (next, l) = train_step(net, &mut optim, config, &batch, &device);
        net = next;
        last_loss = l.total;
        acc_loss += l.total;
        acc_recon += l.recon;
        acc_kl += l.kl;
        acc_n += 1;
        train_seconds += t0.elapsed().as_secs_f64();
        samples += batch.len();

        let done = step + 1;
        if done.is_multiple_of(config.val_every) || done == total {
            let v = validate(&net, &config.cvae, &val_batches, &device);
            val_cm = Some(v);
            let n = acc_n.max(1) as f64;
            history.push(LogRow {
                step: done,
                epoch: done as f64 / plan.steps_per_epoch as f64,
                loss: acc_loss / n,
                recon_m: acc_recon / n,
                kl: acc_kl / n,
                val_recon_cm: v,
            });
            (acc_loss, acc_recon, acc_kl, acc_n) = (0.0, 0.0, 0.0, 0);
            write_csv(out, &history)?;
            let png = plot::loss_png(&history);
            write_atomic(&out.join("loss.png"), &png)?;
        }
        if done.is_multiple_of(config.checkpoint_every) || done == total {
            let state = CheckpointState {
                format: CHECKPOINT_FORMAT.into(),
                step: done,
                config: config.clone(),
                train_grasps: split.train.len(),
                val_grasps: split.val.len(),
                history: history.clone(),
            };
            write_checkpoint(out, &net, &optim, &state)?;
        }
        progress(&Progress {
            step: done,
            total,
            loss: last_loss,
            val_recon_cm: val_cm,
        });
    }
    let val_recon_cm = match val_cm {
        Some(v) => v,
        None => validate(&net, &config.cvae, &val_batches, &device),
    };
    let file = ModelFile {
        format: FORMAT.into(),
        cvae: config.cvae.clone(),
        steps: total,
        val_recon_cm: Some(val_recon_cm),
    };
    save_model(out, &net, &file)?;
    Ok(TrainReport {
        steps: total,
        steps_this_run: total.saturating_sub(start),
        resumed_from: start,
        train_grasps: split.train.len(),
        val_grasps: split.val.len(),
        val_evaluated,
        val_recon_cm,
        final_loss: history.last().map_or(last_loss, |r| r.loss),
        train_seconds,
        samples_per_second: samples as f64 / train_seconds.max(1e-9),
        history,
    })
}

/// The loss curves as a PNG: training loss (log scale) on the left, held-out fingertip error
/// (cm) on the right, with labelled axes.
mod plot {
    use super::LogRow;

    const W: usize = 900;
    const H: usize = 360;

    struct Canvas {
        px: Vec<u8>,
    }

    impl Canvas {
        fn set(&mut self, x: i64, y: i64, c: [u8; 3]) {
            if x >= 0 && y >= 0 && (x as usize) < W && (y as usize) < H {
                let i = 3 * (y as usize * W + x as usize);
                self.px[i..i + 3].copy_from_slice(&c);
            }
        }

        fn line(&mut self, (x0, y0): (f64, f64), (x1, y1): (f64, f64), c: [u8; 3]) {
            let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
            for i in 0..=n {
                let t = i as f64 / n as f64;
                let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
                self.set(x.round() as i64, y.round() as i64, c);
                self.set(x.round() as i64, y.round() as i64 + 1, c);
            }
        }

        /// 3×5 pixel glyphs scaled ×2, for numbers and short labels.
        fn text(&mut self, x: i64, y: i64, s: &str, c: [u8; 3]) {
            let mut cx = x;
            for ch in s.chars() {
                let g = glyph(ch);
                for (row, bits) in g.iter().enumerate() {
                    for col in 0..3 {
                        if bits & (4 >> col) != 0 {
                            for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                                self.set(cx + 2 * col as i64 + dx, y + 2 * row as i64 + dy, c);
                            }
                        }
                    }
                }
                cx += 8;
            }
        }
    }

    fn glyph(c: char) -> [u8; 5] {
        match c.to_ascii_lowercase() {
            '0' => [7, 5, 5, 5, 7],
            '1' => [2, 6, 2, 2, 7],
            '2' => [7, 1, 7, 4, 7],
            '3' => [7, 1, 3, 1, 7],
            '4' => [5, 5, 7, 1, 1],
            '5' => [7, 4, 7, 1, 7],
            '6' => [7, 4, 7, 5, 7],
            '7' => [7, 1, 1, 1, 1],
            '8' => [7, 5, 7, 5, 7],
            '9' => [7, 5, 7, 1, 7],
            '.' => [0, 0, 0, 0, 2],
            '-' => [0, 0, 7, 0, 0],
            '+' => [0, 2, 7, 2, 0],
            '(' => [1, 2, 2, 2, 1],
            ')' => [4, 2, 2, 2, 4],
            'a' => [2, 5, 7, 5, 5],
            'c' => [7, 4, 4, 4, 7],
            'd' => [6, 5, 5, 5, 6],
            'e' => [7, 4, 6, 4, 7],
            'h' => [5, 5, 7, 5, 5],
            'i' => [7, 2, 2, 2, 7],
            'l' => [4, 4, 4, 4, 7],
            'm' => [5, 7, 7, 5, 5],
            'n' => [6, 5, 5, 5, 5],
            'o' => [7, 5, 5, 5, 7],
            'p' => [7, 5, 7, 4, 4],
            'r' => [6, 5, 6, 5, 5],
            's' => [7, 4, 7, 1, 7],
            't' => [7, 2, 2, 2, 2],
            'v' => [5, 5, 5, 5, 2],
            'x' => [5, 5, 2, 5, 5],
            'g' => [7, 4, 5, 5, 7],
            _ => [0, 0, 0, 0, 0],
        }
    }

    fn fmt(v: f64) -> String {
        if v != 0.0 && (v.abs() >= 1e4 || v.abs() < 1e-2) {
            format!("{v:.1e}")
        } else {
            format!("{v:.3}")
        }
    }

    /// Draws one panel at `x0` of width `w`: axes, min/max labels, the curve.
    fn panel(
        cv: &mut Canvas,
        x0: f64,
        w: f64,
        title: &str,
        pts: &[(f64, f64)],
        log: bool,
        colour: [u8; 3],
    ) {
        let (top, bottom) = (40.0, H as f64 - 40.0);
        let (left, right) = (x0 + 70.0, x0 + w - 20.0);
        let axis = [60, 60, 60];
        cv.line((left, top), (left, bottom), axis);
        cv.line((left, bottom), (right, bottom), axis);
        cv.text(left as i64, 12, title, [0, 0, 0]);
        let pts: Vec<(f64, f64)> = pts
            .iter()
            .filter(|p| p.1.is_finite() && (!log || p.1 > 0.0))
            .copied()
            .collect();
        if pts.is_empty() {
            return;
        }
        let tf = |v: f64| if log { v.log10() } else { v };
        let (xmin, xmax) = (0.0, pts.iter().map(|p| p.0).fold(1.0, f64::max));
        let ymin = pts.iter().map(|p| tf(p.1)).fold(f64::INFINITY, f64::min);
        let mut ymax = pts
            .iter()
            .map(|p| tf(p.1))
            .fold(f64::NEG_INFINITY, f64::max);
        if ymax - ymin < 1e-12 {
            ymax = ymin + 1.0;
        }
        let map = |(x, y): (f64, f64)| {
            (
                left + (x - xmin) / (xmax - xmin) * (right - left),
                bottom - (tf(y) - ymin) / (ymax - ymin) * (bottom - top),
            )
        };
        let inv = |t: f64| if log { 10f64.powf(t) } else { t };
        cv.text(x0 as i64 + 4, top as i64 - 4, &fmt(inv(ymax)), axis);
        cv.text(x0 as i64 + 4, bottom as i64 - 10, &fmt(inv(ymin)), axis);
        cv.text(left as i64 - 4, bottom as i64 + 8, "0", axis);
        let last = format!("{} steps", xmax as u64);
        cv.text(
            right as i64 - 8 * last.len() as i64,
            bottom as i64 + 8,
            &last,
            axis,
        );
        if pts.len() == 1 {
            let (x, y) = map(pts[0]);
            cv.line((x - 3.0, y), (x + 3.0, y), colour);
        }
        for w in pts.windows(2) {
            cv.line(map(w[0]), map(w[1]), colour);
        }
    }

    /// Encodes the two panels as an RGB PNG.
    pub(super) fn loss_png(history: &[LogRow]) -> Vec<u8> {
        let mut cv = Canvas {
            px: vec![255; 3 * W * H],
        };
        let loss: Vec<(f64, f64)> = history.iter().map(|r| (r.step as f64, r.loss)).collect();
        let val: Vec<(f64, f64)> = history
            .iter()
            .map(|r| (r.step as f64, r.val_recon_cm))
            .collect();
        panel(
            &mut cv,
            0.0,
            W as f64 / 2.0,
            "train loss (log)",
            &loss,
            true,
            [30, 90, 200],
        );
        panel(
            &mut cv,
            W as f64 / 2.0,
            W as f64 / 2.0,
            "val recon (cm)",
            &val,
            false,
            [200, 60, 30],
        );
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, W as u32, H as u32);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut writer = enc.write_header().expect("in-memory PNG header");
            writer.write_image_data(&cv.px).expect("in-memory PNG data");
        }
        out
    }
}
