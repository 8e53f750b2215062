//! Training: fit the CVAE (paper §3.3.2) to certified grasps, with held-out validation,
//! loss curves (CSV + PNG), resumable checkpoints and a final model folder.
//!
//! # Determinism and resuming
//! Every random choice of step `s` (which grasps, which point subset, yaw, shift, `ε`) comes
//! from a ChaCha8 stream keyed by `(seed, s)`, and each epoch's order from `(seed, epoch)`. A
//! run resumed from the checkpoint of step `s` therefore takes exactly the steps an
//! uninterrupted run would have taken.
//!
//! The training set and its batches are in [`super::data`], checkpoints in
//! [`super::checkpoint`], the loss-curve picture in [`crate::viz::plot`]; [`run`] is the loop.

use super::checkpoint::{
    checkpoint_dir, io_err, read_checkpoint, write_checkpoint, CheckpointState, CHECKPOINT_FORMAT,
};
use super::cvae::{fingertip_distance_sum, loss, CvaeNet, KL_WEIGHT};
use super::data::{build_batch, split, validation_batches, Batch, Plan, TrainData};
use super::prior::fit_on;
use super::store::{save_model, write_atomic, ModelFile, FORMAT};
use super::{validate_cloud, CvaeConfig, ModelError, Variant};
use burn::module::{Module, ModuleMapper, Param};
use burn::optim::{GradientsAccumulator, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::time::Instant;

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
    /// Adam learning rate (paper's code: 2e-4); the peak rate under [`LrSchedule::Cosine`].
    pub learning_rate: f64,
    /// How the learning rate changes over the run.
    #[serde(default)]
    pub lr_schedule: LrSchedule,
    /// `α`, the weight of Eq. (3)'s KL term (paper's code: [`KL_WEIGHT`]).
    #[serde(default = "default_kl_weight")]
    pub kl_weight: f32,
    /// Adam's other constants.
    #[serde(default)]
    pub adam: AdamConfig,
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
            lr_schedule: LrSchedule::Constant,
            kl_weight: KL_WEIGHT,
            adam: AdamConfig::default(),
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

fn default_kl_weight() -> f32 {
    KL_WEIGHT
}

/// The learning rate as a function of the step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum LrSchedule {
    /// The same rate at every step (the original code).
    #[default]
    Constant,
    /// Cosine annealing from the rate at the first step to [`COSINE_FLOOR`] of it at the last.
    Cosine,
}

/// The fraction of the peak rate that [`LrSchedule::Cosine`] ends at.
pub const COSINE_FLOOR: f64 = 0.01;

impl LrSchedule {
    /// The rate of step `step` (0-based) of `total`, for the peak rate `peak`.
    ///
    /// # Math
    /// Cosine: `η_t = η (f + (1 − f) · ½ (1 + cos(π t / (T − 1))))`, `f` = [`COSINE_FLOOR`], so
    /// `η_0 = η` and `η_{T−1} = f η`. Past `T − 1` (a resumed run whose total shrank) it stays
    /// at `f η`.
    pub fn rate(self, peak: f64, step: u64, total: u64) -> f64 {
        match self {
            Self::Constant => peak,
            Self::Cosine => {
                let t = if total <= 1 {
                    0.0
                } else {
                    (step as f64 / (total - 1) as f64).min(1.0)
                };
                peak * (COSINE_FLOOR + (1.0 - COSINE_FLOOR) * 0.5 * (1.0 + (PI * t).cos()))
            }
        }
    }
}

/// Adam's constants besides the learning rate (burn keeps the rate out of its `AdamConfig` too:
/// it is passed to every step).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AdamConfig {
    /// Decay rate of the first-moment (mean) estimate.
    pub beta_1: f32,
    /// Decay rate of the second-moment (uncentred variance) estimate.
    pub beta_2: f32,
    /// Added to the second moment's root for stability.
    pub epsilon: f32,
}

impl Default for AdamConfig {
    /// PyTorch's defaults, those of the original code (burn's epsilon default is 1e-5).
    fn default() -> Self {
        Self {
            beta_1: 0.9,
            beta_2: 0.999,
            epsilon: 1e-8,
        }
    }
}

