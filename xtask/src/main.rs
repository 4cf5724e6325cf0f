//! `cargo xtask reproduce`: the paper's tables end to end (see the library's documentation).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use xtask::options::{DatasetArg, ReproduceOptions, Scale, TableId};

mod fuzz;

/// Counts the heap of the fuzzing thread during `cargo xtask fuzz` (one thread-local read per
/// allocation otherwise).
#[global_allocator]
static ALLOCATOR: fuzz::CountingAlloc = fuzz::CountingAlloc;

/// Project tasks of csgn-rs.
#[derive(Debug, Parser)]
#[command(name = "cargo xtask", version)]
struct Cli {
    #[command(subcommand)]
    command: Task,
}

#[derive(Debug, Subcommand)]
enum Task {
    /// Reproduce the paper's Tables 2, 3 and 4 and the conditional table end to end.
    #[command(
        long_about = "Reproduce the paper's Tables 2, 3 and 4 and the conditional table (not in the paper) end \
to end: train the ST-GCN evaluation \
classifier on data no generator sees, train every generator configuration the tables need (Table 2: CSGN, \
plus the baselines; Table 3: the length-scale rows; Table 4: the six designs; the conditional table: \
action-conditioned CSGNs), \
generate N long sequences from each, score the short, mean-ensemble and mean-time FID and IS, and write \
REPORT.md, the tables as CSV and JSON, and the figures into OUT.\n\n\
Every run is cached in OUT/runs/<name>-<hash of its configuration>: running the command again skips \
finished work and resumes unfinished training from its last checkpoint.\n\n\
Scales: `quick` (a smoke run on a reduced table set, a few minutes), `default` (the tiny preset trained \
for the learning-curve studies' budgets: about 4 hours for the paper's three tables and 2 more for the conditional table on 2 cores; --dry-run prints \
the estimate for this machine), `paper` (the paper's model size, epochs and N = M = 1000; prints its estimated duration \
and needs --yes).\n\n\
Examples:\n\n  cargo xtask reproduce\n  cargo xtask reproduce --scale quick --table 2\n  \
cargo xtask reproduce --dataset ntu:/data/nturgbd/xsub --table 2,4\n  \
cargo xtask reproduce --repeats 3   (every row trained with 3 seeds: mean ± sd, which rows are separated)\n  \
cargo xtask reproduce --dataset bvh:/data/dances --out target/repro-bvh\n  \
cargo xtask reproduce --dataset mmd:data/mei --out target/repro-mmd"
    )]
    Reproduce(ReproduceArgs),
    /// Learning curves of training recipes at the default scale (FID, bone and speed diagnostics
    /// and CPU-seconds at milestone steps), written to OUT/LEARNING.md and OUT/learning.json.
    #[command(
        long_about = "Learning curves of training recipes at the default scale: each recipe (a change to \
Table 2's CSGN configuration) is trained once, resumably, and evaluated at every milestone step exactly as \
`reproduce` evaluates a row (FID and IS in the three protocols, bone-length, speed and edge diagnostics, \
frozen sequences), beside reference rows (held-out real long sequences, the same frozen at their first frame \
and shuffled in time). Recipes: default, margin, bones, bones-margin, bones-margin-ttur, ttur, data-4096, \
bones-margin-small.\n\n\
With --conditional, the recipes are action-conditioned CSGNs (projection, projection-cbn, \
projection-cbn-data-4096, auxiliary-cbn-g1), each milestone evaluated as the conditional table evaluates a \
row (recognition accuracy, diversity, FID short, per-segment accuracy of scripts), written to \
OUT/CONDITIONAL-LEARNING.md; give a `reproduce` output folder as OUT to share its data and classifier.\n\n\
Examples:\n\n  cargo xtask learning-curve\n  cargo xtask learning-curve --recipe bones --milestones 200,500,1000\n  \
cargo xtask learning-curve --conditional --recipe projection-cbn --milestones 1000,2000,3000 --out target/repro"
    )]
    LearningCurve(LearningCurveArgs),
    /// Fuzz the file parsers in process: structure-aware mutations of the committed seed files,
    /// with per-input time and memory bounds; failing inputs go to target/fuzz/<target>/.
    #[command(
        long_about = "Fuzz the file parsers in process: each input is a committed seed file (or a small \
seed derived from one) with one to four structure-aware mutations (bit flips, truncations, huge, negative, \
NaN and infinite numbers in count fields, duplicated lines, nested joints, rewritten .npy shapes), run \
through the library parser and what consumes its output under catch_unwind, a wall-time bound and a \
live-heap bound. Any panic, slow input, allocation over the bound or malformed error message is saved \
to target/fuzz/<target>/ and makes the command fail.\n\n\
Targets: npy, bvh, ntu, vmd, pmd, pkl, config (training configurations), checkpoint (checkpoint .npz files), \
skeleton (JSON and TOML skeleton spec files).\n\n\
Examples:\n\n  cargo xtask fuzz --inputs 20000\n  nice -n 19 cargo xtask fuzz --target bvh --inputs 1000000 --seed 7"
    )]
    Fuzz(FuzzArgs),
}

