//! `infer`: plan certified grasps on an object.

use anyhow::{bail, Context};
use clap::Parser;
use dexgrasp::cli::{parse_placement, parse_pose, read_placements, HandArgs, ObjectArgs};
use dexgrasp::geometry::rest_pose::{stable_rest_poses, RestPoseConfig};
use dexgrasp::grasp::Scene;
use dexgrasp::optimisation::RefineConfig;
use dexgrasp::pipeline::refine_contacts::{self, RefineContactsConfig};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::process::ExitCode;

/// Plan physically certified grasps on an object resting on a table.
///
/// Given finger placements (`--contacts` or `--contacts-file`, thumb; index; middle in the
/// object's body frame), each is projected onto the surface, solved by IK, refined by the
/// bilevel optimisation (Eq. 6) and certified from its final configuration alone. The result
/// is a `dexgrasp.grasps/1` JSON file. Proposing placements from a trained model (`--model`)
/// comes with the CVAE.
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
    /// One placement "x,y,z;x,y,z;x,y,z" (metres, body frame): thumb; index; middle.
    #[arg(long, conflicts_with = "contacts_file")]
    contacts: Option<String>,
    /// A file of placements, one "x,y,z;x,y,z;x,y,z" per line (# comments allowed).
    #[arg(long, value_name = "FILE")]
    contacts_file: Option<PathBuf>,
    /// Which rest pose (see --list-rest-poses) places the object on the table.
    #[arg(long, default_value_t = 0, conflicts_with = "object_pose")]
    rest_pose: usize,
    /// Place the body frame in the world directly: "x y z qw qx qy qz" (metres), e.g. from a
    /// perception system. Replaces --rest-pose.
    #[arg(long, value_name = "POSE")]
    object_pose: Option<String>,
    /// Output grasps file (dexgrasp.grasps/1).
    #[arg(long, default_value = "grasps.json")]
    out: PathBuf,
    /// Skip the bilevel step: IK only, then certify (the paper's "CVAE + kinematics").
    #[arg(long)]
    no_bilevel: bool,
    /// The paper's "CVAE only" ablation: the nearest collision-free IK to the tip targets
    /// without the tip distance band, no bilevel step, then certify.
    #[arg(long)]
    no_ik: bool,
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
    let poses = || {
        stable_rest_poses(&object.mesh, &object.com, &RestPoseConfig::default())
            .with_context(|| format!("rest poses of {}", object.name))
    };
    if args.list_rest_poses {
        print!("{}", dexgrasp::cli::rest_pose_table(&poses()?));
        return Ok(ExitCode::SUCCESS);
    }
    let placements = match (&args.contacts, &args.contacts_file) {
        (Some(c), _) => vec![parse_placement(c, "--contacts")?],
        (None, Some(f)) => read_placements(f)?,
        (None, None) => bail!(
            "nothing to plan: give --contacts \"x,y,z;x,y,z;x,y,z\" or --contacts-file FILE \
             (or --list-rest-poses)"
        ),
    };
    let body_to_world = match &args.object_pose {
        Some(p) => parse_pose(p)?,
        None => {
            let poses = poses()?;
            let pose = poses.get(args.rest_pose).with_context(|| {
                format!(
                    "--rest-pose {}: {} has {} rest poses (0..{}); see --list-rest-poses",
                    args.rest_pose,
                    object.name,
                    poses.len(),
                    poses.len().saturating_sub(1)
                )
            })?;
            pose.body_to_world
        }
    };
    let scene = Scene::new(&hand, &object, body_to_world);
    let config = RefineContactsConfig {
        placements,
        body_to_world,
        bilevel: !(args.no_bilevel || args.no_ik),
        refine: RefineConfig {
            ik_band: !args.no_ik,
            ..RefineConfig::default()
        },
        out: args.out.clone(),
    };
    let bar = ProgressBar::new(config.placements.len() as u64).with_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} placements  {per_sec}  ETA {eta}")
            .expect("valid template"),
    );
    let report = refine_contacts::run(&scene, &config, |done, _| bar.set_position(done as u64))?;
    bar.finish_and_clear();
    for a in &report.attempts {
        let times = format!(
            "IK {:.1} ms ({} solves, {} evaluations), bilevel {:.1} ms ({} solves, {} \
             evaluations), certify {:.1} ms",
            1e3 * a.ik_seconds,
            a.ik_solves,
            a.ik_evaluations,
            1e3 * a.bilevel_seconds,
            a.bilevel_solves,
            a.bilevel_evaluations,
            1e3 * a.certify_seconds
        );
        if a.certified {
            println!("placement {}: certified ({times})", a.index);
        } else {
            println!(
                "placement {}: NOT certified ({times}): {}",
                a.index,
                a.failures.join("; ")
            );
        }
    }
    println!(
        "{} of {} placements certified; {} grasps written to {}",
        report.certified(),
        report.attempts.len(),
        report.written,
        args.out.display()
    );
    Ok(if report.certified() > 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