impl AdamConfig {
    /// burn's Adam with these constants.
    pub fn init(&self) -> ModuleOptimizer {
        burn::optim::AdamConfig::new()
            .with_beta_1(self.beta_1)
            .with_beta_2(self.beta_2)
            .with_epsilon(self.epsilon)
            .init()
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
    /// Held-out mean absolute error per coordinate, cm (z = μ); NaN in rows logged before it
    /// was recorded.
    #[serde(default = "not_recorded")]
    pub val_mae_cm: f64,
}

fn not_recorded() -> f64 {
    f64::NAN
}

/// Held-out reconstruction errors with `z = μ` (the posterior mean), in cm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Validation {
    /// Mean absolute error per coordinate: Eq. (3)'s L1 term, the figure the paper reports.
    pub mae_cm: f64,
    /// Mean Euclidean distance per fingertip.
    pub fingertip_cm: f64,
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
    /// Final held-out mean absolute error per coordinate, cm (z = μ).
    pub val_mae_cm: f64,
    /// Last logged training loss.
    pub final_loss: f64,
    /// Wall time of this process's steps, seconds (validation excluded).
    pub train_seconds: f64,
    /// Training grasps per second this process.
    pub samples_per_second: f64,
    /// The loss-curve rows.
    pub history: Vec<LogRow>,
}