#[derive(Debug, clap::Args)]
struct FuzzArgs {
    /// The target (default: all of npy, bvh, ntu, vmd, pmd, pkl, config, checkpoint, skeleton), or a
    /// comma-separated list.
    #[arg(long, value_name = "TARGET")]
    target: Option<String>,
    /// Inputs per target.
    #[arg(long, default_value_t = 20_000, value_name = "N")]
    inputs: u64,
    /// Start at input I (inputs I..I+N of the campaign): a long campaign split over sittings.
    #[arg(long, default_value_t = 0, value_name = "I")]
    first: u64,
    /// The campaign seed (input i is a pure function of seed, target and i).
    #[arg(long, default_value_t = 1, value_name = "S")]
    seed: u64,
    /// The time bound of one input, milliseconds of CPU time (a hang: five times it).
    #[arg(long, default_value_t = 2000, value_name = "MS")]
    timeout_ms: u64,
    /// The fixed part of the live-heap bound of one input, MiB (plus 64 bytes per input byte).
    #[arg(long, default_value_t = 256, value_name = "MIB")]
    max_mib: usize,
    /// Run this one file (a saved failing input, say) through the target instead of a campaign.
    #[arg(long, value_name = "FILE")]
    replay: Option<PathBuf>,
}

fn fuzz(args: FuzzArgs) -> Result<()> {
    let targets = match &args.target {
        Some(list) => list.split(',').map(|t| t.trim().to_string()).filter(|t| !t.is_empty()).collect(),
        None => fuzz::TARGETS.iter().map(|t| t.to_string()).collect(),
    };
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let options = fuzz::FuzzOptions {
        targets,
        inputs: args.inputs,
        first: args.first,
        seed: args.seed,
        timeout: std::time::Duration::from_millis(args.timeout_ms),
        max_heap: args.max_mib << 20,
        root,
        progress_every: (args.inputs / 10).max(1),
    };
    if let Some(path) = &args.replay {
        let [target] = &options.targets[..] else {
            anyhow::bail!("--replay needs one --target");
        };
        println!("{}", fuzz::replay(target, path, &options)?);
        return Ok(());
    }
    fuzz::run(&options)?;
    Ok(())
}

#[derive(Debug, clap::Args)]
struct ReproduceArgs {
    /// The tables, comma-separated: 2, 3, 4 (the paper's) and `conditional` (the action-conditioned
    /// table).
    #[arg(long, default_value = "2,3,4,conditional", value_name = "LIST")]
    table: String,
    /// `synthetic`, `ntu:PATH` (raw .skeleton folder or ST-GCN's xsub files), `bvh:DIR` or `mmd:DIR`
    /// (a folder `csgn data convert-mmd` wrote).
    #[arg(long, default_value = "synthetic", value_name = "DATA")]
    dataset: DatasetArg,
    /// `quick`, `default` or `paper`.
    #[arg(long, default_value = "default")]
    scale: Scale,
    /// The output folder.
    #[arg(long, default_value = "target/repro", value_name = "DIR")]
    out: PathBuf,
    /// The master seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Train every generator row K times (training seeds SEED, SEED + 1000, ...); cells become
    /// mean ± sd over the repeats and the report says which rows the spread separates.
    #[arg(long, default_value_t = 1, value_name = "K", value_parser = clap::value_parser!(u64).range(1..=1000))]
    repeats: u64,
    /// Start a `--scale paper` run.
    #[arg(long)]
    yes: bool,
    /// Stop after this many generator steps in this invocation (checkpointed; run again to resume).
    #[arg(long, value_name = "STEPS")]
    max_steps: Option<u64>,
    /// Print the plan and its estimated duration, then stop.
    #[arg(long)]
    dry_run: bool,
    /// Do not draw the progress display.
    #[arg(long)]
    no_progress: bool,
    /// Train each CSGN run on K MPI ranks, as a child `mpirun -n K csgn resume RUN_DIR` (baselines,
    /// the classifier and the evaluations stay in this process; the run folders are the same).
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u64).range(1..=4096), conflicts_with = "max_steps")]
    mpi: Option<u64>,
    /// The csgn that --mpi launches, built with `cargo build --release -p csgn-cli --features mpi`.
    #[arg(long, value_name = "PATH", default_value = "target/release/csgn", requires = "mpi")]
    mpi_bin: PathBuf,
    /// The launcher of --mpi with its own arguments, split at spaces (`mpirun --allow-run-as-root`,
    /// `srun --mpi=pmix`); `-n K` follows them.
    #[arg(long, value_name = "CMD", default_value = "mpirun", requires = "mpi")]
    mpi_launcher: String,
}

