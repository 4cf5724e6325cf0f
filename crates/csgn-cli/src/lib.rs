//! The `csgn` command line of csgn-rs (Convolutional Sequence Generation Network, ICCV 2019): one
//! module per subcommand group, each parsing its arguments (clap), calling the library crates
//! (csgn-data, csgn-mmd, csgn-train, csgn-metrics, csgn-viz) and printing what they return. The
//! binary `csgn` is [`main`]: [`Cli::parse`], [`run`] and, on an error, [`error_line`].
//!
//! New subcommands add a variant to [`Command`] and a module of their own beside [`data`].
//!
//! ```
//! use clap::Parser;
//! use csgn_cli::{Cli, Command, run};
//!
//! // `csgn train --print-example-config`: prints the commented example configuration.
//! let cli = Cli::try_parse_from(["csgn", "train", "--print-example-config"])?;
//! assert!(matches!(&cli.command, Command::Train(args) if args.print_example_config));
//! run(&cli)?;
//!
//! // Unknown flags are refused before anything runs.
//! assert!(Cli::try_parse_from(["csgn", "train", "--no-such-flag"]).is_err());
//! # Ok::<(), anyhow::Error>(())
//! ```

pub mod baseline;
pub mod data;
pub mod eval;
pub mod export;
pub mod generate;
pub mod plot;
pub mod ranks;
pub mod render;
pub mod train;

use std::process::ExitCode;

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
    /// Train CSGN (G, D, H) with WGAN-GP from a TOML configuration.
    Train(train::TrainArgs),
    /// Continue a run from its newest checkpoint (bitwise-exact resume).
    Resume(train::ResumeArgs),
    /// Print the presets and parameter counts of the Table 2 baselines (ERD, acLSTM, HP-GAN, Two-Stage).
    Baselines(baseline::BaselinesArgs),
    /// Print the parameter counts of the Table 4 generator variants.
    Params(train::ParamsArgs),
    /// Generate sequences of any length from a trained run (.npy).
    Sample(generate::SampleArgs),
    /// Continue the first frames of a sequence K ways (H + GP conditioning + G).
    Predict(generate::PredictArgs),
    /// Fill a sequence around observed frame ranges.
    Complete(generate::CompleteArgs),
    /// Interpolate between two sequences in latent space.
    Interpolate(generate::InterpolateArgs),
    /// Draw sequences as an animated GIF, a PNG strip of frames or a self-contained HTML player.
    #[command(long_about = render::RENDER_HELP)]
    Render(render::RenderArgs),
    /// Plot training curves or a skeleton's graph pyramid as SVG.
    #[command(subcommand)]
    Plot(plot::PlotCommand),
    /// Train the ST-GCN evaluation classifier of the metrics.
    #[command(subcommand)]
    Classifier(eval::ClassifierCommand),
    /// Score generated sequences with FID and IS (short, mean-ensemble, mean-time; paper Table 2).
    #[command(long_about = eval::EVAL_HELP)]
    Eval(eval::EvalArgs),
    /// Write mmd46 quaternion sequences as MikuMikuDance VMD motions or BVH.
    Export(export::ExportArgs),
}

/// An error and its causes on one line, outermost first ("converting X: reading Y: line 12: ..."),
/// without repeats: a cause whose text the line already holds (an error that prints its source in
/// its own message) is left out, and line breaks become spaces.
pub fn error_line(error: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in error.chain() {
        let text = cause.to_string().split_whitespace().collect::<Vec<_>>().join(" ");
        if text.is_empty() || line.contains(&text) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line
}

impl Command {
    /// The command as the user typed it (`csgn train`), for messages.
    pub fn name(&self) -> &'static str {
        match self {
            Command::Data(_) => "csgn data",
            Command::Train(_) => "csgn train",
            Command::Resume(_) => "csgn resume",
            Command::Baselines(_) => "csgn baselines",
            Command::Params(_) => "csgn params",
            Command::Sample(_) => "csgn sample",
            Command::Predict(_) => "csgn predict",
            Command::Complete(_) => "csgn complete",
            Command::Interpolate(_) => "csgn interpolate",
            Command::Render(_) => "csgn render",
            Command::Plot(_) => "csgn plot",
            Command::Classifier(_) => "csgn classifier",
            Command::Eval(_) => "csgn eval",
            Command::Export(_) => "csgn export",
        }
    }

    /// Whether the command splits its work over MPI ranks (`mpirun -np K csgn ...`): training's
    /// batches, the sequences of `csgn sample` and the snippets of `csgn eval`.
    pub fn splits_over_ranks(&self) -> bool {
        matches!(self, Command::Train(_) | Command::Resume(_) | Command::Sample(_) | Command::Eval(_))
    }
}

