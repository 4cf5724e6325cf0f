//! `cargo xtask reproduce --mpi K`: a CSGN run of the plan is started in the xtask process and trained
//! to its end by the child `mpirun -np K csgn resume RUN_DIR`. The run folder it leaves is the one
//! in-process training leaves (the parameters within the 2-rank tolerance), with its CPU-seconds and
//! done record, and a second call finds it finished. Ignored by default, since it needs Open MPI and a
//! `csgn` built with `--features mpi`; CI runs it with csgn-cli's MPI tests (`.ci/run`):
//!
//! ```text
//! cargo build -p csgn-cli --features mpi && cp target/debug/csgn target/csgn-mpi
//! CSGN_MPI_BIN=target/csgn-mpi cargo test --workspace --test mpi_ranks -- --ignored
//! ```

#[path = "../../crates/csgn-train/tests/common/mod.rs"]
mod common;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use common::{TempDir, checkpoint_difference, tiny_config};
use csgn_train::config::TrainConfig;
use csgn_train::data::DataSource;
use xtask::options::MpiTraining;
use xtask::plan::RunSpec;
use xtask::progress::Progress;
use xtask::runs::{TrainStatus, ensure_trained};

/// The tolerance of csgn-cli's MPI test: the ranks' gradient sums are added in another order.
const TOLERANCE: f64 = 1e-4;

/// The `csgn` built with `--features mpi`, from `CSGN_MPI_BIN`.
fn mpi_binary() -> Result<PathBuf> {
    let path = std::env::var_os("CSGN_MPI_BIN")
        .context("set CSGN_MPI_BIN to a csgn built with `cargo build -p csgn-cli --features mpi`")?;
    std::fs::canonicalize(&path).with_context(|| format!("CSGN_MPI_BIN={}", PathBuf::from(&path).display()))
}

/// The tiny preset on 16 clean synthetic clips in batches of 4 (2 per rank), for `steps` steps; the
/// run folder is set by `RunSpec::csgn`.
fn small_config(steps: u64) -> TrainConfig {
    let mut config = tiny_config(Path::new("unused"), "unused");
    config.data.source = DataSource::Synthetic { n_clips: 16, seed: 7, noise: false };
    config.training.batch_size = 4;
    config.training.steps = steps;
    config
}

/// The run's newest checkpoint.
fn last_checkpoint(dir: &Path, step: u64) -> PathBuf {
    dir.join(format!("checkpoints/step-{step:08}.npz"))
}

#[test]
#[ignore = "needs Open MPI and CSGN_MPI_BIN, a csgn built with --features mpi (CI runs it)"]
fn reproduce_trains_a_run_on_mpi_ranks_as_it_trains_one_in_process() -> Result<()> {
    let tmp = TempDir::new("xtask-mpi");
    let mut config = small_config(3);
    config.training.checkpoint_every = 1;
    let in_process = RunSpec::csgn("csgn-mpi-test", config.clone(), &tmp.0.join("one/runs"));
    let on_ranks = RunSpec::csgn("csgn-mpi-test", config, &tmp.0.join("two/runs"));
    assert_eq!(in_process.hash, on_ranks.hash, "one configuration, one run hash");
    let mpi = MpiTraining {
        ranks: 2,
        binary: mpi_binary()?,
        launcher: vec!["mpirun".into(), "--allow-run-as-root".into(), "--oversubscribe".into()],
    };
    let progress = Progress::new(0.0, false, true);

    let one = ensure_trained(&in_process, "one", &mut None, 0.0, &progress, &[], None)?;
    let two = ensure_trained(&on_ranks, "two", &mut None, 0.0, &progress, &[], Some(&mpi))?;
    let (one_dir, two_dir) = match (&in_process.kind, &on_ranks.kind) {
        (xtask::plan::RunKind::Csgn(a), xtask::plan::RunKind::Csgn(b)) => (a.run_dir(), b.run_dir()),
        _ => unreachable!("both are CSGN runs"),
    };
    for (status, name) in [(&one, "in process"), (&two, "on 2 ranks")] {
        let TrainStatus::Done { info, trained_now, resumed_from } = status else {
            panic!("{name}: not finished: {status:?}");
        };
        assert_eq!((info.steps, *trained_now, *resumed_from), (3, 3, None), "{name}");
        let cpu = info.cpu_seconds.with_context(|| format!("{name}: no CPU-seconds recorded"))?;
        assert!(cpu > 0.0, "{name}: {cpu} CPU-seconds");
    }
    let log = std::fs::read_to_string(two_dir.join("log.jsonl"))?;
    assert_eq!(log.lines().count(), 3, "one log line per step, from rank 0 alone: {log}");
    // The step-0 state is the xtask process's own, so the untrained models are the same bytes.
    let untrained = |dir: &Path| std::fs::read(dir.join("untrained.npz"));
    assert!(untrained(&one_dir)? == untrained(&two_dir)?, "untrained.npz differs");
    let (difference, name) =
        checkpoint_difference(&last_checkpoint(&two_dir, 3), &last_checkpoint(&one_dir, 3))?;
    eprintln!(
        "reproduce --mpi 2 against in-process training, step 3: max abs difference {difference:e} ({name})"
    );
    assert!(difference <= TOLERANCE, "{name} differs by {difference}");

    // A second call finds the run finished and starts no launcher.
    let broken = MpiTraining { launcher: vec!["/nonexistent/mpirun".into()], ..mpi };
    let again = ensure_trained(&on_ranks, "two", &mut None, 0.0, &progress, &[], Some(&broken))?;
    assert!(matches!(again, TrainStatus::Done { trained_now: 0, .. }), "{again:?}");
    Ok(())
}

#[test]
fn a_launcher_that_cannot_start_names_itself() -> Result<()> {
    let tmp = TempDir::new("xtask-mpi-missing");
    let spec = RunSpec::csgn("csgn-mpi-test", small_config(1), &tmp.0.join("runs"));
    let mpi = MpiTraining {
        ranks: 2,
        binary: PathBuf::from("/nonexistent/csgn"),
        launcher: vec!["/nonexistent/mpirun".into()],
    };
    let progress = Progress::new(0.0, false, true);
    let err =
        ensure_trained(&spec, "run", &mut None, 0.0, &progress, &[], Some(&mpi)).expect_err("no launcher");
    let message = format!("{err:#}");
    assert!(message.contains("/nonexistent/mpirun"), "{message}");
    // The run folder was started and stays resumable: its step-0 checkpoint is there.
    let RunSpec { kind: xtask::plan::RunKind::Csgn(config), .. } = &spec else { unreachable!() };
    assert!(last_checkpoint(&config.run_dir(), 0).exists());
    Ok(())
}