#[derive(Debug, clap::Args)]
struct LearningCurveArgs {
    /// Recipes, comma-separated (default: all).
    #[arg(long, value_name = "LIST")]
    recipe: Option<String>,
    /// Milestone steps, ascending and comma-separated.
    #[arg(long, default_value = "200,500,1000,2000", value_name = "LIST")]
    milestones: String,
    /// The output folder.
    #[arg(long, default_value = "target/learning", value_name = "DIR")]
    out: PathBuf,
    /// The master seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Do not draw progress bars.
    #[arg(long)]
    no_progress: bool,
    /// Train nothing: report the milestones already evaluated or checkpointed.
    #[arg(long)]
    report_only: bool,
    /// The conditional recipes (action-conditioned CSGN, evaluated as the conditional table
    /// evaluates a row) instead of the unconditional ones.
    #[arg(long)]
    conditional: bool,
}

fn learning_curve(args: LearningCurveArgs) -> Result<()> {
    use xtask::conditional_curve::{CONDITIONAL_RECIPES, conditional_recipe};
    let milestones = parse_milestones(&args.milestones)?;
    // A generic function, not a closure: the two kinds of recipe give two option types.
    fn with<R>(
        args: &LearningCurveArgs,
        milestones: &[u64],
        recipes: Vec<R>,
    ) -> xtask::study::StudyOptions<R> {
        xtask::study::StudyOptions {
            recipes,
            milestones: milestones.to_vec(),
            out: args.out.clone(),
            seed: args.seed,
            progress: !args.no_progress,
            train: !args.report_only,
        }
    }
    let written = if args.conditional {
        let recipes = parse_recipes(args.recipe.as_deref(), conditional_recipe, &CONDITIONAL_RECIPES)?;
        xtask::conditional_curve::conditional_learning_curve(&with(&args, &milestones, recipes))?;
        "CONDITIONAL-LEARNING.md"
    } else {
        let recipes = parse_recipes(args.recipe.as_deref(), xtask::study::recipe, &xtask::study::RECIPES)?;
        xtask::study::learning_curve(&with(&args, &milestones, recipes))?;
        "LEARNING.md"
    };
    eprintln!("learning-curve: wrote {}", args.out.join(written).display());
    Ok(())
}

/// The recipes of `--recipe LIST` (each looked up by `find`), or `all` without it.
fn parse_recipes<R: Copy>(list: Option<&str>, find: fn(&str) -> Result<R>, all: &[R]) -> Result<Vec<R>> {
    match list {
        Some(list) => list.split(',').map(|n| find(n.trim())).collect(),
        None => Ok(all.to_vec()),
    }
}

/// The step counts of `--milestones`.
fn parse_milestones(list: &str) -> Result<Vec<u64>> {
    list.split(',')
        .map(|m| m.trim().parse::<u64>().map_err(|e| anyhow::anyhow!("--milestones: `{m}`: {e}")))
        .collect()
}

fn main() -> Result<()> {
    let args = match Cli::parse().command {
        Task::Reproduce(args) => args,
        Task::LearningCurve(args) => return learning_curve(args),
        Task::Fuzz(args) => return fuzz(args),
    };
    let mut options = ReproduceOptions::new(args.scale, args.out);
    options.tables = TableId::parse_list(&args.table)?;
    options.dataset = args.dataset;
    options.seed = args.seed;
    options.repeats = args.repeats as usize;
    options.yes = args.yes;
    options.max_steps = args.max_steps;
    options.dry_run = args.dry_run;
    options.progress = !args.no_progress;
    options.command = std::env::args().collect();
    if let Some(ranks) = args.mpi {
        let launcher: Vec<String> = args.mpi_launcher.split_whitespace().map(String::from).collect();
        anyhow::ensure!(!launcher.is_empty(), "--mpi-launcher: name the launcher (mpirun, srun)");
        anyhow::ensure!(
            args.mpi_bin.is_file(),
            "--mpi-bin {}: no such file; build it with `cargo build --release -p csgn-cli --features mpi`",
            args.mpi_bin.display()
        );
        options.mpi = Some(xtask::options::MpiTraining {
            ranks: usize::try_from(ranks).context("--mpi: too many ranks")?,
            binary: std::fs::canonicalize(&args.mpi_bin)?,
            launcher,
        });
    }
    let outcome = xtask::reproduce(&options)?;
    if !outcome.complete && !args.dry_run {
        eprintln!("reproduce: interrupted by --max-steps; run the same command again to resume");
    }
    Ok(())
}
