//! Converts a folder of VMD motions on a PMD model into an mmd46 data set (`.npy` arrays and
//! `index.json`).
//!
//! ```text
//! cargo run -p csgn-mmd --example convert -- --model M.pmd --motions DIR --out OUT [--no-ik]
//! ```

use std::path::PathBuf;

use clap::Parser;
use csgn_mmd::{EvalOptions, convert_motion_folder, mmd46_pyramid};

/// Convert MikuMikuDance motions into (4, 46, T) quaternion sequences.
#[derive(Parser)]
struct Args {
    /// The PMD model the motions are played on.
    #[arg(long)]
    model: PathBuf,
    /// The folder of `.vmd` motions.
    #[arg(long)]
    motions: PathBuf,
    /// The output folder.
    #[arg(long)]
    out: PathBuf,
    /// Do not solve the leg IK chains.
    #[arg(long)]
    no_ik: bool,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let options = EvalOptions { solve_ik: !args.no_ik, ..EvalOptions::default() };
    let index =
        convert_motion_folder(&args.model, &args.motions, &args.out, &options, &mut |done, total, name| {
            if done < total {
                eprintln!("[{}/{total}] {name}", done + 1);
            }
        })?;
    let total_frames: usize = index.sequences.iter().map(|s| s.n_frames).sum();
    println!(
        "{} motions, {total_frames} frames at {} fps on model `{}` -> {}",
        index.sequences.len(),
        index.fps,
        index.model,
        args.out.display()
    );
    println!("mmd46 pyramid: {:?} (paper: [46, 20, 5, 1])", mmd46_pyramid().sizes());
    Ok(())
}
