//! `gen_dataset`: regenerate the certified grasp dataset for the six YCB objects (MCAP).

use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;

/// Regenerate the paper's training set: for each YCB object and each stable rest pose on the
/// table, enumerate fingertip triples over surface candidates and keep those that the wrench
/// QP and a collision-aware IK of the hand certify. Writes one MCAP file.
#[derive(Parser, Debug)]
#[command(version, about, long_about)]
struct Args {
    /// Output MCAP file.
    #[arg(long, default_value = "dataset.mcap")]
    out: PathBuf,
    /// Folder of real YCB scans `NAME_textured.obj`; default: built-in shapes.
    #[arg(long, value_name = "DIR")]
    ycb_dir: Option<PathBuf>,
    /// Objects to include (default: all six).
    #[arg(long, value_delimiter = ',')]
    objects: Vec<String>,
    /// Random seed; the output depends only on it and the configuration.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// This process's share of the work, `K/N`.
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    #[command(flatten)]
    hand: dexgrasp::cli::HandArgs,
}

fn main() -> ExitCode {
    dexgrasp::cli::init_logging();
    let args = Args::parse();
    tracing::debug!(?args, "parsed");
    eprintln!(
        "gen_dataset: dataset generation is not part of this release yet (it needs the wrench QP \
         and grasp refinement); run `gen_dataset --help` for the planned interface"
    );
    ExitCode::from(2)
}