/// Runs the parsed command line.
pub fn run(cli: &Cli) -> Result<()> {
    match &cli.command {
        Command::Data(command) => data::run(command),
        Command::Train(a) => train::run_train(a),
        Command::Resume(a) => train::run_resume(a),
        Command::Params(a) => train::run_params(a),
        Command::Baselines(a) => baseline::run_baselines(a),
        Command::Sample(a) => generate::run_sample(a),
        Command::Predict(a) => generate::run_predict(a),
        Command::Complete(a) => generate::run_complete(a),
        Command::Interpolate(a) => generate::run_interpolate(a),
        Command::Render(a) => render::run_render(a),
        Command::Plot(c) => plot::run(c),
        Command::Classifier(c) => eval::run_classifier(c),
        Command::Eval(a) => eval::run_eval(a),
        Command::Export(a) => export::run_export(a),
    }
}

/// The `csgn` program: parses the process's arguments (clap prints help, version and usage errors
/// and exits itself), runs the command, and prints an error as one `error: ...` line on standard
/// error with exit status 1.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let launched = ranks::launched_ranks(|name| std::env::var(name).ok());
    let refused = ranks::refuse_unsupported_ranks(
        launched.as_ref(),
        cli.command.splits_over_ranks(),
        cfg!(feature = "mpi"),
        cli.command.name(),
    );
    if let Some(message) = refused {
        eprintln!("error: {message}");
        return ExitCode::FAILURE;
    }
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {}", error_line(&error));
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::error_line;

    #[test]
    fn error_lines_do_not_repeat_a_cause_that_the_message_already_holds() {
        // The reproducer: a corrupt checkpoint printed "...: cannot read entry: Invalid checksum" twice.
        let npz = csgn_nn::io::NpzError::Format {
            path: "run/checkpoints/step-00000002.npz".into(),
            array: "g.param.w".into(),
            message: "cannot read entry: Invalid checksum".into(),
        };
        let error =
            anyhow::Error::new(csgn_train::TrainError::from(npz)).context("cannot resume the run in run");
        let line = error_line(&error);
        assert_eq!(line.matches("Invalid checksum").count(), 1, "{line}");
        assert!(line.starts_with("cannot resume the run in run: checkpoint: run/checkpoints/"), "{line}");
        // Causes that add something are kept, and line breaks go.
        let io = std::io::Error::other("disk full\nretry");
        let line = error_line(&anyhow::Error::new(io).context("writing x.npy"));
        assert_eq!(line, "writing x.npy: disk full retry");
    }

    #[test]
    fn training_sampling_and_evaluation_split_over_ranks_and_nothing_else() {
        use clap::Parser;
        let splits =
            |args: &[&str]| crate::Cli::try_parse_from(args).expect("parses").command.splits_over_ranks();
        assert!(splits(&["csgn", "train", "--config", "c.toml"]));
        assert!(splits(&["csgn", "resume", "runs/r"]));
        assert!(splits(&["csgn", "sample", "runs/r", "--out", "s.npy"]));
        assert!(splits(&["csgn", "eval", "--classifier", "c.npz", "--samples", "s.npy"]));
        assert!(!splits(&["csgn", "params"]));
        assert!(!splits(&["csgn", "predict", "runs/r", "--synthetic-clip", "0", "--out", "p.npy"]));
        assert!(!splits(&["csgn", "render", "--input", "s.npy", "--out", "s.gif"]));
    }
}
