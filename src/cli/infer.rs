//! The `infer` command line and its conversion into a [`InferConfig`].

use super::{
    parse_placement, parse_pose, positive_int, positive_real, read_placements, ArgsError, HandArgs,
    ObjectArgs,
};
use crate::optimisation::RefineConfig;
use crate::pipeline::infer::{
    default_model_dir, BodyPose, InferConfig, InferTask, LatentPriorChoice,
};
use crate::pipeline::plan_grasps::{PlanConfig, PlanOutputs};
use crate::pipeline::proposers::ProposerChoice;
use clap::Parser;
use std::path::PathBuf;

/// Plan N diverse, physically certified grasps on an object resting on a table.
///
/// By default the shipped CVAE (or `--model DIR`) proposes finger placements from the object's
/// point cloud (z ~ N(0, I) through the decoder), helped by the dataset generator's analytic
/// pruning chain when it certifies little (`--proposer`); each placement is projected onto the
/// surface, solved by IK, refined by the bilevel optimisation (Eq. 6) and certified from its
/// final configuration alone, rejecting and resampling until `--grasps N` distinct certified
/// grasps or the budget.
/// With `--contacts` or `--contacts-file` (thumb; index; middle in the object's body frame)
/// the given placements are refined instead. The result is a `dexgrasp.grasps/1` JSON file,
/// optionally a Foxglove scene (`--mcap`) and pictures (`--png`).
#[derive(Parser, Debug)]
#[command(version, about, long_about, after_help = super::EXIT_CODES_HELP, allow_negative_numbers = true)]
pub struct InferArgs {
    #[command(flatten)]
    pub object: ObjectArgs,
    #[command(flatten)]
    pub hand: HandArgs,
    #[command(flatten)]
    pub certify: super::CertifyArgs,
    /// Print the object's stable rest poses on a table (top at z = 0), most probable first.
    #[arg(long)]
    pub list_rest_poses: bool,
    /// One placement "x,y,z;x,y,z;x,y,z" (metres, body frame): thumb; index; middle.
    // A leading minus is a coordinate, not a flag.
    #[arg(long, conflicts_with = "contacts_file", allow_hyphen_values = true)]
    pub contacts: Option<String>,
    /// A file of placements, one "x,y,z;x,y,z;x,y,z" per line (# comments allowed).
    #[arg(long, value_name = "FILE")]
    pub contacts_file: Option<PathBuf>,
    /// Which rest pose (see --list-rest-poses) places the object on the table.
    #[arg(long, default_value_t = 0, conflicts_with = "object_pose")]
    pub rest_pose: usize,
    /// Place the body frame in the world directly: "x y z qw qx qy qz" (metres), e.g. from a
    /// perception system. Replaces --rest-pose.
    #[arg(long, value_name = "POSE", allow_hyphen_values = true)]
    pub object_pose: Option<String>,
    /// Output grasps file (dexgrasp.grasps/1).
    #[arg(long, default_value = "grasps.json")]
    pub out: PathBuf,
    /// A trained model folder (`train --out DIR`); default: the model shipped in data/model.
    #[arg(long, value_name = "DIR")]
    pub model: Option<PathBuf>,
    /// Where placements come from: `cvae` the model alone (the paper, with --no-bilevel and
    /// --no-ik its ablations); `analytic` the dataset generator's pruning chain (distance,
    /// friction cones, hand span, wrench QP) on the observed cloud, no model needed; `mixed`
    /// the model first, screened by that chain (`--cvae-screen`); after its first batch, while fewer than 50 % of the model's samples
    /// certify, each batch is split between the two by their certified shares so far (at
    /// least half analytic). On a single camera view `mixed` leads with the chain and the
    /// model proposes only when the chain runs dry (it certifies almost nothing on views).
    #[arg(long, value_enum, default_value_t = ProposerChoice::Mixed)]
    pub proposer: ProposerChoice,
    /// The CVAE draws N placements for each one it proposes and proposes the best: those
    /// that pass the analytic chain's tests at their projected contacts (stable pad normals,
    /// pair distance, friction cones, hand span, wrench QP) first, then the rest by the
    /// wrench QP's residual. 1: every draw is refined, as in the paper. Default: 4 with
    /// `--proposer mixed`, 1 with `cvae`.
    #[arg(long, value_name = "N", value_parser = positive_int::<usize>)]
    pub cvae_screen: Option<usize>,
    /// Where the CVAE draws z from. `posteriors` (default): the training set's aggregate
    /// posterior itself, a mixture of the encoder's posteriors N(μᵢ, diag σᵢ²) over 4096
    /// training grasps that `train` keeps in the model's config.json, each drawn with equal
    /// chance. `standard`: N(0, I), as in the paper. `fitted`: the Gaussian with that mixture's
    /// mean and covariance. A model without them in its config.json draws from N(0, I) under
    /// all three. The shipped model is trained with a small KL weight (α = 0.0003), whose
    /// posteriors leave gaps in N(0, I): on the six scans (bench, seeds 0–4) `mixed`
    /// certifies 0.754 per sample with `posteriors`, 0.633 with `fitted` and 0.621 with
    /// `standard`; the CVAE alone 0.301, 0.223 and 0.193.
    #[arg(long, value_enum, default_value_t = LatentPriorChoice::Posteriors)]
    pub latent_prior: LatentPriorChoice,
    /// N: certified grasps wanted from the model.
    #[arg(long, default_value_t = 10, value_parser = positive_int::<usize>)]
    pub grasps: usize,
    /// Seed of the latent samples and the observed cloud's sampling.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Stop proposing after this many seconds, with fewer than N grasps if need be.
    #[arg(long, default_value_t = 60.0, value_parser = positive_real)]
    pub budget_seconds: f64,
    /// Stop proposing after this many latent samples.
    #[arg(long, default_value_t = 2000, value_parser = positive_int::<usize>)]
    pub max_samples: usize,
    /// Stop once N certified grasps in a row were near an earlier one (within 1 cm, the
    /// root of the summed squared contact distances) and fill up with those: on a small object
    /// the proposers keep finding the same few grasps. 0: search until the budget ends.
    #[arg(long, value_name = "N", default_value_t = 64)]
    pub max_duplicate_run: usize,
    /// Write a Foxglove scene (MCAP, one frame per grasp) here.
    #[arg(long, value_name = "FILE")]
    pub mcap: Option<PathBuf>,
    /// Write one two-view picture per grasp (grasp_NNN.png) into this folder.
    #[arg(long, value_name = "DIR")]
    pub png: Option<PathBuf>,
    /// Write a machine-readable report of the model run here (JSON, `dexgrasp.infer-report/1`):
    /// grasps, samples, certified, seconds, rejections by failed constraint, samples and
    /// certified grasps per proposer, and per grasp its source, seconds, samples and the mean
    /// distance from the proposed fingertip positions to the final contacts (cm).
    #[arg(long, value_name = "FILE", conflicts_with_all = ["contacts", "contacts_file"])]
    pub report: Option<PathBuf>,
    /// Skip the bilevel step: IK only, then certify (the paper's "CVAE + kinematics").
    #[arg(long)]
    pub no_bilevel: bool,
    /// The paper's "CVAE only" ablation: the nearest collision-free IK to the tip targets
    /// without the tip distance band, no bilevel step, then certify.
    #[arg(long)]
    pub no_ik: bool,
}

