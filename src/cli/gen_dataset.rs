//! The arguments of `gen_dataset` and their conversion into the generator's configuration.

use crate::dataset::units::Shard;
use crate::dataset::ConfigError;
use crate::pipeline::gen_dataset::{GenConfig, Preset, RunOptions};
use clap::{Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

/// Regenerate the paper's training set (§3.3.1) with certified grasps.
///
/// For each object (the YCB catalogue, seeded procedural shapes, or a folder of meshes) and
/// each stable rest pose on the table: sample candidate surface
/// points, enumerate all triples, prune them cheapest first (pairwise distance ≥ 3 cm, a
/// friction-cone balance condition, the hand's span, the wrench QP J ≤ 1e-4 at the certificate's μ, --friction), then
/// run IK over the assignments of each surviving triple to (thumb, index, middle), the bilevel
/// step, and `certify` from the final configuration alone. Certified grasps, the
/// network-input clouds and a description of the run go to one MCAP file (channels /grasps,
/// /clouds as foxglove.PointCloud, /meta).
///
/// The output depends only on the seed and the options, not on --threads or --shard. A
/// killed run resumes from OUT.partial/ when rerun with the same command. With --shard K/N,
/// N processes (e.g. a Slurm job array, K = $SLURM_ARRAY_TASK_ID) each write a shard file,
/// and `gen_dataset merge --out FILE SHARD...` combines them into the same file a single
/// process writes.
#[derive(Parser, Debug)]
#[command(
    version,
    about,
    long_about,
    args_conflicts_with_subcommands = true,
    after_help = super::EXIT_CODES_HELP, allow_negative_numbers = true
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    #[command(flatten)]
    pub run: RunArgs,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Combine the shard files of `gen_dataset --shard K/N` runs into one dataset, identical
    /// to a single-process run.
    Merge {
        /// The dataset to write.
        #[arg(long)]
        out: PathBuf,
        /// The shard files, all N of them, in any order.
        #[arg(required = true)]
        shards: Vec<PathBuf>,
    },
}

#[derive(ValueEnum, Clone, Copy, Debug)]
pub enum PresetArg {
    /// All six objects, the 2 most probable rest poses, 256 candidates, at most 16 IK
    /// attempts and 8 grasps per pose: a few minutes on 2 cores.
    Default,
    /// The paper's scale: all triples of 256 points, all rest poses, no caps (days of CPU).
    Paper,
}

