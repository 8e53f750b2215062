//! `infer`: plan certified grasps on an object.

use anyhow::Context;
use clap::Parser;
use dexgrasp::cli::{HandArgs, ObjectArgs};
use dexgrasp::geometry::rest_pose::{stable_rest_poses, RestPoseConfig};
use std::process::ExitCode;

/// Plan diverse, physically certified grasps on an object resting on a table.
///
/// This release loads and checks the object and the hand and lists the object's stable rest
/// poses (`--list-rest-poses`). Grasp planning (`--contacts`, `--model`) comes with the
/// refinement and CVAE stages.
#[derive(Parser, Debug)]
#[command(version, about, long_about)]
struct Args {
    #[command(flatten)]
    object: ObjectArgs,
    #[command(flatten)]
    hand: HandArgs,
    /// Print the object's stable rest poses on a table (top at z = 0), most probable first.
    #[arg(long)]
    list_rest_poses: bool,
}

fn main() -> ExitCode {
    dexgrasp::cli::init_logging();
    match run(Args::parse()) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("infer: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> anyhow::Result<ExitCode> {
    let object = args.object.load().context("loading the object")?;
    let hand = args.hand.load().context("loading the hand")?;
    println!("{}", dexgrasp::cli::describe_object(&object));
    println!("{}", dexgrasp::cli::describe_hand(&hand));
    if !args.list_rest_poses {
        eprintln!(
            "infer: grasp planning is not part of this release yet; --list-rest-poses prints the \
             object's rest poses"
        );
        return Ok(ExitCode::from(2));
    }
    let poses = stable_rest_poses(&object.mesh, &object.com, &RestPoseConfig::default())
        .with_context(|| format!("rest poses of {}", object.name))?;
    print!("{}", dexgrasp::cli::rest_pose_table(&poses));
    Ok(ExitCode::SUCCESS)
}
