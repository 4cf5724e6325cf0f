//! The `csgn` command line: one subcommand per task. New subcommands add a variant to [`Command`]
//! and a module of their own beside `data`.

pub mod data;
pub mod tour;

use anyhow::Result;
use clap::{Parser, Subcommand};

/// The command line of csgn-rs.
#[derive(Debug, Parser)]
#[command(
    name = "csgn",
    version,
    about = "Skeleton-based action synthesis with CSGN (ICCV 2019): data, training, sampling and metrics",
    long_about = "csgn trains and samples the Convolutional Sequence Generation Network of \"Convolutional \
Sequence Generation for Skeleton-Based Action Synthesis\" (ICCV 2019).\n\n\
You need no data to start: `csgn data synth` writes a synthetic NTU-25 action dataset generated on the \
fly from a seed. With NTU RGB+D, convert the raw .skeleton files with `csgn data convert-ntu`, or use \
ST-GCN's preprocessed train_data.npy/train_label.pkl directly. Look into any file with `csgn data inspect`.\n\n\
Examples:\n\n  csgn data synth --output data/synth\n  csgn data inspect data/synth/train_data.npy\n  \
csgn data convert-ntu --input nturgb+d_skeletons --output data/ntu"
)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands of `csgn`.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Convert, inspect and generate skeleton data (NTU RGB+D, ST-GCN files, BVH, synthetic).
    #[command(subcommand)]
    Data(data::DataCommand),
    /// Run the most complete pipeline that exists today end to end on the synthetic data (start here).
    Tour(tour::TourArgs),
}

/// Runs the parsed command line.
pub fn run(cli: &Cli) -> Result<()> {
    match &cli.command {
        Command::Data(command) => data::run(command),
        Command::Tour(args) => tour::run_tour(args),
    }
}
