//! The `view` command line and its conversion into a [`ViewConfig`].

use super::{positive_int, positive_real, ArgsError, HandArgs};
use crate::geometry::object::Object;
use crate::math::Real;
use crate::pipeline::view::ViewConfig;
use crate::viz::render::RenderOptions;
use clap::Parser;
use std::path::PathBuf;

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
#[command(version, about, long_about, after_help = super::EXIT_CODES_HELP, allow_negative_numbers = true)]
pub struct ViewArgs {
    /// The grasps file (dexgrasp.grasps/1).
    #[arg(value_name = "GRASPS_JSON")]
    pub grasps: PathBuf,
    /// A catalogue object (e.g. 005_tomato_soup_can) instead of the file's `object.mesh`.
    #[arg(long, conflicts_with = "mesh")]
    pub object: Option<String>,
    /// Folder of real YCB scans `NAME_textured.obj`, used with --object.
    #[arg(long, value_name = "DIR", requires = "object")]
    pub ycb_dir: Option<PathBuf>,
    /// A mesh file (OBJ, STL or PLY) in the object's body frame instead of the file's
    /// `object.mesh`.
    #[arg(long, value_name = "FILE")]
    pub mesh: Option<PathBuf>,
    /// Factor applied to --mesh coordinates to get metres.
    #[arg(long, default_value_t = 1.0, requires = "mesh", value_parser = positive_real)]
    pub scale: Real,
    #[command(flatten)]
    pub hand: HandArgs,
    /// Write a Foxglove MCAP scene here.
    #[arg(long, value_name = "FILE")]
    pub mcap: Option<PathBuf>,
    /// Write one PNG per grasp into this folder (created if missing).
    #[arg(long, value_name = "DIR")]
    pub png: Option<PathBuf>,
    /// Width of one view in the PNGs, pixels.
    #[arg(long, default_value_t = 640, value_parser = positive_int::<u32>)]
    pub width: u32,
    /// Height of the PNGs, pixels.
    #[arg(long, default_value_t = 480, value_parser = positive_int::<u32>)]
    pub height: u32,
    /// Show only the certified grasps.
    #[arg(long)]
    pub certified_only: bool,
}

impl TryFrom<ViewArgs> for ViewConfig {
    type Error = ArgsError;

    /// Checks there is something to write, loads the object given (if any) and the hand.
    fn try_from(args: ViewArgs) -> Result<Self, ArgsError> {
        if args.mcap.is_none() && args.png.is_none() {
            return Err(ArgsError::Invalid(
                "nothing to write: give --mcap FILE and/or --png DIR".into(),
            ));
        }
        let object = match (&args.object, &args.mesh) {
            (Some(name), _) => Some(Object::from_catalogue(name, args.ycb_dir.as_deref())),
            (None, Some(path)) => Some(Object::from_file(path, args.scale, None)),
            (None, None) => None,
        }
        .transpose()
        .map_err(ArgsError::Object)?;
        Ok(ViewConfig {
            grasps: args.grasps,
            object,
            hand: args.hand.load().map_err(ArgsError::Hand)?,
            mcap: args.mcap,
            png: args.png,
            render: RenderOptions {
                width: args.width,
                height: args.height,
                ..RenderOptions::default()
            },
            certified_only: args.certified_only,
        })
    }
}
