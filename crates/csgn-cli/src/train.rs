//! `csgn train`, `csgn resume` and `csgn params`: training runs and the model sizes of Table 4.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use csgn_graph::{GraphPyramid, Skeleton};
use csgn_nn::nn::Module;
use csgn_train::baselines::{BaselineConfig, BaselineKind, BaselineTrainer, is_baseline_run};
use csgn_train::config::{EXAMPLE_CONFIG, TrainConfig};
use csgn_train::model::{Generator, table4_variants};
use csgn_train::run_folder::ResumeReport;
use csgn_train::trainer::Trainer;
use rand::SeedableRng;

use crate::ranks::{Ranks, launched_ranks};

/// Train a CSGN model (generator, critic and inverse mapping) with WGAN-GP.
#[derive(Debug, Args)]
#[command(
    long_about = "Train a CSGN model (generator G, critic D, inverse mapping H) with WGAN-GP as in the paper's \
section 6: Adam (lr 2e-4, betas 0.5/0.999), gradient penalty 10 towards norm 0.1, 5 critic steps per \
generator step, GP latent prior with base scale 100.\n\n\
Everything is set in a TOML file. Start from the example:\n\n  \
csgn train --print-example-config > tiny.toml\n  \
csgn train --config tiny.toml\n\n\
The run folder <out_dir>/<name> receives config.toml, run.json (command, seed, versions), log.jsonl \
(one line per step: critic loss, Wasserstein estimate, gradient penalty, generator loss, cycle loss, step \
time), diagnostics.jsonl, and checkpoints/ (every checkpoint_every steps, written atomically). If a loss \
becomes NaN or infinite, training stops and the last good checkpoint is kept; lower training.lr in \
RUN_DIR/config.toml and continue with `csgn resume RUN_DIR` (from step 0 if no checkpoint was written). \
With --restart, a run folder that holds no checkpoint yet is started over with the given configuration.\n\n\
The baselines of the paper's Table 2 train with --model erd|aclstm|hpgan|two-stage, each with its own \
recipe (docs/baselines.md). Without --config, --preset tiny|small|paper trains on 512 synthetic clips into \
runs/<model>-<preset>; with --config FILE the file is a baseline configuration:\n\n  \
csgn train --model erd --print-example-config > erd.toml\n  \
csgn train --model erd --config erd.toml\n  \
csgn sample runs/erd-small --n 8 --frames 300 --out erd.npy"
)]
pub struct TrainArgs {
    /// The TOML configuration file (CSGN's, or a baseline's with --model).
    #[arg(long, value_name = "FILE", required_unless_present_any = ["print_example_config", "model"])]
    pub config: Option<PathBuf>,
    /// Print a commented example configuration (tiny preset, synthetic data) and exit.
    #[arg(long)]
    pub print_example_config: bool,
    /// Train a Table 2 baseline instead of CSGN: erd, aclstm, hpgan or two-stage (default: csgn).
    #[arg(long, value_name = "MODEL")]
    pub model: Option<String>,
    /// Baseline preset (tiny, small, paper) used without --config (on 512 synthetic clips) and by
    /// --print-example-config with --model.
    #[arg(long, value_name = "PRESET", default_value = "small")]
    pub preset: String,
    /// Do not draw a progress bar.
    #[arg(long)]
    pub no_progress: bool,
    /// Start the run over in a run folder that holds no checkpoint yet (a run stopped by a kill
    /// during its first checkpoint, or by a NaN before it), replacing its configuration and logs.
    #[arg(long)]
    pub restart: bool,
}

/// Continue a stopped or interrupted run from its newest checkpoint.
#[derive(Debug, Args)]
#[command(
    long_about = "Continue a run exactly where its newest checkpoint left it: parameters, optimizer moments, \
the random generator and the step are restored, so the result is bitwise the same as an uninterrupted run. \
To train longer, raise training.steps in RUN_DIR/config.toml first.\n\nExample:\n\n  csgn resume runs/tiny-synthetic"
)]
pub struct ResumeArgs {
    /// The run folder (the one holding config.toml and checkpoints/).
    #[arg(value_name = "RUN_DIR")]
    pub run_dir: PathBuf,
    /// Do not draw a progress bar.
    #[arg(long)]
    pub no_progress: bool,
}

/// Print the parameter counts of the six generator variants of Table 4.
#[derive(Debug, Args)]
#[command(
    long_about = "Build the six generator variants of the paper's Table 4 (Temp-Conv, ST-GCN, ST-SGCN, CSGN-GC, \
CSGN, CSGN-Narrow) with the paper-ntu channels of Table 1 on the NTU-25 skeleton and print their \
parameter counts next to the paper's."
)]
pub struct ParamsArgs {}

/// Runs `csgn train`.
pub fn run_train(args: &TrainArgs) -> Result<()> {
    if let Some(model) = args.model.as_deref().filter(|m| *m != "csgn") {
        return run_train_baseline(args, model);
    }
    if args.print_example_config {
        print!("{EXAMPLE_CONFIG}");
        return Ok(());
    }
    let path = args.config.as_ref().context("--config FILE is required (see --print-example-config)")?;
    let config = TrainConfig::load(path)?;
    let run_dir = config.run_dir();
    let command: Vec<String> = std::env::args().collect();
    // Declared before the trainer, so that MPI is finalised after the trainer is gone.
    let ranks = Ranks::start()?;
    let started = if args.restart {
        Trainer::restart_on(config, run_dir.clone(), &command, ranks.communicator())
    } else {
        Trainer::new_on(config, Some(run_dir.clone()), &command, ranks.communicator())
    };
    let mut trainer = started.with_context(|| format!("cannot start the run in {}", run_dir.display()))?;
    if ranks.is_leader() {
        eprintln!(
            "csgn train: run folder {}; G {} / D {} / H {} parameters{}",
            run_dir.display(),
            trainer.generator().num_parameters(),
            trainer.critic().num_parameters(),
            trainer.inverse().num_parameters(),
            rank_note(&ranks)
        );
    }
    trainer.run(!args.no_progress && ranks.is_leader())?;
    if ranks.is_leader() {
        eprintln!(
            "csgn train: done at step {}; checkpoints in {}/checkpoints",
            trainer.step(),
            run_dir.display()
        );
    }
    Ok(())
}

