//! `infer`: plan certified grasps on an object.

use dexgrasp::cli::infer::InferArgs;
use dexgrasp::pipeline::infer::{self, InferConfig};
use std::process::ExitCode;

fn main() -> ExitCode {
    dexgrasp::cli::main_with("infer", run)
}

/// Exits with 3 when no grasp certified (no placement, or none within the budget).
fn run(args: InferArgs) -> anyhow::Result<ExitCode> {
    let report = infer::run(&InferConfig::try_from(args)?)?;
    Ok(if report.succeeded() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(dexgrasp::cli::EXIT_NO_GRASP)
    })
}
