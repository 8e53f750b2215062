//! `train`: train the PointNet++ conditional VAE on a gen_dataset MCAP file.

use anyhow::{Context, Result};
use dexgrasp::cli::train::TrainArgs;
use dexgrasp::model::data::load_datasets;
use dexgrasp::model::training::{self, TrainJob};
use indicatif::{ProgressBar, ProgressStyle};
use std::process::ExitCode;

fn run(args: TrainArgs) -> Result<()> {
    let job = TrainJob::try_from(args)?;
    dexgrasp::model::keep_freed_memory();
    // Every failure to read the datasets named on the command line is the input's.
    let data = load_datasets(&job.datasets).map_err(dexgrasp::cli::bad_input)?;
    let config = &job.config;
    eprintln!(
        "train: {} clouds, {} grasps from {} file(s); variant {:?}, batch {}",
        data.clouds.len(),
        data.grasps.len(),
        job.datasets.len(),
        config.cvae.variant,
        config.batch
    );
    let bar = ProgressBar::new(0).with_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} steps  {per_sec}  ETA {eta}  {msg}")
            .expect("valid template"),
    );
    let report = training::run(&data, config, &job.out, job.resume, &job.device, |p| {
        bar.set_length(p.total);
        bar.set_position(p.step);
        let val = p
            .val_recon_cm
            .map_or(String::new(), |v| format!("  val {v:.2} cm"));
        bar.set_message(format!("loss {:.4}{val}", p.loss));
    })
    .with_context(|| format!("training into {}", job.out.display()))?;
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
        job.out.display()
    );
    println!(
        "val_mae_cm: {:.3} (mean absolute error per coordinate, the paper's figure)",
        report.val_mae_cm
    );
    println!("val_recon_cm: {:.3}", report.val_recon_cm);
    Ok(())
}

fn main() -> ExitCode {
    dexgrasp::cli::main_with("train", |a: TrainArgs| run(a).map(|()| ExitCode::SUCCESS))
}