/// `; batches split over K ranks` for a data-parallel run, nothing on one process.
fn rank_note(ranks: &Ranks) -> String {
    if ranks.size() > 1 { format!("; batches split over {} MPI ranks", ranks.size()) } else { String::new() }
}

/// Refuses a baseline under several MPI ranks: only CSGN's trainer and sampler split their work;
/// `what` is what the baselines do (`train`, `sample`).
pub(crate) fn baselines_on_one_rank(what: &str) -> Result<()> {
    if let Some((n, variable)) = launched_ranks(|name| std::env::var(name).ok()).filter(|(n, _)| *n > 1) {
        bail!(
            "the Table 2 baselines {what} on one process, but this one was started as one of {n} ranks \
             ({variable}); start it without mpirun"
        );
    }
    Ok(())
}

/// Runs `csgn train --model erd|aclstm|hpgan|two-stage`.
fn run_train_baseline(args: &TrainArgs, model: &str) -> Result<()> {
    baselines_on_one_rank("train")?;
    let kind: BaselineKind = model.parse()?;
    if args.print_example_config {
        print!("{}", BaselineConfig::example(kind, &args.preset)?);
        return Ok(());
    }
    let config = match &args.config {
        Some(path) => {
            let config = BaselineConfig::load(path)?;
            if config.kind() != kind {
                anyhow::bail!("{} configures {} (model.kind), not {kind}", path.display(), config.kind());
            }
            config
        }
        None => BaselineConfig::preset(
            kind,
            &args.preset,
            csgn_train::data::DataSource::Synthetic { n_clips: 512, seed: 7, noise: false },
            csgn_train::config::SkeletonSection { name: "ntu25".into() },
            PathBuf::from("runs"),
            format!("{kind}-{}", args.preset),
            1,
        )?,
    };
    let run_dir = config.run_dir();
    let command: Vec<String> = std::env::args().collect();
    let started = if args.restart {
        BaselineTrainer::restart(config, &command)
    } else {
        BaselineTrainer::new_with_command(config, &command)
    };
    let mut trainer = started.with_context(|| format!("cannot start the run in {}", run_dir.display()))?;
    let counts: Vec<String> =
        trainer.parameter_counts().iter().map(|(name, n)| format!("{name} {n}")).collect();
    eprintln!(
        "csgn train: {} run folder {}; parameters: {}",
        kind.paper_name(),
        run_dir.display(),
        counts.join(", ")
    );
    trainer.run(!args.no_progress)?;
    eprintln!(
        "csgn train: done at step {}; checkpoints in {}/checkpoints",
        trainer.step(),
        run_dir.display()
    );
    Ok(())
}

/// Runs `csgn resume`.
pub fn run_resume(args: &ResumeArgs) -> Result<()> {
    if is_baseline_run(&args.run_dir) {
        baselines_on_one_rank("train")?;
        let mut trainer = BaselineTrainer::resume(&args.run_dir)
            .with_context(|| format!("cannot resume the baseline run in {}", args.run_dir.display()))?;
        report_resume(trainer.resume_report());
        eprintln!(
            "csgn resume: continuing {} ({}) from step {}",
            args.run_dir.display(),
            trainer.kind().paper_name(),
            trainer.step()
        );
        trainer.run(!args.no_progress)?;
        eprintln!("csgn resume: done at step {}", trainer.step());
        return Ok(());
    }
    let ranks = Ranks::start()?;
    let mut trainer = Trainer::resume_on(&args.run_dir, ranks.communicator())
        .with_context(|| format!("cannot resume the run in {}", args.run_dir.display()))?;
    if ranks.is_leader() {
        report_resume(trainer.resume_report());
        eprintln!(
            "csgn resume: continuing {} from step {}{}",
            args.run_dir.display(),
            trainer.step(),
            rank_note(&ranks)
        );
    }
    trainer.run(!args.no_progress && ranks.is_leader())?;
    if ranks.is_leader() {
        eprintln!("csgn resume: done at step {}", trainer.step());
    }
    Ok(())
}

fn report_resume(report: Option<&ResumeReport>) {
    for line in report.map(ResumeReport::lines).unwrap_or_default() {
        eprintln!("csgn resume: {line}");
    }
}

/// Runs `csgn params`.
pub fn run_params(_args: &ParamsArgs) -> Result<()> {
    let pyramid = GraphPyramid::build(&Skeleton::ntu25());
    println!("{:<12} {:>12} {:>12} {:>12}", "variant", "ours", "effective", "paper");
    for row in table4_variants() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let generator = Generator::new(&row.config, &pyramid, &mut rng)?;
        println!(
            "{:<12} {:>11.2}M {:>11.2}M {:>11.1}M",
            row.name,
            generator.num_parameters() as f64 / 1e6,
            generator.num_effective_parameters() as f64 / 1e6,
            row.paper_params / 1e6
        );
    }
    Ok(())
}
