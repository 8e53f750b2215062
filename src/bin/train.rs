//! `train`: train the PointNet++ conditional VAE on a gen_dataset MCAP file.

use anyhow::{bail, Context, Result};
use clap::{Parser, ValueEnum};
use dexgrasp::model::{CvaeConfig, Variant};
use dexgrasp::pipeline::train::{self, Duration, TrainConfig};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::process::ExitCode;

/// Train the PointNet++ conditional VAE that proposes thumb, index and middle fingertip
/// contacts from an object point cloud (paper §3.3.2), on datasets written by gen_dataset.
///
/// Loss: 10 · L1 reconstruction + 0.01 · KL (Eq. 3), Adam. Each step's clouds are subsampled
/// to --points points, centred, turned by a random yaw and shifted by up to --max-shift
/// (the grasp with them). Writes to --out: the model (weights.bpk + config.json, for
/// `infer --model DIR`), loss.csv and loss.png, and checkpoint/ for --resume. The last line
/// printed is `val_recon_cm: X`, the held-out mean fingertip distance in cm (z = μ).
#[derive(Parser, Debug)]
#[command(version, about, long_about)]
struct Args {
    /// Dataset MCAP file(s) from gen_dataset (repeat the flag for several).
    #[arg(long, required = true)]
    dataset: Vec<PathBuf>,
    /// Output folder for the model (weights plus config), checkpoints and loss curves.
    #[arg(long)]
    out: PathBuf,
    /// Number of epochs (passes over the training grasps) [default: 10].
    #[arg(long, conflicts_with = "steps")]
    epochs: Option<u64>,
    /// Number of optimiser steps.
    #[arg(long)]
    steps: Option<u64>,
    /// Batch size (grasps per step).
    #[arg(long, default_value_t = 32)]
    batch: usize,
    /// Random seed (split, weights, batches, augmentation).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Resume from the checkpoint in --out (same arguments; --epochs/--steps may grow).
    #[arg(long)]
    resume: bool,
    /// Hold out every grasp of this object for validation, to test generalisation to an
    /// unseen object (instead of a random --val-fraction of grasps).
    #[arg(long, value_name = "NAME")]
    holdout_object: Option<String>,
    /// Fraction of grasps held out for validation.
    #[arg(long, default_value_t = 0.1)]
    val_fraction: f64,
    /// Evaluate at most this many held-out grasps (a fixed random subset).
    #[arg(long, default_value_t = 512)]
    val_max: usize,
    /// Network structure: per-grasp (the paper's) or shared-cloud (one PointNet++ pass per
    /// cloud, shared by --grasps-per-cloud grasps of a batch).
    #[arg(long, value_enum, default_value_t = Variant::PerGrasp)]
    variant: Variant,
    /// shared-cloud only: grasps per cloud instance within a batch (must divide --batch).
    #[arg(long, default_value_t = 8)]
    grasps_per_cloud: usize,
    /// Adam learning rate.
    #[arg(long, default_value_t = 2e-4)]
    lr: f64,
    /// Points fed to the network per cloud.
    #[arg(long, default_value_t = 1024)]
    points: usize,
    /// Largest random horizontal shift of the augmentation, metres.
    #[arg(long, default_value_t = 0.05)]
    max_shift: f32,
    /// Validate, log (loss.csv) and plot (loss.png) every N steps.
    #[arg(long, default_value_t = 100, value_name = "N")]
    val_every: u64,
    /// Write a checkpoint every N steps.
    #[arg(long, default_value_t = 500, value_name = "N")]
    checkpoint_every: u64,
    /// Backend: cpu (burn's flex) or gpu (needs a build with `--features gpu`).
    #[arg(long, value_enum, default_value_t = Backend::Cpu)]
    device: Backend,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Backend {
    Cpu,
    Gpu,
}

fn device(backend: Backend) -> Result<burn::prelude::Device> {
    match backend {
        Backend::Cpu => Ok(dexgrasp::model::cpu_device()),
        #[cfg(feature = "gpu")]
        Backend::Gpu => Ok(dexgrasp::model::gpu_device()),
        #[cfg(not(feature = "gpu"))]
        Backend::Gpu => bail!("--device gpu: this binary was built without the GPU backend; rebuild with `cargo build --release --features gpu`"),
    }
}

fn run(args: Args) -> Result<()> {
    let device = device(args.device)?;
    let data = train::load_datasets(&args.dataset)?;
    if data.grasps.is_empty() {
        bail!(
            "{}: no grasps in the dataset(s); run gen_dataset for longer",
            args.dataset[0].display()
        );
    }
    let config = TrainConfig {
        cvae: CvaeConfig {
            variant: args.variant,
            num_points: args.points,
            ..CvaeConfig::default()
        },
        batch: args.batch,
        grasps_per_cloud: args.grasps_per_cloud,
        learning_rate: args.lr,
        duration: match (args.epochs, args.steps) {
            (_, Some(s)) => Duration::Steps(s),
            (Some(e), None) => Duration::Epochs(e),
            (None, None) => Duration::Epochs(10),
        },
        seed: args.seed,
        val_fraction: args.val_fraction,
        holdout_object: args.holdout_object.clone(),
        val_max: args.val_max,
        max_shift: args.max_shift,
        val_every: args.val_every,
        checkpoint_every: args.checkpoint_every,
    };
    eprintln!(
        "train: {} clouds, {} grasps from {} file(s); variant {:?}, batch {}",
        data.clouds.len(),
        data.grasps.len(),
        args.dataset.len(),
        config.cvae.variant,
        config.batch
    );
    let bar = ProgressBar::new(0).with_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} steps  {per_sec}  ETA {eta}  {msg}")
            .expect("valid template"),
    );
    let report = train::run(&data, &config, &args.out, args.resume, &device, |p| {
        bar.set_length(p.total);
        bar.set_position(p.step);
        let val = p
            .val_recon_cm
            .map_or(String::new(), |v| format!("  val {v:.2} cm"));
        bar.set_message(format!("loss {:.4}{val}", p.loss));
    })
    .with_context(|| format!("training into {}", args.out.display()))?;
    bar.finish_and_clear();
    if report.resumed_from > 0 {
        println!("resumed from step {}", report.resumed_from);
    }
    println!(
        "trained {} steps ({} this run) on {} grasps, {:.1} grasps/s, {:.1} s of steps; final loss {:.4}",
        report.steps, report.steps_this_run, report.train_grasps, report.samples_per_second, report.train_seconds, report.final_loss
    );
    println!(
        "held out {} grasps ({} evaluated); model, loss.csv, loss.png and checkpoint/ in {}",
        report.val_grasps,
        report.val_evaluated,
        args.out.display()
    );
    println!("val_recon_cm: {:.3}", report.val_recon_cm);
    Ok(())
}

fn main() -> ExitCode {
    dexgrasp::cli::main_with("train", |a: Args| run(a).map(|()| ExitCode::SUCCESS))
}
