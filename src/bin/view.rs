//! `view`: look at the grasps of a `dexgrasp.grasps/1` file.

use anyhow::{bail, Context};
use clap::Parser;
use dexgrasp::cli::HandArgs;
use dexgrasp::geometry::catalogue;
use dexgrasp::geometry::mesh::Mesh;
use dexgrasp::geometry::mesh_io::load_mesh;
use dexgrasp::math::Real;
use dexgrasp::viz::render::{render_grasp_png, RenderOptions};
use dexgrasp::viz::{foxglove, scene, GraspFrame};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Show the grasps of a grasps.json (written by `infer`) as a Foxglove scene and/or pictures.
///
/// Each grasp becomes one frame: the object mesh, the table top (z = 0), every hand collision
/// box and sphere posed by forward kinematics, the contact points and their forces as arrows
/// (thumb red, index green, middle blue; the largest force 6 cm long, the head at the
/// contact).
/// `--mcap` writes one MCAP file with one frame per grasp (open it in Foxglove: 3D panel,
/// topics /object, /hand, /contacts); `--png` writes `grasp_NNN.png` per grasp, two
/// viewpoints side by side. The object is found from the file's `object.mesh` unless
/// --object or --mesh is given.
#[derive(Parser, Debug)]
#[command(version, about, long_about)]
struct Args {
    /// The grasps file (dexgrasp.grasps/1).
    #[arg(value_name = "GRASPS_JSON")]
    grasps: PathBuf,
    /// A catalogue object (e.g. 005_tomato_soup_can) instead of the file's `object.mesh`.
    #[arg(long, conflicts_with = "mesh")]
    object: Option<String>,
    /// Folder of real YCB scans `NAME_textured.obj`, used with --object.
    #[arg(long, value_name = "DIR", requires = "object")]
    ycb_dir: Option<PathBuf>,
    /// A mesh file (OBJ, STL or PLY) in the object's body frame instead of the file's
    /// `object.mesh`.
    #[arg(long, value_name = "FILE")]
    mesh: Option<PathBuf>,
    /// Factor applied to --mesh coordinates to get metres.
    #[arg(long, default_value_t = 1.0, requires = "mesh")]
    scale: Real,
    #[command(flatten)]
    hand: HandArgs,
    /// Write a Foxglove MCAP scene here.
    #[arg(long, value_name = "FILE")]
    mcap: Option<PathBuf>,
    /// Write one PNG per grasp into this folder (created if missing).
    #[arg(long, value_name = "DIR")]
    png: Option<PathBuf>,
    /// Width of one view in the PNGs, pixels.
    #[arg(long, default_value_t = 640)]
    width: u32,
    /// Height of the PNGs, pixels.
    #[arg(long, default_value_t = 480)]
    height: u32,
    /// Show only the certified grasps.
    #[arg(long)]
    certified_only: bool,
}

fn main() -> ExitCode {
    dexgrasp::cli::main_with("view", |a: Args| run(a).map(|()| ExitCode::SUCCESS))
}

fn load_object(args: &Args, file: &dexgrasp::grasp::json::GraspsFile) -> anyhow::Result<Mesh> {
    Ok(match (&args.object, &args.mesh) {
        (Some(name), _) => {
            let entry = catalogue::find(name)?;
            match &args.ycb_dir {
                Some(dir) => entry.load_scan(dir)?,
                None => entry.builtin_mesh(),
            }
        }
        (None, Some(path)) => load_mesh(path, args.scale)?,
        (None, None) => {
            let base = args.grasps.parent().unwrap_or(Path::new("."));
            scene::mesh_from_record(&file.object, base)?
        }
    })
}

fn run(args: Args) -> anyhow::Result<()> {
    if args.mcap.is_none() && args.png.is_none() {
        bail!("nothing to write: give --mcap FILE and/or --png DIR");
    }
    let file = dexgrasp::grasp::json::read(&args.grasps)?;
    let hand = args.hand.load().context("loading the hand")?;
    if file.hand.name != hand.name {
        bail!(
            "{}: the grasps are for hand `{}` but the hand loaded is `{}`; give its spec with --hand",
            args.grasps.display(),
            file.hand.name,
            hand.name
        );
    }
    let mesh = load_object(&args, &file).context("loading the object")?;
    let body_to_world = file
        .object
        .pose
        .to_iso()
        .map_err(|m| anyhow::anyhow!("{}: object.pose: {m}", args.grasps.display()))?;
    let frames: Vec<GraspFrame> = file
        .grasps
        .iter()
        .enumerate()
        .filter(|(_, g)| g.certified || !args.certified_only)
        .map(|(i, g)| {
            GraspFrame::from_record(&format!("grasps[{i}]"), &hand, &mesh, body_to_world, g)
        })
        .collect::<Result<_, _>>()
        .with_context(|| args.grasps.display().to_string())?;
    if frames.is_empty() {
        bail!(
            "{}: no grasps to show ({} in the file{})",
            args.grasps.display(),
            file.grasps.len(),
            if args.certified_only {
                ", none certified"
            } else {
                ""
            }
        );
    }
    println!(
        "{} grasps of {} on {} ({} triangles)",
        frames.len(),
        file.object.name,
        file.hand.name,
        mesh.faces.len()
    );
    if let Some(path) = &args.mcap {
        let s = foxglove::write_scene(path, &frames)?;
        println!(
            "wrote {}: {} frames, {} messages, {:.1} KiB",
            path.display(),
            s.frames,
            s.messages,
            s.bytes as f64 / 1024.0
        );
    }
    if let Some(dir) = &args.png {
        let options = RenderOptions {
            width: args.width,
            height: args.height,
            ..RenderOptions::default()
        };
        let bar = ProgressBar::new(frames.len() as u64).with_style(
            ProgressStyle::with_template("{bar:40} {pos}/{len} pictures  ETA {eta}")
                .expect("valid template"),
        );
        let start = std::time::Instant::now();
        let indices: Vec<usize> = file
            .grasps
            .iter()
            .enumerate()
            .filter(|(_, g)| g.certified || !args.certified_only)
            .map(|(i, _)| i)
            .collect();
        for (frame, &i) in frames.iter().zip(&indices) {
            render_grasp_png(dir, i, frame, &options)?;
            bar.inc(1);
        }
        bar.finish_and_clear();
        println!(
            "wrote {} pictures ({} × {}, two views each) to {} in {:.2} s",
            frames.len(),
            2 * options.width,
            options.height,
            dir.display(),
            start.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