/// One run as the `train` binary asks for it: the datasets, where to write, whether to
/// resume, the backend and the training config.
#[derive(Debug, Clone)]
pub struct TrainJob {
    /// gen_dataset MCAP files.
    pub datasets: Vec<PathBuf>,
    /// Output folder: the model, `loss.csv`, `loss.png`, `checkpoint/`.
    pub out: PathBuf,
    /// Continue from `out/checkpoint` when present.
    pub resume: bool,
    /// The backend the network runs on.
    pub device: Device,
    /// The training config.
    pub config: TrainConfig,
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
    if !(config.kl_weight.is_finite() && config.kl_weight >= 0.0) {
        return bad("--kl-weight must be a finite number ≥ 0".into());
    }
    let a = &config.adam;
    if !((0.0..1.0).contains(&a.beta_1)
        && (0.0..1.0).contains(&a.beta_2)
        && a.epsilon.is_finite()
        && a.epsilon > 0.0)
    {
        return bad("adam: beta_1 and beta_2 must be in [0, 1) and epsilon positive".into());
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

/// The reconstruction errors over `batches`, with `z = μ`: per coordinate (the paper's figure)
/// and per fingertip.
pub fn validate(net: &CvaeNet, cfg: &CvaeConfig, batches: &[Batch], device: &Device) -> Validation {
    let device = device.clone().inner();
    let net = net.valid().to_device(&device);
    let (mut dist, mut abs) = (0.0f64, 0.0f64);
    let mut tips = 0usize;
    for b in batches {
        let t = b.to_tensors(cfg, &device);
        let target = t.grasps.clone().expect("validation grasps");
        let fwd = net.forward(cfg, &t, true);
        abs += (fwd.prediction.clone() - target.clone())
            .abs()
            .sum()
            .into_scalar::<f32>() as f64;
        dist += fingertip_distance_sum(fwd.prediction, target).into_scalar::<f32>() as f64;
        tips += 3 * b.len();
    }
    let tips = tips.max(1) as f64;
    Validation {
        mae_cm: 100.0 * abs / (3.0 * tips),
        fingertip_cm: 100.0 * dist / tips,
    }
}

/// Adam built from [`TrainConfig::adam`].
pub fn adam(config: &TrainConfig) -> ModuleOptimizer {
    config.adam.init()
}

/// The terms of Eq. (3) for one step, as numbers.
#[derive(Debug, Clone, Copy)]
pub struct StepLoss {
    /// `10 · L_rec + α · D_KL`.
    pub total: f64,
    /// `L_rec`, metres.
    pub recon: f64,
    /// `D_KL`, nats.
    pub kl: f64,
}

/// Sub-batches a training step is cut into ([`Batch::split`]); their forward and backward
/// passes run in parallel. burn's CPU backend runs element-wise ops on one thread, and those are
/// most of a step, so parallel passes are how a step uses several cores. A fixed count keeps the
/// arithmetic the same for any thread count; 4 measured faster than 2 on 2 cores (smaller
/// graphs, better balance) for both variants.
pub const STEP_REPLICAS: usize = 4;

/// A copy of `net` whose parameters are fresh autodiff leaves with the same values and ids.
/// Two replicas' graphs share no node, so burn records and runs them independently.
fn replica(net: &CvaeNet) -> CvaeNet {
    struct Detach;
    impl ModuleMapper for Detach {
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            param.map(|t| t.detach().require_grad())
        }
    }
    net.clone().map(&mut Detach)
}

/// One optimiser step on `batch`: forward (`z = μ + σ ε`), Eq. (3), backward, Adam at rate
/// `learning_rate`. `device` must be an autodiff device holding `net`.
pub fn train_step(
    net: CvaeNet,
    optim: &mut ModuleOptimizer,
    config: &TrainConfig,
    learning_rate: f64,
    batch: &Batch,
    device: &Device,
) -> (CvaeNet, StepLoss) {
    let (grads, out) = step_gradients(&net, config, batch, device);
    (optim.step(learning_rate, net, grads), out)
}

/// The gradient of Eq. (3) on `batch` and the loss terms, computed on [`STEP_REPLICAS`]
/// sub-batches in parallel.
///
/// # Math
/// Both terms of Eq. (3) are means over the batch's rows, so for sub-batches `b` of `n_b` of the
/// `n` rows, `L = Σ_b (n_b / n) L_b` and `∇L = Σ_b (n_b / n) ∇L_b`. Each sub-batch runs on its
/// own `replica`; the gradients are summed in sub-batch order, so the result does not depend
/// on the thread count.
pub fn step_gradients(
    net: &CvaeNet,
    config: &TrainConfig,
    batch: &Batch,
    device: &Device,
) -> (GradientsParams, StepLoss) {
    let n = batch.len() as f64;
    let parts = batch.split(STEP_REPLICAS);
    let results: Vec<(GradientsParams, [f64; 3])> = parts
        .par_iter()
        .map(|part| {
            let net = replica(net);
            let t = part.to_tensors(&config.cvae, device);
            let fwd = net.forward(&config.cvae, &t, false);
            let l = loss(
                &fwd,
                t.grasps.clone().expect("training grasps"),
                config.kl_weight,
            );
            let w = part.len() as f64 / n;
            let grads = GradientsParams::from_grads(l.total.clone().mul_scalar(w).backward(), &net);
            let terms = [l.total, l.recon, l.kl].map(|v| w * v.into_scalar::<f32>() as f64);
            (grads, terms)
        })
        .collect();
    let mut sum = GradientsAccumulator::<CvaeNet>::new();
    let mut terms = [0.0; 3];
    for (grads, t) in results {
        sum.accumulate(net, grads);
        for (a, b) in terms.iter_mut().zip(t) {
            *a += b;
        }
    }
    let out = StepLoss {
        total: terms[0],
        recon: terms[1],
        kl: terms[2],
    };
    (sum.grads(), out)
}

/// `loss.csv` with one row per logged point.
fn write_csv(out: &Path, history: &[LogRow]) -> Result<(), TrainError> {
    let mut s = String::from("step,epoch,loss,recon_m,kl,val_recon_cm,val_mae_cm\n");
    for r in history {
        s.push_str(&format!(
            "{},{:.4},{:.6e},{:.6e},{:.6e},{:.4},{:.4}\n",
            r.step, r.epoch, r.loss, r.recon_m, r.kl, r.val_recon_cm, r.val_mae_cm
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
            // The cosine rate of every step depends on the run's length, so a resumed run
            // of another length would not take the steps an uninterrupted one takes.
            if config.lr_schedule == LrSchedule::Cosine && state.config.duration != config.duration
            {
                return Err(mismatch(
                    "length (--steps / --epochs), which --lr-schedule cosine spreads its rate over",
                ));
            }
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

    let mut val = history.last().map(|r: &LogRow| Validation {
        mae_cm: r.val_mae_cm,
        fingertip_cm: r.val_recon_cm,
    });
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
        let rate = config.lr_schedule.rate(config.learning_rate, step, total);
        let (next, l) = train_step(net, &mut optim, config, rate, &batch, &device);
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
            val = Some(v);
            let n = acc_n.max(1) as f64;
            history.push(LogRow {
                step: done,
                epoch: done as f64 / plan.steps_per_epoch as f64,
                loss: acc_loss / n,
                recon_m: acc_recon / n,
                kl: acc_kl / n,
                val_recon_cm: v.fingertip_cm,
                val_mae_cm: v.mae_cm,
            });
            (acc_loss, acc_recon, acc_kl, acc_n) = (0.0, 0.0, 0.0, 0);
            write_csv(out, &history)?;
            let png = loss_png(&history);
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
            val_recon_cm: val.map(|v| v.fingertip_cm),
        });
    }
    let val = match val {
        Some(v) => v,
        None => validate(&net, &config.cvae, &val_batches, &device),
    };
    let file = ModelFile {
        format: FORMAT.into(),
        cvae: config.cvae.clone(),
        steps: total,
        val_recon_cm: Some(val.fingertip_cm),
        val_mae_cm: Some(val.mae_cm),
        latent_prior: fit_on(&net, data, &split.train, config, &device),
    };
    save_model(out, &net, &file)?;
    Ok(TrainReport {
        steps: total,
        steps_this_run: total.saturating_sub(start),
        resumed_from: start,
        train_grasps: split.train.len(),
        val_grasps: split.val.len(),
        val_evaluated,
        val_recon_cm: val.fingertip_cm,
        val_mae_cm: val.mae_cm,
        final_loss: history.last().map_or(last_loss, |r| r.loss),
        train_seconds,
        samples_per_second: samples as f64 / train_seconds.max(1e-9),
        history,
    })
}

/// The loss curves as a PNG: training loss against step, held-out error (cm) against step.
fn loss_png(history: &[LogRow]) -> Vec<u8> {
    let loss: Vec<(f64, f64)> = history.iter().map(|r| (r.step as f64, r.loss)).collect();
    let val: Vec<(f64, f64)> = history
        .iter()
        .map(|r| (r.step as f64, r.val_recon_cm))
        .collect();
    crate::viz::plot::loss_png(&loss, &val)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cosine_rate_starts_at_the_peak_halves_midway_and_ends_at_the_floor() {
        let (peak, total) = (5e-4, 1001);
        let s = LrSchedule::Cosine;
        assert_eq!(s.rate(peak, 0, total), peak);
        let mid = peak * (COSINE_FLOOR + (1.0 - COSINE_FLOOR) * 0.5);
        assert!((s.rate(peak, 500, total) - mid).abs() < 1e-15);
        assert!((s.rate(peak, 1000, total) - COSINE_FLOOR * peak).abs() < 1e-15);
        assert!((s.rate(peak, 5000, total) - COSINE_FLOOR * peak).abs() < 1e-15);
        let rates: Vec<f64> = (0..total).map(|t| s.rate(peak, t, total)).collect();
        assert!(rates.windows(2).all(|w| w[1] <= w[0]), "not decreasing");
        assert_eq!(s.rate(peak, 0, 1), peak);
        assert!((0..total).all(|t| LrSchedule::Constant.rate(peak, t, total) == peak));
    }

    #[test]
    fn a_config_written_before_the_schedule_and_alpha_existed_reads_as_the_original_code() {
        let mut old = serde_json::to_value(TrainConfig::default()).unwrap();
        let map = old.as_object_mut().unwrap();
        assert!(map.remove("lr_schedule").is_some() && map.remove("kl_weight").is_some());
        let back: TrainConfig = serde_json::from_value(old).unwrap();
        assert_eq!(back.lr_schedule, LrSchedule::Constant);
        assert_eq!(back.kl_weight, KL_WEIGHT);
        assert_eq!(back, TrainConfig::default());
    }
}
