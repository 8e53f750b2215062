//! `view`: look at the grasps of a `dexgrasp.grasps/1` file.

use dexgrasp::cli::view::ViewArgs;
use dexgrasp::pipeline::view::{self, ViewConfig};
use std::process::ExitCode;

fn main() -> ExitCode {
    dexgrasp::cli::main_with("view", run)
}

fn run(args: ViewArgs) -> anyhow::Result<ExitCode> {
    view::run(&ViewConfig::try_from(args)?)?;
    Ok(ExitCode::SUCCESS)
}
