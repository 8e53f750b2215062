//! `train`: train the PointNet++ conditional VAE on a gen_dataset MCAP file.

use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;

/// Train the PointNet++ conditional VAE that proposes thumb, index and middle fingertip
/// contacts from an object point cloud, on datasets written by gen_dataset.
#[derive(Parser, Debug)]
#[command(version, about, long_about)]
struct Args {
    /// Dataset MCAP file(s) from gen_dataset.
    #[arg(long, required = true)]
    dataset: Vec<PathBuf>,
    /// Output folder for the model (weights plus config), checkpoints and loss curves.
    #[arg(long)]
    out: PathBuf,
    /// Number of epochs.
    #[arg(long, conflicts_with = "steps")]
    epochs: Option<usize>,
    /// Number of optimiser steps.
    #[arg(long)]
    steps: Option<usize>,
    /// Batch size.
    #[arg(long, default_value_t = 32)]
    batch: usize,
    /// Random seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Resume from the checkpoints in --out.
    #[arg(long)]
    resume: bool,
}

fn main() -> ExitCode {
    dexgrasp::cli::init_logging();
    let args = Args::parse();
    tracing::debug!(?args, "parsed");
    eprintln!(
        "train: model training is not part of this release yet; run `train --help` for the \
         planned interface"
    );
    ExitCode::from(2)
}