#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// Output MCAP file (with --shard: this shard's file, for `gen_dataset merge`).
    #[arg(long, default_value = "dataset.mcap")]
    pub out: PathBuf,
    /// Starting configuration; the options below override it.
    #[arg(long, value_enum, default_value = "default")]
    pub preset: PresetArg,
    /// `all`, `none`, or entries separated by commas: catalogue names (003_cracker_box,
    /// 004_sugar_box, 005_tomato_soup_can, 006_mustard_bottle, 009_gelatin_box,
    /// 010_potted_meat_can; short names such as `mustard_bottle` work too) and
    /// `procedural:N`: N random shapes (box, cylinder, ellipsoid, superquadric, cone, torus
    /// segment, capsule; 3–20 cm, one side ≤ 10 cm so the hand spans it, 200–1200 kg/m³)
    /// named procedural_0000 …, drawn from --seed (`procedural:N@SEED`: from SEED), so
    /// procedural:5 is a prefix of procedural:10. Their records name the mesh
    /// `procedural:SEED:INDEX`, and each is written as OUT_STEM.meshes/NAME.obj beside OUT.
    #[arg(long, value_delimiter = ',', default_value = "all")]
    pub objects: Vec<String>,
    /// Folder of real YCB scans `NAME_textured.obj` (e.g. ../shared/assets/ycb/meshes);
    /// default: built-in shapes of the objects' true dimensions.
    #[arg(long, value_name = "DIR")]
    pub ycb_dir: Option<PathBuf>,
    /// Add every .obj, .stl and .ply file in DIR (in metres, checked as `infer --mesh`
    /// checks a mesh) as an object named by its file stem, mass 0.3 kg; their records name
    /// the file's path. With `--objects none`, only these.
    #[arg(long, value_name = "DIR")]
    pub mesh_dir: Option<PathBuf>,
    /// Random seed; the output depends only on it and the options.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Candidate surface points per (object, rest pose), before those within 1.5 cm of the
    /// table are left out [preset: 256].
    #[arg(long, value_parser = super::positive_int::<usize>)]
    pub points: Option<usize>,
    /// Points of each network-input complete cloud; a camera view keeps at most this many
    /// [preset: 2048].
    #[arg(long, value_parser = super::positive_int::<usize>)]
    pub cloud_points: Option<usize>,
    /// Virtual depth-camera views per rest pose, stored on /clouds with their camera poses
    /// besides the complete cloud: azimuths spread around the object, elevation 20–70°,
    /// distance 0.4–0.7 m, 640 × 480 pixels, 45° field of view (0: complete clouds only)
    /// [preset: 8].
    #[arg(long, value_name = "V")]
    pub views: Option<usize>,
    /// Standard deviation of the views' Gaussian depth noise, metres [preset: 0.0005].
    #[arg(long, value_name = "M", value_parser = super::non_negative_real)]
    pub depth_noise: Option<f64>,
    /// Use the K most probable rest poses of each object [default preset: 2; paper: all].
    #[arg(long, value_name = "K", value_parser = super::positive_int::<usize>)]
    pub rest_poses: Option<usize>,
    /// Use every rest pose (overrides the preset's --rest-poses).
    #[arg(long, conflicts_with = "rest_poses")]
    pub all_rest_poses: bool,
    /// Keep at most M certified grasps per (object, rest pose) [default preset: 8; paper:
    /// all].
    #[arg(long, value_name = "M", value_parser = super::positive_int::<usize>)]
    pub max_grasps_per_pose: Option<usize>,
    /// Give IK at most A attempts (assigned triples) per (object, rest pose), taken from a
    /// seeded shuffle of the triples that pass the cheap stages [default preset: 16; paper:
    /// all].
    #[arg(long, value_name = "A", value_parser = super::positive_int::<usize>)]
    pub max_ik_per_pose: Option<usize>,
    /// IK attempts per work unit: the grain of resume and sharding [default preset: 4;
    /// paper: 16].
    #[arg(long, value_parser = super::positive_int::<usize>)]
    pub unit_attempts: Option<usize>,
    /// Screen S planned attempts per full IK attempt: each unit runs IK's cheap reach phase
    /// (forward kinematics only, about 6 ms) on S × unit-attempts assigned triples and the
    /// full IK, bilevel step and certificate on the unit-attempts that reach best
    /// (on four real scans, 129 of 160 attempts in the best quarter passed IK, 70 of 160
    /// unscreened);
    /// 1 turns screening off. --max-ik-per-pose counts full IK attempts [default preset: 4;
    /// paper: 1].
    #[arg(long, value_name = "S", value_parser = super::positive_int::<usize>)]
    pub screen: Option<usize>,
    /// Flood up to K neighbours from each certified planned attempt: an assignment with one
    /// finger of a certified one moved to a candidate within 2.5 cm, tried by an IK
    /// warm-started from that certified configuration (one seed, no screen) and certified
    /// like any other; each that certifies has its own neighbours tried in turn. No
    /// assignment is tried twice: a neighbour belongs to the planned attempt nearest to it,
    /// and is never itself planned. A unit stops once it holds --max-grasps-per-pose.
    /// 0 turns them off [default: 256].
    #[arg(long, value_name = "K")]
    pub neighbours: Option<usize>,
    /// Worker threads (default: all cores). Does not change the output.
    #[arg(long, value_parser = super::positive_int::<usize>)]
    pub threads: Option<usize>,
    /// Run only shard K of N (0 ≤ K < N) and write a shard file; see `gen_dataset merge`.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<String>,
    #[command(flatten)]
    pub hand: super::HandArgs,
    #[command(flatten)]
    pub certify: super::CertifyArgs,
}

impl From<PresetArg> for Preset {
    fn from(p: PresetArg) -> Self {
        match p {
            PresetArg::Default => Preset::Default,
            PresetArg::Paper => Preset::Paper,
        }
    }
}

impl From<&RunArgs> for GenConfig {
    /// The preset with the options given on top of it.
    fn from(a: &RunArgs) -> Self {
        let mut c = GenConfig::preset(a.preset.into());
        match a.objects.as_slice() {
            [one] if one == "all" => {}
            [one] if one == "none" => c.objects.clear(),
            given => c.objects = given.to_vec(),
        }
        c.ycb_dir = a.ycb_dir.clone();
        c.mesh_dir = a.mesh_dir.clone();
        c.seed = a.seed;
        c.points = a.points.unwrap_or(c.points);
        c.cloud_points = a.cloud_points.unwrap_or(c.cloud_points);
        c.views = a.views.unwrap_or(c.views);
        c.view.intrinsics.depth_noise = a.depth_noise.unwrap_or(c.view.intrinsics.depth_noise);
        if a.all_rest_poses {
            c.rest_poses = None;
        } else if a.rest_poses.is_some() {
            c.rest_poses = a.rest_poses;
        }
        if a.max_grasps_per_pose.is_some() {
            c.max_grasps_per_pose = a.max_grasps_per_pose;
        }
        if a.max_ik_per_pose.is_some() {
            c.max_ik_per_pose = a.max_ik_per_pose;
        }
        c.unit_attempts = a.unit_attempts.unwrap_or(c.unit_attempts);
        c.screen = a.screen.unwrap_or(c.screen);
        c.neighbours = a.neighbours.unwrap_or(c.neighbours);
        c.refine.certificate = a.certify.options();
        c.prune.mu = a.certify.friction;
        c
    }
}

impl TryFrom<&RunArgs> for RunOptions {
    type Error = ConfigError;

    /// The output, threads and shard; fails on a `--shard` that is not `K/N`.
    fn try_from(a: &RunArgs) -> Result<Self, ConfigError> {
        Ok(RunOptions {
            out: a.out.clone(),
            threads: a.threads,
            shard: a.shard.as_deref().map(Shard::parse).transpose()?,
        })
    }
}