impl TryFrom<InferArgs> for InferConfig {
    type Error = ArgsError;

    /// Loads the object and the hand and parses the placements and the pose; a listing of
    /// rest poses parses neither.
    fn try_from(args: InferArgs) -> Result<Self, ArgsError> {
        let object = args.object.load().map_err(ArgsError::Object)?;
        let hand = args.hand.load().map_err(ArgsError::Hand)?;
        let bilevel = !(args.no_bilevel || args.no_ik);
        // `--no-ik`: no tip band in IK.
        let refine = RefineConfig {
            ik_band: !args.no_ik,
            ik_abandon_distance: args.proposer.ik_abandon_distance(),
            certificate: args.certify.options(),
            ..RefineConfig::default()
        };
        // A placement the user gives is solved for as closely as IK can: no sampling loop
        // waits on it.
        let given = RefineConfig {
            ik_accept_held: false,
            ..refine
        };
        let task = if args.list_rest_poses {
            InferTask::ListRestPoses
        } else {
            match (&args.contacts, &args.contacts_file) {
                (Some(c), _) => InferTask::Refine {
                    placements: vec![parse_placement(c, "--contacts")?],
                    bilevel,
                    refine: given,
                },
                (None, Some(f)) => InferTask::Refine {
                    placements: read_placements(f)?,
                    bilevel,
                    refine: given,
                },
                (None, None) => InferTask::Plan {
                    model: args.model.clone().unwrap_or_else(default_model_dir),
                    proposer: args.proposer,
                    cvae_screen: args
                        .cvae_screen
                        .unwrap_or_else(|| args.proposer.default_cvae_screen()),
                    latent_prior: args.latent_prior,
                    plan: PlanConfig {
                        grasps: args.grasps,
                        budget_seconds: args.budget_seconds,
                        max_samples: args.max_samples,
                        max_duplicate_run: args.max_duplicate_run,
                        seed: args.seed,
                        bilevel,
                        refine,
                        ..PlanConfig::default()
                    },
                },
            }
        };
        let pose = match &args.object_pose {
            _ if args.object.is_cloud() => BodyPose::World,
            _ if args.list_rest_poses => BodyPose::RestPose(args.rest_pose),
            Some(p) => BodyPose::Given(parse_pose(p)?),
            None => BodyPose::RestPose(args.rest_pose),
        };
        Ok(InferConfig {
            object,
            hand,
            pose,
            task,
            outputs: PlanOutputs {
                json: args.out,
                mcap: args.mcap,
                png: args.png,
                report: args.report,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn task(extra: &[&str]) -> InferTask {
        let args = InferArgs::try_parse_from(["infer"].iter().chain(extra)).unwrap();
        InferConfig::try_from(args).unwrap().task
    }

    /// Planning accepts IK's first held basin (a sampling loop waits on each sample); a
    /// placement the user gives is solved for as closely as IK can.
    #[test]
    fn only_sampled_placements_take_the_first_held_basin() {
        match task(&[]) {
            InferTask::Plan { plan, .. } => assert!(plan.refine.ik_accept_held),
            other => panic!("{other:?}"),
        }
        match task(&["--contacts", "0,0,0.05;0.03,0,0.05;0,0.03,0.05"]) {
            InferTask::Refine { refine, .. } => assert!(!refine.ik_accept_held),
            other => panic!("{other:?}"),
        }
    }
}
