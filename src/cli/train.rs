//! The `train` binary's arguments and their translation into a [`TrainJob`].

use crate::model::cvae::KL_WEIGHT;
use crate::model::training::{Duration, LrSchedule, TrainConfig, TrainError, TrainJob};
use crate::model::{CvaeConfig, Variant};
use clap::{Parser, ValueEnum};
use std::path::PathBuf;

/// Train the PointNet++ conditional VAE that proposes thumb, index and middle fingertip
/// contacts from an object point cloud (paper §3.3.2), on datasets written by gen_dataset.
///
/// Loss: 10 · L1 reconstruction + α · KL (Eq. 3; α = --kl-weight, 0.01 by default), Adam.
/// Each step's clouds are subsampled to --points points, centred, turned by a random yaw and
/// shifted by up to --max-shift (the grasp with them). Writes to --out: the model (weights.bpk + config.json, for
/// `infer --model DIR`), loss.csv and loss.png, and checkpoint/ for --resume. The last line
/// printed is `val_recon_cm: X`, the held-out mean fingertip distance in cm (z = μ).
#[derive(Parser, Debug)]
#[command(version, about, long_about, after_help = super::EXIT_CODES_HELP, allow_negative_numbers = true)]
pub struct TrainArgs {
    /// Dataset MCAP file(s) from gen_dataset (repeat the flag for several).
    #[arg(long, required = true)]
    pub dataset: Vec<PathBuf>,
    /// Output folder for the model (weights plus config), checkpoints and loss curves.
    #[arg(long)]
    pub out: PathBuf,
    /// Number of epochs (passes over the training grasps) [default: 10].
    #[arg(long, conflicts_with = "steps", value_parser = super::positive_int::<u64>)]
    pub epochs: Option<u64>,
    /// Number of optimiser steps.
    #[arg(long, value_parser = super::positive_int::<u64>)]
    pub steps: Option<u64>,
    /// Batch size (grasps per step).
    #[arg(long, default_value_t = 32, value_parser = super::positive_int::<usize>)]
    pub batch: usize,
    /// Random seed (split, weights, batches, augmentation).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Resume from the checkpoint in --out (same arguments; --epochs/--steps may grow, except
    /// under --lr-schedule cosine).
    #[arg(long)]
    pub resume: bool,
    /// Hold out every grasp of this object for validation, to test generalisation to an
    /// unseen object (instead of a random --val-fraction of grasps).
    #[arg(long, value_name = "NAME")]
    pub holdout_object: Option<String>,
    /// Fraction of grasps held out for validation.
    #[arg(long, default_value_t = 0.1, value_parser = super::fraction)]
    pub val_fraction: f64,
    /// Evaluate at most this many held-out grasps (a fixed random subset).
    #[arg(long, default_value_t = 512)]
    pub val_max: usize,
    /// Network structure: per-grasp (the paper's) or shared-cloud (one PointNet++ pass per
    /// cloud, shared by --grasps-per-cloud grasps of a batch).
    #[arg(long, value_enum, default_value_t = Variant::PerGrasp)]
    pub variant: Variant,
    /// shared-cloud only: grasps per cloud instance within a batch (must divide --batch).
    #[arg(long, default_value_t = 8, value_parser = super::positive_int::<usize>)]
    pub grasps_per_cloud: usize,
    /// Adam learning rate (the peak rate under --lr-schedule cosine).
    #[arg(long, default_value_t = 2e-4, value_parser = super::positive_real)]
    pub lr: f64,
    /// Learning-rate schedule: constant (the original code), or cosine annealing from --lr at
    /// the first step to 1 % of it at the last (--steps/--epochs set the length).
    #[arg(long, value_enum, default_value_t = LrSchedule::Constant)]
    pub lr_schedule: LrSchedule,
    /// α, the weight of the KL term in Eq. (3) against 10 · L1 in metres: a nat of latent
    /// information is worth α / 10 m of mean coordinate error. Smaller α lets z carry more of
    /// the grasp (lower reconstruction error, a looser fit of the prior).
    #[arg(long, default_value_t = KL_WEIGHT, value_parser = non_negative_f32)]
    pub kl_weight: f32,
    /// Points fed to the network per cloud.
    #[arg(long, default_value_t = 1024, value_parser = super::positive_int::<usize>)]
    pub points: usize,
    /// Largest random horizontal shift of the augmentation, metres.
    #[arg(long, default_value_t = 0.05, value_parser = non_negative_f32)]
    pub max_shift: f32,
    /// Validate, log (loss.csv) and plot (loss.png) every N steps.
    #[arg(long, default_value_t = 100, value_name = "N", value_parser = super::positive_int::<u64>)]
    pub val_every: u64,
    /// Write a checkpoint every N steps.
    #[arg(long, default_value_t = 500, value_name = "N", value_parser = super::positive_int::<u64>)]
    pub checkpoint_every: u64,
    /// Backend: cpu (burn's flex) or gpu (needs a build with `--features gpu`).
    #[arg(long, value_enum, default_value_t = Backend::Cpu)]
    pub device: Backend,
}

/// A `value_parser` for a finite `f32` at least zero (parsed as `f32`, as before the check).
fn non_negative_f32(s: &str) -> Result<f32, String> {
    match s.trim().parse::<f32>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        Ok(v) => Err(format!("{v} is not allowed; give a finite number ≥ 0")),
        Err(e) => Err(format!("{e}; give a finite number ≥ 0")),
    }
}

/// The backend the network runs on: `cpu` (burn's flex) or `gpu` (wgpu, a build with the
/// `gpu` feature). The variants carry no doc comments, which clap would show in `--help`.
#[derive(Debug, Clone, Copy, ValueEnum)]
#[allow(missing_docs)]
pub enum Backend {
    Cpu,
    Gpu,
}

impl Backend {
    /// The device, or why this build has none.
    pub fn device(self) -> Result<burn::prelude::Device, TrainError> {
        match self {
            Self::Cpu => Ok(crate::model::cpu_device()),
            #[cfg(feature = "gpu")]
            Self::Gpu => Ok(crate::model::gpu_device()),
            #[cfg(not(feature = "gpu"))]
            Self::Gpu => Err(TrainError::Invalid("--device gpu: this binary was built without the GPU backend; rebuild with `cargo build --release --features gpu`".into())),
        }
    }
}

impl TryFrom<TrainArgs> for TrainJob {
    type Error = TrainError;

    /// Picks the device and builds the config; `--steps` wins over `--epochs`, and neither
    /// means 10 epochs.
    fn try_from(args: TrainArgs) -> Result<Self, TrainError> {
        let device = args.device.device()?;
        let config = TrainConfig {
            cvae: CvaeConfig {
                variant: args.variant,
                num_points: args.points,
                ..CvaeConfig::default()
            },
            batch: args.batch,
            grasps_per_cloud: args.grasps_per_cloud,
            learning_rate: args.lr,
            lr_schedule: args.lr_schedule,
            kl_weight: args.kl_weight,
            duration: match (args.epochs, args.steps) {
                (_, Some(s)) => Duration::Steps(s),
                (Some(e), None) => Duration::Epochs(e),
                (None, None) => Duration::Epochs(10),
            },
            seed: args.seed,
            val_fraction: args.val_fraction,
            holdout_object: args.holdout_object,
            val_max: args.val_max,
            max_shift: args.max_shift,
            val_every: args.val_every,
            checkpoint_every: args.checkpoint_every,
            ..TrainConfig::default()
        };
        Ok(TrainJob {
            datasets: args.dataset,
            out: args.out,
            resume: args.resume,
            device,
            config,
        })
    }
}
