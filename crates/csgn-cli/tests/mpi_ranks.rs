//! `csgn` under an MPI launcher. Without the `mpi` feature (the default build these tests run on) a
//! process that is one of several ranks refuses to start. With it, `mpirun -np 2 csgn train` trains
//! the one-rank parameters within a tolerance and runs resume across rank counts, and `mpirun -np 2`
//! `csgn sample` and `csgn eval` write the one-rank files and report: those tests are ignored by
//! default, since it needs Open MPI and a binary built with `--features mpi`; CI runs it
//! (`.ci/run`):
//!
//! ```text
//! cargo build -p csgn-cli --features mpi && cp target/debug/csgn target/csgn-mpi
//! CSGN_MPI_BIN=target/csgn-mpi cargo test --workspace --test mpi_ranks -- --ignored
//! ```

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use anyhow::{Context, Result, bail};
use common::{TempDir, checkpoint_difference, tiny_config};

/// Runs the default-build `csgn` with one extra environment variable.
fn csgn_with_env(name: &str, value: &str, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_csgn")).args(args).env(name, value).output().expect("csgn runs")
}

#[test]
fn a_binary_without_mpi_refuses_to_be_one_of_several_ranks() {
    for (variable, value) in [("OMPI_COMM_WORLD_SIZE", "2"), ("PMI_SIZE", "4"), ("PMIX_RANK", "1")] {
        for args in [&["train", "--print-example-config"][..], &["params"][..]] {
            let out = csgn_with_env(variable, value, args);
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(!out.status.success(), "{variable}={value} {args:?} ran");
            assert!(out.stdout.is_empty(), "{variable}={value} {args:?} printed {:?}", out.stdout);
            assert_eq!(err.lines().count(), 1, "one line: {err}");
            assert!(err.starts_with("error: this csgn was built without the `mpi` feature"), "{err}");
            assert!(err.contains(variable) && err.contains("--features mpi"), "{err}");
        }
    }
    // One rank is one process: it runs.
    let out = csgn_with_env("OMPI_COMM_WORLD_SIZE", "1", &["train", "--print-example-config"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

/// The `csgn` built with `--features mpi`, from `CSGN_MPI_BIN`.
fn mpi_binary() -> PathBuf {
    let Some(path) = std::env::var_os("CSGN_MPI_BIN") else {
        panic!("set CSGN_MPI_BIN to a csgn built with `cargo build -p csgn-cli --features mpi`");
    };
    std::fs::canonicalize(&path)
        .unwrap_or_else(|e| panic!("CSGN_MPI_BIN={}: {e}", PathBuf::from(&path).display()))
}

/// Runs the default-build `csgn` (no MPI) with `args` in `dir`.
fn csgn_in(dir: &Path, args: &[&str]) -> Result<()> {
    let out = Command::new(env!("CARGO_BIN_EXE_csgn")).args(args).current_dir(dir).output()?;
    if !out.status.success() {
        bail!("{args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    }
    Ok(())
}

/// Runs the MPI-built `csgn` with `args` in `dir`: directly for one rank, under
/// `mpirun --allow-run-as-root --oversubscribe -np K` for K ranks; one compute thread per rank.
fn run_ranks(ranks: usize, dir: &Path, args: &[&str]) -> Result<String> {
    let binary = mpi_binary();
    let mut command = if ranks == 1 {
        Command::new(&binary)
    } else {
        let mut c = Command::new("mpirun");
        c.args(["--allow-run-as-root", "--oversubscribe", "-np", &ranks.to_string()]).arg(&binary);
        c
    };
    let out = command
        .args(args)
        .current_dir(dir)
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .with_context(|| format!("cannot start {} (is Open MPI installed?)", binary.display()))?;
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    if !out.status.success() {
        bail!("{ranks} rank(s) {args:?} failed: {err}");
    }
    Ok(err)
}

/// The tolerance of the 2-rank run against the one-rank run (csgn-train's `tests/data_parallel.rs`
/// explains it): the ranks' gradient sums are added in another order.
const TOLERANCE: f64 = 1e-4;

#[test]
#[ignore = "needs Open MPI and CSGN_MPI_BIN, a csgn built with --features mpi (CI runs it)"]
fn mpirun_two_ranks_train_and_resume_as_one_rank_does() -> Result<()> {
    let tmp = TempDir::new("mpi");
    // One configuration for every run (the checkpoints embed it), in a folder of its own per run.
    let mut config = tiny_config(Path::new("runs"), "run");
    config.data.source = csgn_train::data::DataSource::Synthetic { n_clips: 16, seed: 7, noise: false };
    config.training.batch_size = 4;
    config.training.steps = 3;
    config.training.checkpoint_every = 1;
    config.training.diagnostics_every = 1;
    config.training.data_cycle_weight = 1.0;
    let folders = ["one", "two", "two-then-one", "one-then-two"];
    for folder in folders {
        std::fs::create_dir_all(tmp.0.join(folder))?;
        std::fs::write(tmp.0.join(folder).join("tiny.toml"), config.to_toml_string())?;
    }
    let dir = |folder: &str| tmp.0.join(folder);
    let checkpoint =
        |folder: &str, step: u64| dir(folder).join(format!("runs/run/checkpoints/step-{step:08}.npz"));
    let train = ["train", "--config", "tiny.toml", "--no-progress"];
    let resume = ["resume", "runs/run", "--no-progress"];
    let stop_at = |folder: &str, steps: &str| -> Result<()> {
        let path = dir(folder).join("runs/run/config.toml");
        let mut run = csgn_train::config::TrainConfig::load(&path)?;
        run.training.steps = steps.parse()?;
        std::fs::write(&path, run.to_toml_string())?;
        Ok(())
    };

    run_ranks(1, &dir("one"), &train)?;
    let said = run_ranks(2, &dir("two"), &train)?;
    assert!(said.contains("batches split over 2 MPI ranks"), "{said}");
    assert_eq!(said.matches("csgn train: done").count(), 1, "rank 0 alone reports: {said}");
    let log = std::fs::read_to_string(dir("two").join("runs/run/log.jsonl"))?;
    assert_eq!(log.lines().count(), 3, "one log line per step, from rank 0 alone");
    let diagnostics = std::fs::read_to_string(dir("two").join("runs/run/diagnostics.jsonl"))?;
    assert_eq!(diagnostics.lines().count(), 3, "rank 0 alone writes diagnostics");
    for step in 1..=3 {
        let (difference, name) = checkpoint_difference(&checkpoint("two", step), &checkpoint("one", step))?;
        eprintln!("2 ranks against 1 rank, step {step}: max abs difference {difference:e} ({name})");
        assert!(difference <= TOLERANCE, "step {step}: {name} differs by {difference}");
    }

    // Checkpointed on 2 ranks, resumed on 1; checkpointed on 1, resumed on 2.
    for (folder, first, then) in [("two-then-one", 2, 1), ("one-then-two", 1, 2)] {
        let mut short = config.clone();
        short.training.steps = 2;
        std::fs::write(dir(folder).join("tiny.toml"), short.to_toml_string())?;
        run_ranks(first, &dir(folder), &train)?;
        stop_at(folder, "3")?;
        let said = run_ranks(then, &dir(folder), &resume)?;
        assert!(said.contains("from step 2"), "{said}");
        let (difference, name) = checkpoint_difference(&checkpoint(folder, 3), &checkpoint("one", 3))?;
        eprintln!(
            "{first} then {then} rank(s) against 1 rank, step 3: max abs difference {difference:e} ({name})"
        );
        assert!(difference <= TOLERANCE, "{folder}: {name} differs by {difference}");
        let log = std::fs::read_to_string(dir(folder).join("runs/run/log.jsonl"))?;
        assert_eq!(log.lines().count(), 3, "{folder}: {log}");
    }

    // Commands that do not split their work refuse several ranks.
    let refused = run_ranks(2, &dir("one"), &["params"]).expect_err("params refuses 2 ranks").to_string();
    assert!(refused.contains("csgn params runs on one process"), "{refused}");
    Ok(())
}

#[test]
#[ignore = "needs Open MPI and CSGN_MPI_BIN, a csgn built with --features mpi (CI runs it)"]
fn mpirun_two_ranks_sample_and_evaluate_as_one_rank_does() -> Result<()> {
    let tmp = TempDir::new("mpi-sample-eval");
    let dir = tmp.0.as_path();
    let mut config = tiny_config(Path::new("runs"), "run");
    config.data.source = csgn_train::data::DataSource::Synthetic { n_clips: 8, seed: 7, noise: false };
    config.training.batch_size = 4;
    config.training.steps = 1;
    std::fs::write(dir.join("tiny.toml"), config.to_toml_string())?;
    run_ranks(1, dir, &["train", "--config", "tiny.toml", "--no-progress"])?;

    // Seven sequences: blocks of 3 and 4.
    let sample =
        |out: &'static str| ["sample", "runs/run", "--n", "7", "--frames", "96", "--seed", "3", "--out", out];
    run_ranks(1, dir, &sample("one.npy"))?;
    let said = run_ranks(2, dir, &sample("two.npy"))?;
    assert!(said.contains("split over 2 MPI ranks"), "{said}");
    assert_eq!(said.matches("csgn sample: wrote").count(), 1, "rank 0 alone reports: {said}");
    let (one, two) = (std::fs::read(dir.join("one.npy"))?, std::fs::read(dir.join("two.npy"))?);
    assert!(one.len() > 7 * 3 * 96 * 25 * 4, "{} bytes", one.len());
    assert!(one == two, "mpirun -np 2 csgn sample wrote other bytes than one rank");

    // A small classifier from the optimised default build (its features vary little: the FIDs are
    // about 1e-6, but every digit depends on every feature); the evaluation on the MPI build, in
    // batches of 8 snippets (35 snippets: 5 batches, 2 and 3 per rank), each run with its own cache.
    csgn_in(
        dir,
        &[
            "classifier",
            "train",
            "--data",
            "synthetic",
            "--preset",
            "tiny",
            "--clips",
            "48",
            "--frames",
            "40",
            "--epochs",
            "2",
            "--batch-size",
            "8",
            "--seed",
            "3",
            "--out",
            "classifier.npz",
            "--no-progress",
        ],
    )?;
    let eval = |json: &'static str, cache: &'static str| {
        [
            "eval",
            "--classifier",
            "classifier.npz",
            "--samples",
            "one.npy",
            "--snippet-stride",
            "16",
            "--batch-size",
            "8",
            "--json",
            json,
            "--cache-dir",
            cache,
        ]
    };
    run_ranks(1, dir, &eval("one.json", "cache-one"))?;
    let said = run_ranks(2, dir, &eval("two.json", "cache-two"))?;
    assert!(said.contains("classified on 2 MPI ranks"), "{said}");
    assert_eq!(said.matches("csgn eval: wrote").count(), 1, "rank 0 alone writes: {said}");
    let report = |name: &str| -> Result<serde_json::Value> {
        Ok(serde_json::from_str(&std::fs::read_to_string(dir.join(name))?)?)
    };
    let (one, two) = (report("one.json")?, report("two.json")?);
    assert_eq!(one["n_sequences"], 7);
    assert!(one["scores"][0]["fid"].as_f64().is_some_and(|fid| fid.is_finite() && fid > 0.0), "{one}");
    assert_eq!(one, two, "mpirun -np 2 csgn eval reported other numbers than one rank");
    // Rank 0 alone wrote the real statistics: one file, no temporaries.
    let cached: Vec<_> = std::fs::read_dir(dir.join("cache-two"))?.collect::<std::io::Result<_>>()?;
    assert_eq!(cached.len(), 1, "{cached:?}");
    assert_eq!(std::fs::read(cached[0].path())?, {
        let first = std::fs::read_dir(dir.join("cache-one"))?.next().context("a cache file")??;
        std::fs::read(first.path())?
    });
    Ok(())
}
