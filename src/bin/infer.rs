//! `infer`: plan certified grasps on an object.

use anyhow::{bail, Context};
use clap::Parser;
use dexgrasp::cli::{parse_placement, parse_pose, read_placements, HandArgs, ObjectArgs};
use dexgrasp::geometry::rest_pose::{stable_rest_poses, RestPoseConfig};
use dexgrasp::grasp::Scene;
use dexgrasp::math::Iso3;
use dexgrasp::model::Proposer;
use dexgrasp::optimisation::RefineConfig;
use dexgrasp::pipeline::plan_grasps::{
    diversity, observed_cloud, plan, write_outputs, write_views, CvaeProposer, PlanConfig,
    PlanOutputs,
};
use dexgrasp::pipeline::refine_contacts::{self, RefineContactsConfig};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::process::ExitCode;

/// Points in the cloud the network observes (the dataset's cloud size).
const OBSERVED_POINTS: usize = 2048;

/// Plan N diverse, physically certified grasps on an object resting on a table.
///
/// By default the shipped CVAE (or `--model DIR`) proposes finger placements from the object's
/// point cloud (z ~ N(0, I) through the decoder); each is projected onto the surface, solved by
/// IK, refined by the bilevel optimisation (Eq. 6) and certified from its final configuration
/// alone, rejecting and resampling until `--grasps N` distinct certified grasps or the budget.
/// With `--contacts` or `--contacts-file` (thumb; index; middle in the object's body frame)
/// the given placements are refined instead. The result is a `dexgrasp.grasps/1` JSON file,
/// optionally a Foxglove scene (`--mcap`) and pictures (`--png`).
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
    /// A trained model folder (`train --out DIR`); default: the model shipped in data/model.
    #[arg(long, value_name = "DIR")]
    model: Option<PathBuf>,
    /// N: certified grasps wanted from the model.
    #[arg(long, default_value_t = 10)]
    grasps: usize,
    /// Seed of the latent samples and the observed cloud's sampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Stop proposing after this many seconds, with fewer than N grasps if need be.
    #[arg(long, default_value_t = 60.0)]
    budget_seconds: f64,
    /// Stop proposing after this many latent samples.
    #[arg(long, default_value_t = 2000)]
    max_samples: usize,
    /// Write a Foxglove scene (MCAP, one frame per grasp) here.
    #[arg(long, value_name = "FILE")]
    mcap: Option<PathBuf>,
    /// Write one two-view picture per grasp (grasp_NNN.png) into this folder.
    #[arg(long, value_name = "DIR")]
    png: Option<PathBuf>,
    /// Skip the bilevel step: IK only, then certify (the paper's "CVAE + kinematics").
    #[arg(long)]
    no_bilevel: bool,
    /// The paper's "CVAE only" ablation: the nearest collision-free IK to the tip targets
    /// without the tip distance band, no bilevel step, then certify.
    #[arg(long)]
    no_ik: bool,
}

