//! `view`: the grasps of a `dexgrasp.grasps/1` file as a Foxglove scene and/or pictures.
//!
//! Each grasp becomes one [`GraspFrame`]: the object mesh, the table top (z = 0), every hand
//! collision box and sphere posed by forward kinematics, the contact points and their forces
//! as arrows. The object is the file's `object.mesh` ([`mesh_from_record`]) unless another is
//! given, e.g. the real scan of a catalogue object whose file names the built-in shape.

use crate::geometry::object::Object;
use crate::grasp::json::{read, GraspsFileError};
use crate::hand::HandModel;
use crate::viz::foxglove::{write_scene, SceneSummary};
use crate::viz::render::{render_grasp_png, RenderOptions};
use crate::viz::scene::mesh_from_record;
use crate::viz::{GraspFrame, VizError};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};

/// What to show and where to write it.
#[derive(Debug)]
pub struct ViewConfig {
    /// The grasps file.
    pub grasps: PathBuf,
    /// The object to draw; `None`: the file's `object.mesh`.
    pub object: Option<Object>,
    /// The hand the grasps are for.
    pub hand: HandModel,
    /// Write a Foxglove MCAP scene here.
    pub mcap: Option<PathBuf>,
    /// Write one PNG per grasp into this folder.
    pub png: Option<PathBuf>,
    /// Picture size and style.
    pub render: RenderOptions,
    /// Show only the certified grasps.
    pub certified_only: bool,
}

/// What a run wrote.
#[derive(Clone, Debug)]
pub struct ViewReport {
    /// Grasps shown.
    pub frames: usize,
    /// The scene written, if asked for.
    pub scene: Option<SceneSummary>,
    /// The pictures written.
    pub pictures: Vec<PathBuf>,
}

/// Why a `view` run failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ViewError {
    /// The grasps file could not be read.
    #[error(transparent)]
    File(#[from] GraspsFileError),
    /// The grasps are for another hand than the one loaded.
    #[error(
        "{}: the grasps are for hand `{file}` but the hand loaded is `{loaded}`; give its spec \
         with --hand",
        path.display()
    )]
    WrongHand {
        /// The grasps file.
        path: PathBuf,
        /// The hand the file names.
        file: String,
        /// The hand loaded.
        loaded: String,
    },
    /// The file's object mesh could not be loaded.
    #[error("loading the object")]
    Object(#[source] VizError),
    /// The file's object pose is not a rigid transform.
    #[error("{}: object.pose: {error}", path.display())]
    Pose {
        /// The grasps file.
        path: PathBuf,
        /// What is wrong.
        error: crate::grasp::json::PoseError,
    },
    /// A grasp could not be posed.
    #[error("{}", path.display())]
    Frame {
        /// The grasps file.
        path: PathBuf,
        /// The cause.
        source: VizError,
    },
    /// No grasp is left to show.
    #[error(
        "{}: no grasps to show ({in_file} in the file{})",
        path.display(),
        if *certified_only { ", none certified" } else { "" }
    )]
    NoGrasps {
        /// The grasps file.
        path: PathBuf,
        /// Grasps in the file.
        in_file: usize,
        /// Only certified grasps were asked for.
        certified_only: bool,
    },
    /// Writing the scene or a picture failed.
    #[error(transparent)]
    Viz(#[from] VizError),
}

/// Reads the grasps file, poses every grasp shown and writes the scene and the pictures,
/// printing what went where (a progress bar on stderr while rendering).
pub fn run(config: &ViewConfig) -> Result<ViewReport, ViewError> {
    let path = &config.grasps;
    let file = read(path)?;
    if file.hand.name != config.hand.name {
        return Err(ViewError::WrongHand {
            path: path.clone(),
            file: file.hand.name.clone(),
            loaded: config.hand.name.clone(),
        });
    }
    let from_record;
    let mesh = match &config.object {
        Some(object) => &object.mesh,
        None => {
            let base = path.parent().unwrap_or(Path::new("."));
            from_record = mesh_from_record(&file.object, base).map_err(ViewError::Object)?;
            &from_record
        }
    };
    let body_to_world = file.object.pose.to_iso().map_err(|error| ViewError::Pose {
        path: path.clone(),
        error,
    })?;
    let shown: Vec<usize> = file
        .grasps
        .iter()
        .enumerate()
        .filter(|(_, g)| g.certified || !config.certified_only)
        .map(|(i, _)| i)
        .collect();
    let frames: Vec<GraspFrame> = shown
        .iter()
        .map(|&i| {
            let what = format!("grasps[{i}]");
            GraspFrame::from_record(&what, &config.hand, mesh, body_to_world, &file.grasps[i])
        })
        .collect::<Result<_, _>>()
        .map_err(|source| ViewError::Frame {
            path: path.clone(),
            source,
        })?;
    if frames.is_empty() {
        return Err(ViewError::NoGrasps {
            path: path.clone(),
            in_file: file.grasps.len(),
            certified_only: config.certified_only,
        });
    }
    println!(
        "{} grasps of {} on {} ({} triangles)",
        frames.len(),
        file.object.name,
        file.hand.name,
        mesh.faces.len()
    );
    let mut scene = None;
    if let Some(mcap) = &config.mcap {
        let s = write_scene(mcap, &frames)?;
        println!(
            "wrote {}: {} frames, {} messages, {:.1} KiB",
            mcap.display(),
            s.frames,
            s.messages,
            s.bytes as f64 / 1024.0
        );
        scene = Some(s);
    }
    let mut pictures = Vec::new();
    if let Some(dir) = &config.png {
        let options = &config.render;
        let bar = ProgressBar::new(frames.len() as u64).with_style(
            ProgressStyle::with_template("{bar:40} {pos}/{len} pictures  ETA {eta}")
                .expect("valid template"),
        );
        let start = std::time::Instant::now();
        for (frame, &i) in frames.iter().zip(&shown) {
            pictures.push(render_grasp_png(dir, i, frame, options)?);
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
    Ok(ViewReport {
        frames: frames.len(),
        scene,
        pictures,
    })
}
