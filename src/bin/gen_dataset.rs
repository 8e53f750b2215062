//! `gen_dataset`: regenerate the certified grasp dataset for the six YCB objects (MCAP).

use anyhow::Context;
use dexgrasp::cli::gen_dataset::{Cli, Command};
use dexgrasp::pipeline::gen_dataset::{self, GenConfig, Progress, RunOptions};
use indicatif::{ProgressBar, ProgressStyle};
use std::process::ExitCode;
use std::sync::atomic::{AtomicU64, Ordering};

fn main() -> ExitCode {
    dexgrasp::cli::main_with("gen_dataset", run)
}

fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    if let Some(Command::Merge { out, shards }) = cli.command {
        // A shard that cannot be opened is the input's fault, not a failure to write `out`.
        for shard in &shards {
            std::fs::metadata(shard)
                .with_context(|| format!("{}: cannot read this shard file", shard.display()))
                .map_err(dexgrasp::cli::bad_input)?;
        }
        let report = gen_dataset::merge(&shards, &out)?;
        print!("{}", gen_dataset::summary_table(&report));
        println!(
            "merged {} shard files ({} units) into {}",
            shards.len(),
            report.units_resumed,
            out.display()
        );
        return Ok(ExitCode::SUCCESS);
    }
    let config = GenConfig::from(&cli.run);
    let opts = RunOptions::try_from(&cli.run)?;
    let hand = cli.run.hand.load().context("loading the hand")?;
    let plan_bar = ProgressBar::new(0).with_style(
        ProgressStyle::with_template("planning {bar:30} {pos}/{len} poses  {elapsed}")
            .expect("valid template"),
    );
    let bar = ProgressBar::hidden().with_style(
        ProgressStyle::with_template(
            "IK {bar:30} {pos}/{len} attempts  {per_sec}  ETA {eta}  certified {msg}",
        )
        .expect("valid template"),
    );
    let certified = AtomicU64::new(0);
    let report = gen_dataset::run(&config, &hand, &opts, &|p| match p {
        Progress::Planned { done, total } => {
            plan_bar.set_length(total as u64);
            plan_bar.set_position(done as u64);
        }
        Progress::Start { total, resumed } => {
            plan_bar.finish_and_clear();
            bar.set_draw_target(indicatif::ProgressDrawTarget::stderr());
            bar.set_length(total);
            bar.set_position(resumed);
            bar.reset_eta();
            bar.set_message("0");
        }
        Progress::Unit {
            attempts,
            certified: c,
        } => {
            let n = certified.fetch_add(c, Ordering::Relaxed) + c;
            bar.inc(attempts);
            bar.set_message(n.to_string());
        }
    })?;
    bar.finish_and_clear();
    print!("{}", gen_dataset::summary_table(&report));
    println!("{}", report.run_line(opts.shard.is_some()));
    // A failed unit: the others are journaled, a rerun resumes; exit 1, "anything else".
    for f in &report.units_failed {
        eprintln!("gen_dataset: error: {f}");
    }
    Ok(if report.units_failed.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