fn main() -> ExitCode {
    dexgrasp::cli::main_with("infer", run)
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
        if args.object.is_cloud() {
            bail!("--list-rest-poses: a --cloud object already stands on the table in the world frame");
        }
        print!("{}", dexgrasp::cli::rest_pose_table(&poses()?));
        return Ok(ExitCode::SUCCESS);
    }
    let placements = match (&args.contacts, &args.contacts_file) {
        (Some(c), _) => Some(vec![parse_placement(c, "--contacts")?]),
        (None, Some(f)) => Some(read_placements(f)?),
        (None, None) => None,
    };
    let body_to_world = match &args.object_pose {
        _ if args.object.is_cloud() => Iso3::identity(),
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
    let Some(placements) = placements else {
        return run_model(&args, &scene);
    };
    let config = RefineContactsConfig {
        placements,
        body_to_world,
        bilevel: !(args.no_bilevel || args.no_ik),
        refine: refine_config(&args),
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
    let outputs = PlanOutputs {
        json: args.out.clone(),
        mcap: args.mcap.clone(),
        png: args.png.clone(),
    };
    if outputs.mcap.is_some() || outputs.png.is_some() {
        let written = dexgrasp::grasp::json::read(&args.out)?;
        let pictures = write_views(&scene, &written.grasps, &outputs)?;
        report_views(&outputs, written.grasps.len(), pictures.len());
    }
    Ok(if report.certified() > 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// Proposes placements with the CVAE and keeps N distinct certified grasps.
fn run_model(args: &Args, scene: &Scene) -> anyhow::Result<ExitCode> {
    let dir = args.model.clone().unwrap_or_else(default_model_dir);
    let model = Proposer::load(&dir).with_context(|| {
        format!(
            "loading the model in {} (train one with `train --out DIR` and pass --model DIR, \
             or give --contacts)",
            dir.display()
        )
    })?;
    let (points, normals) = observed_cloud(scene, OBSERVED_POINTS, args.seed)?;
    println!(
        "model {}: observed cloud of {} points",
        dir.display(),
        points.len()
    );
    let mut proposer = CvaeProposer {
        model: &model,
        points,
        normals,
    };
    let config = PlanConfig {
        grasps: args.grasps,
        budget_seconds: args.budget_seconds,
        max_samples: args.max_samples,
        seed: args.seed,
        bilevel: !(args.no_bilevel || args.no_ik),
        refine: refine_config(args),
        ..PlanConfig::default()
    };
    let bar = ProgressBar::new(config.grasps as u64).with_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} grasps  {msg}  {elapsed}")
            .expect("valid template"),
    );
    let report = plan(scene, &mut proposer, &config, |done, drawn| {
        bar.set_position(done as u64);
        bar.set_message(format!("{drawn} z samples"));
    })?;
    bar.finish_and_clear();
    let outputs = PlanOutputs {
        json: args.out.clone(),
        mcap: args.mcap.clone(),
        png: args.png.clone(),
    };
    let pictures = write_outputs(scene, &report, &outputs)?;
    for (i, g) in report.grasps.iter().enumerate() {
        println!(
            "grasp {i}: {:.1} ms, {} z samples, {} IK solves, {} bilevel solves{}",
            1e3 * g.seconds,
            g.z_samples,
            g.ik_solves,
            g.bilevel_solves,
            if g.spare {
                " (near an earlier grasp)"
            } else {
                ""
            }
        );
    }
    let r = &report.rejections;
    println!(
        "{} certified grasps from {} z samples in {:.2} s ({:.2} certified per z sample); \
         rejected: {} by IK, {} by certification, {} errors, {} near-duplicates",
        report.grasps.len(),
        report.z_samples,
        report.seconds,
        report.certified as f64 / report.z_samples.max(1) as f64,
        r.ik,
        r.certify,
        r.errors,
        r.duplicate
    );
    if !report.grasps.is_empty() {
        let mut t: Vec<f64> = report.grasps.iter().map(|g| g.seconds).collect();
        t.sort_by(f64::total_cmp);
        let d = diversity(scene, &report.grasps)?;
        println!(
            "per grasp: median {:.1} ms, p90 {:.1} ms; diversity: H_mean {:.3} nats, {} placement clusters",
            1e3 * t[t.len() / 2],
            1e3 * t[(t.len() * 9 / 10).min(t.len() - 1)],
            d.h_mean,
            d.clusters
        );
    }
    if report.budget_exhausted {
        println!(
            "budget ended the run with {} of {} grasps (raise --budget-seconds or --max-samples)",
            report.grasps.len(),
            config.grasps
        );
    }
    println!("wrote {}", args.out.display());
    report_views(&outputs, report.grasps.len(), pictures.len());
    Ok(if report.grasps.is_empty() {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

/// Says where the scene and pictures went.
fn report_views(outputs: &PlanOutputs, grasps: usize, pictures: usize) {
    if let Some(m) = &outputs.mcap {
        if grasps > 0 {
            println!("wrote {} ({grasps} frames)", m.display());
        } else {
            println!("no grasps, so no scene written to {}", m.display());
        }
    }
    if let Some(d) = &outputs.png {
        println!("wrote {pictures} pictures to {}", d.display());
    }
}

/// The model folder shipped with the source tree.
fn default_model_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/data/model"))
}

/// The refinement settings for the chosen ablation (`--no-ik`: no tip band in IK).
fn refine_config(args: &Args) -> RefineConfig {
    RefineConfig {
        ik_band: !args.no_ik,
        ..RefineConfig::default()
    }
}
